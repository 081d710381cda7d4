"""Standing guard: random and hostile command lines of every tool — train.py, the evaluator, the
sweep, the video tool and the flapenv commands (reproduce, cycles, trimming) — end in exit 0 or
a usage error (exit 2 with ``error:``), never a traceback.

Each example is a random list of the tool's options and hostile values (unknown flags, bad
numbers, NaN, negative, huge, empty, unicode, unwritable paths) followed by one element that is
sure to end the command before any work (a refused value, an unknown flag, an output that
cannot be written, or ``--help``), so that no example starts an evaluation or a solve.
"""

import importlib
import re

import pytest

from controllers import cli

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

GUARD = settings(max_examples=40, derandomize=True, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
_FACTORY = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*")

NUMBERS = ["0", "-1", "1", "2", "7", "1.5", "-0.0", "nan", "NaN", "inf", "-inf", "1e309", "1e-320",
           "99999999999999999999", "9" * 5000, "0-2147483647", "0-999", "0x10", "1_000", " 3 ", "", " ", "3-1", "0-4", "0,3", "2147483648"]
WORDS = ["hawkmoth", "bird", "bird_climb", "flapenv/BirdFlight-v0", "moth", "all", "ALL", "--", "-", "=", "a=b",
         "ü", "€", "日本語", "😀", "\u202e", "\t", "'", '"', "$HOME", "*", "?", "[", "~", "../..", "/", ".",
         "floquet_lqr", "mpc", "agents", "nominal", "gust", "ppo", "sac"]
# text argv can carry (no NUL, no lone surrogates), never a module:factory (that would import it)
TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12).filter(
    lambda t: not _FACTORY.search(t))


def _paths(tmp):
    blocker = tmp / "a_file"
    blocker.write_text("x")
    (tmp / "garbage.json").write_text("{not json")
    (tmp / "list.json").write_text("[1, 2]")
    return [str(blocker), str(blocker / "x.json"), str(blocker / "sub" / "v.gif"), "/proc/no/such/x.json",
            str(tmp), str(tmp / "new" / "r.json"), str(tmp / "v.gif"), str(tmp / "v.mp4"), str(tmp / "v.png"),
            str(tmp / ("n" * 300)), str(tmp / "garbage.json"), str(tmp / "list.json"), "/dev/null",
            str(tmp / "missing.zip"), str(tmp / "missing" / "run")]


def _flags(prog_module):
    ap = importlib.import_module(prog_module).build_parser()
    return sorted({s for a in ap._actions for s in a.option_strings if s not in ("-h", "--help")})


def _argv(data, flags, values, poisons):
    token = st.one_of(st.sampled_from(flags), st.sampled_from(values), TEXT,
                      st.builds(lambda f, v: f"{f}={v}", st.sampled_from(flags), st.sampled_from(values)))
    return data.draw(st.lists(token, max_size=8)) + list(data.draw(st.sampled_from(poisons)))


def _check(main, argv, capsys, prog=None):
    try:
        # train.py and the sweep run their main through cli.run, as their __main__ does
        rc = main(argv) if prog is None else cli.run(main, argv, prog=prog)
    except SystemExit as exc:
        rc = exc.code
    captured = capsys.readouterr()
    rc = 0 if rc is None else rc
    assert rc in (0, 2), (argv, rc, captured.err[-2000:])
    if rc == 2:
        assert "error:" in captured.err, (argv, captured.err[-2000:])
    assert "Traceback" not in captured.err, (argv, captured.err[-2000:])


def _evaluate_poisons(tmp, paths):
    poisons = [["--agent", str(tmp / "missing.zip"), "--controllers", "agents"], ["--json", paths[1]],
               ["--json", str(tmp)], ["--out", paths[0]], ["--episodes", "0"], ["--seeds", "nan"],
               ["--no-such-option"], ["--help"], ["--summary", paths[10]], ["--summary", paths[11]],
               ["--vecnormalize", paths[0], "--no-normalize"], ["--env", "moth"]]
    poisons += [["--agent", p, "--controllers", "agents"] for p in paths]  # every hostile path as an agent
    poisons += [["--agent", p, "--no-normalize", "--controllers", "agents"] for p in paths[:3] + paths[9:]]
    return poisons


def _video_poisons(tmp, paths):
    poisons = [["--out", paths[8]], ["--out", paths[2]], ["--out", str(tmp)], ["--out", "/proc/x/v.gif"],
               ["--perturbation", "-1"], ["--perturbation", "nan"], ["--frames-per-decision", "0"],
               ["--decisions", "inf"], ["--no-such-option"], ["--help"], ["--json", paths[1], "--out", paths[6]]]
    poisons += [["--out", paths[6], "--agent", p] for p in paths]  # every hostile path as an agent
    poisons += [["--out", paths[6], "--agent", paths[10], "--vecnormalize", p] for p in paths]
    return poisons


def _reproduce_poisons(tmp, paths):
    return [["--json", paths[1]], ["--json", str(tmp)], ["--figures", paths[0]], ["--figures", paths[2]],
            ["--json", paths[9]], ["--no-such-option"], ["--help"], ["no_such_paper"], ["--json", ""]]


def _train_poisons(tmp, paths):
    # each is refused before a model or an env is built (settings, outputs and resumes first)
    return [["--timesteps", "0"], ["--seeds", "nan"], ["--env", "moth"], ["--json", paths[1]], ["--json", str(tmp)],
            ["--tensorboard", paths[0]], ["--set", "net_arch=0"], ["--set", "net_arch=-3"],
            ["--set", "learning_rate=1e6"], ["--set", "log_std_init=1000"], ["--set", "no_such_setting=1"],
            ["--set", 'env_kwargs={"climb_m": 0.01}'], ["--resume", paths[13]], ["--resume", paths[14]],
            ["--episodes", "0"], ["--no-such-option"], ["--help"]]


def _sweep_poisons(tmp, paths):
    return [["--method", "no_such_method"], ["--seeds", "0-999999999"], ["--env", "moth"], ["--json", paths[1]],
            ["--episodes", "0"], ["--set", "n_steps=3"], ["--config", paths[13]], ["--config", paths[10]],
            ["--aggregate", paths[14]], ["--resume", paths[14]], ["--search", "--method", "ppo", "sac"],
            ["--cpus-per-trial", "-1"], ["--no-such-option"], ["--help"]]


#: an unknown cycle name is refused before any cycle is loaded or solved (never a --regenerate)
CYCLE_POISONS = [["no_such_cycle"], ["--no-such-option"], ["--help"], ["--regenerate", "moth"], ["日本語"], [""]]
TOOLS = {"train": ("controllers.agents.training", _train_poisons),
         "sweep": ("controllers.benchmark.sweep", _sweep_poisons),
         "evaluate": ("controllers.benchmark.evaluate", _evaluate_poisons),
         "video": ("controllers.benchmark.video", _video_poisons),
         "reproduce": ("flapenv.reproduce.__main__", _reproduce_poisons),
         "cycles": ("flapenv.cycles", lambda tmp, paths: CYCLE_POISONS),
         "trimming": ("flapenv.trimming", lambda tmp, paths: CYCLE_POISONS)}


@pytest.mark.parametrize("tool", TOOLS)
def test_every_hostile_element_alone(tool, tmp_path, capsys, monkeypatch):
    module, poisons = TOOLS[tool]
    monkeypatch.chdir(tmp_path)
    main = importlib.import_module(module).main
    for argv in poisons(tmp_path, _paths(tmp_path)):
        _check(main, argv, capsys, prog=tool if tool in ("train", "sweep") else None)


@GUARD
@given(data=st.data())
def test_evaluate_command_line_guard(data, tmp_path_factory, capsys, monkeypatch):
    from controllers.benchmark.evaluate import main

    tmp = tmp_path_factory.mktemp("ev")
    monkeypatch.chdir(tmp)
    paths = _paths(tmp)
    flags = _flags("controllers.benchmark.evaluate")
    _check(main, _argv(data, flags, NUMBERS + WORDS + paths, _evaluate_poisons(tmp, paths)), capsys)


@GUARD
@given(data=st.data())
def test_video_command_line_guard(data, tmp_path_factory, capsys, monkeypatch):
    from controllers.benchmark.video import main

    tmp = tmp_path_factory.mktemp("video")
    monkeypatch.chdir(tmp)
    paths = _paths(tmp)
    flags = _flags("controllers.benchmark.video")
    _check(main, _argv(data, flags, NUMBERS + WORDS + paths, _video_poisons(tmp, paths)), capsys)


@GUARD
@given(data=st.data())
def test_reproduce_command_line_guard(data, tmp_path_factory, capsys, monkeypatch):
    from flapenv.reproduce.__main__ import main

    tmp = tmp_path_factory.mktemp("repro")
    monkeypatch.chdir(tmp)
    paths = _paths(tmp)
    flags = ["--json", "--figures", "--no-progress", "hawkmoth", "bird", "all"]
    _check(main, _argv(data, flags, NUMBERS + WORDS + paths, _reproduce_poisons(tmp, paths)), capsys)


@GUARD
@pytest.mark.parametrize("module", ["flapenv.cycles", "flapenv.trimming"])
@given(data=st.data())
def test_cycle_command_lines_guard(module, data, capsys):
    main = importlib.import_module(module).main
    flags = ["--regenerate", "hawkmoth", "bird", "bird_climb", "bird_descend", "-h"]
    _check(main, _argv(data, flags, NUMBERS + WORDS, CYCLE_POISONS), capsys)


@GUARD
@pytest.mark.parametrize("tool", ["train", "sweep"])
@given(data=st.data())
def test_train_and_sweep_command_line_guard(tool, data, tmp_path_factory, capsys, monkeypatch):
    module, poisons = TOOLS[tool]
    main = importlib.import_module(module).main
    tmp = tmp_path_factory.mktemp(tool)
    monkeypatch.chdir(tmp)
    paths = _paths(tmp)
    _check(main, _argv(data, _flags(module), NUMBERS + WORDS + paths, poisons(tmp, paths)), capsys, prog=tool)
