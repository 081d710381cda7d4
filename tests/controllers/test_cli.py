"""One command-line vocabulary: every tool (train.py, controllers.evaluate, controllers.sweep,
controllers.video) parses --env, --seeds, --episodes, --out, --json and --no-progress the same
way, refuses a bad value with ``prog: error: ...`` and exit status 2 (never a traceback), and
still reads the spellings of earlier versions, with a note."""

import importlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from controllers import cli

ROOT = Path(__file__).resolve().parents[2]
# module of each tool's main(argv) and build_parser(); whether it takes several envs / seeds
TOOLS = {
    "train.py": ("controllers.agents.training", False),
    "python -m controllers.evaluate": ("controllers.benchmark.evaluate", True),
    "python -m controllers.sweep": ("controllers.benchmark.sweep", True),
    "python -m controllers.video": ("controllers.benchmark.video", False),
}
BAD = [
    (["--env", "moth"], "--env"),
    (["--env", "hawkmoth", "hawkmoth"], "duplicate"),
    (["--seeds", "x"], "--seeds"),
    (["--seeds", "3-1"], "empty range"),
    (["--seeds", "-1"], "--seeds"),
    (["--seeds", str(2**31)], "2147483647"),
    (["--episodes", "0"], "--episodes"),
    (["--episodes", "many"], "--episodes"),
]


def _module(prog):
    return importlib.import_module(TOOLS[prog][0])


@pytest.mark.parametrize("prog", TOOLS)
def test_every_tool_parses_the_vocabulary_alike(prog, tmp_path):
    mod = _module(prog)
    ap = mod.build_parser()
    assert ap.prog == prog
    actions = {s: a for a in ap._actions for s in a.option_strings}
    assert {"--env", "--seeds", "--episodes", "--out", "--json", "--no-progress"} <= set(actions)
    assert actions["--env"].type is cli.env_type and actions["--seeds"].type is cli.seeds_type
    argv = ["--env", "flapenv/BirdFlight-v0", "--seeds", "7", "--episodes", "3", "--out", str(tmp_path / "o"),
            "--json", str(tmp_path / "r.json"), "--no-progress"]
    args = ap.parse_args(argv)
    assert (args.env, args.seeds, args.episodes, args.no_progress) == (["bird"], [7], 3, True)
    assert args.out == tmp_path / "o" and args.json == tmp_path / "r.json"
    if TOOLS[prog][1]:  # several envs and seeds (lists and ranges)
        args = ap.parse_args(["--env", "hawkmoth", "bird_climb", "--seeds", "0-2", "5,9"])
        assert args.env == ["hawkmoth", "bird_climb"] and args.seeds == [0, 1, 2, 5, 9]


@pytest.mark.parametrize("prog", TOOLS)
@pytest.mark.parametrize("argv, match", BAD)
def test_every_tool_refuses_a_bad_value_with_exit_2(prog, argv, match, capsys, tmp_path):
    with pytest.raises(SystemExit) as ex:
        _module(prog).main(argv + ["--out", str(tmp_path / "out.gif")])
    err = capsys.readouterr().err
    assert ex.value.code == cli.EXIT_USAGE
    assert f"{prog}: error: " in err and match in err


@pytest.mark.parametrize("prog", ["train.py", "python -m controllers.video"])
def test_single_run_tools_take_one_env_and_one_seed(prog, capsys):
    ap = _module(prog).build_parser()
    for argv in (["--env", "hawkmoth", "bird"], ["--seeds", "0-4"]):
        with pytest.raises(SystemExit) as ex:
            ap.parse_args(argv)
        assert ex.value.code == 2 and "python -m controllers.sweep runs several" in capsys.readouterr().err


def test_every_task_is_known_to_every_tool():
    import flapenv.registry as registry

    for prog in TOOLS:
        ap = _module(prog).build_parser()
        for alias, spec in registry.TASKS.items():
            assert ap.parse_args(["--env", spec.id, "--out", "x.gif"]).env == [alias]


def test_deprecated_spellings_still_work_with_a_note(capsys, tmp_path):
    train = _module("train.py")
    args = train.parse_args(["--seed", "3", "--eval-episodes", "5", "--out", str(tmp_path / "run")])
    assert (args.seed, args.seeds, args.episodes) == (3, [3], 5)
    err = capsys.readouterr().err
    assert "train.py: note: --seed is deprecated, use --seeds" in err and "--eval-episodes is deprecated" in err
    args = _module("python -m controllers.sweep").build_parser().parse_args(["--eval-seed", "7", "--eval-episodes", "9"])
    assert (args.episode_seed, args.episodes) == (7, 9)
    assert "use --episode-seed" in capsys.readouterr().err
    args = _module("python -m controllers.video").build_parser().parse_args(["--seed", "4", "--out", "v.gif"])
    assert args.episode_seed == 4 and args.seeds == [0]  # the episode seed it was
    assert "use --episode-seed" in capsys.readouterr().err


def test_threads_option_takes_auto_or_a_positive_integer():
    ap = _module("python -m controllers.evaluate").build_parser()
    assert ap.parse_args([]).threads == "auto"
    assert ap.parse_args(["--threads", "2"]).threads == 2
    for bad in ("0", "-1", "two", "1.5", "all"):
        with pytest.raises(SystemExit):
            ap.parse_args(["--threads", bad])


def test_parse_seeds_and_sets():
    assert cli.parse_seeds(["0-2", "5,9", 11]) == (0, 1, 2, 5, 9, 11)
    for bad in (["x"], ["3-1"], ["-1"], [2**31]):
        with pytest.raises(ValueError, match="seeds"):
            cli.parse_seeds(bad)
    assert cli.parse_sets(["gamma=0.9", "sac.tau=0.01"], algos=("ppo", "sac")) == {None: {"gamma": "0.9"},
                                                                                     "sac": {"tau": "0.01"}}
    with pytest.raises(ValueError, match="KEY=VALUE"):
        cli.parse_sets(["gamma"])
    assert cli.episode_seed(20_000, 0) == 20_000 and cli.episode_seed(20_000, 2) == 40_000


def test_exit_status_of_run(capsys, tmp_path):
    def refused(argv):
        raise cli.UsageError("no such thing")

    def interrupted(argv):
        raise KeyboardInterrupt

    assert cli.run(refused, [], prog="tool") == cli.EXIT_USAGE == 2
    assert "tool: error: no such thing" in capsys.readouterr().err
    assert cli.run(interrupted, [], prog="tool") == cli.EXIT_INTERRUPTED == 130
    assert cli.run(lambda argv: None, []) == 0 and cli.run(lambda argv: 3, []) == 3
    cli.write_json(tmp_path / "a" / "r.json", {"x": float("nan")})
    assert (tmp_path / "a" / "r.json").read_text() == '{\n "x": null\n}\n'


@pytest.mark.parametrize("cmd", [["train.py"], ["-m", "controllers.evaluate"], ["-m", "controllers.sweep"],
                                 ["-m", "controllers.video"]])
def test_commands_print_argparse_errors_not_tracebacks(cmd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    run = subprocess.run([sys.executable, *cmd, "--env", "moth", "--out", "x.gif"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2, run.stderr
    assert "error: argument --env: unknown task 'moth'" in run.stderr and "Traceback" not in run.stderr


def test_video_of_any_task_and_controller_with_json(tmp_path, capsys):
    video = _module("python -m controllers.video")
    out = tmp_path / "v.gif"
    assert video.main(["--env", "bird_gusts", "--controller", "open_loop", "--out", str(out), "--decisions", "2",
                       "--frames-per-decision", "1", "--episodes", "2", "--json", "-", "--no-progress"]) == 0
    text = capsys.readouterr().out
    info = __import__("json").loads(text[text.index("{"):])
    assert out.exists() and info["env"] == "flapenv/BirdGusts-v0" and info["seeds"] == [0, 1]
    assert info["frames"] == 2 * 3 and info["controller"] == "open loop"
    with pytest.raises(SystemExit) as ex:  # a frame count that does not divide a decision's RK4 steps
        video.main(["--env", "bird", "--out", str(out), "--frames-per-decision", "7", "--decisions", "1"])
    assert ex.value.code == 2 and "render_frames_per_decision" in capsys.readouterr().err


def test_write_location_checks_name_the_problem_and_touch_nothing(tmp_path):
    (tmp_path / "f").write_text("")  # (root ignores permissions: a file in the way)
    assert cli.dir_write_problem(tmp_path / "new" / "dir") is None and (tmp_path / "new" / "dir").is_dir()
    assert not list((tmp_path / "new" / "dir").iterdir())  # the probe file is gone
    assert cli.dir_write_problem(tmp_path / "f" / "sub")  # "Not a directory"
    assert cli.file_write_problem(tmp_path / "out.json") is None and not (tmp_path / "out.json").exists()
    assert "is a directory" in cli.file_write_problem(tmp_path / "new")
    assert cli.file_write_problem(tmp_path / "f" / "x.json")
