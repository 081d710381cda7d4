"""The evaluator and the video tool on what users bring: output locations checked before any
work, agents whose code fails or whose actions are not actions, ambiguous bare models, pickles
checked against their hash record before they are unpickled, and plain SB3 checkpoints."""

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

import flapenv
from controllers import cli

ROOT = Path(__file__).resolve().parents[2]
FAST = ["--controllers", "agents", "--no-multipliers", "--scenarios", "nominal", "--episodes", "2", "--no-progress"]


def _evaluate(argv):
    from controllers.benchmark.evaluate import main

    return main(argv)


def _video(argv):
    from controllers.benchmark.video import main

    return main(argv)


def _exit(fn, argv):
    with pytest.raises(SystemExit) as ex:
        fn(argv)
    return ex.value.code


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if an evaluation, a design or a rendering starts."""

    def boom(*a, **k):
        raise AssertionError("the work started before the command line was checked")

    for target in ("controllers.benchmark.evaluate.evaluate_controller", "controllers.benchmark.evaluate.classical_designs",
                   "controllers.benchmark.video.rollout_frames", "controllers.benchmark.video._control_model"):
        monkeypatch.setattr(target, boom)


@pytest.fixture
def policies(tmp_path, monkeypatch):
    """A module of user factories: good, raising, NaN, wrongly shaped, not a policy."""
    (tmp_path / "user_policies.py").write_text(
        "import numpy as np\n"
        "from controllers.policies import ZeroPolicy\n"
        "def good(env_id):\n    return ZeroPolicy(2)\n"
        "def raises(env_id):\n    raise RuntimeError('no weights here')\n"
        "class _Const:\n"
        "    def __init__(self, value, width=2):\n        self.value, self.width = value, width\n"
        "    def predict(self, obs, deterministic=True):\n"
        "        return np.full((len(obs), self.width), self.value), None\n"
        "def nan(env_id):\n    return _Const(np.nan)\n"
        "def wide(env_id):\n    return _Const(0.0, width=3)\n"
        "def no_predict(env_id):\n    return 42\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def _pair(run_dir, env_id=flapenv.HAWKMOTH_ID, algo="ppo"):
    """An untrained model + statistics pair saved as train.py saves it (no run JSON)."""
    from controllers.agents import PPOConfig, make_model, make_training_env, save_pair

    env = make_training_env(env_id, 2, seed=0)
    model = make_model(algo, env, PPOConfig(n_envs=2, n_steps=8, batch_size=16, n_epochs=1, net_arch=(8, 8)), seed=0)
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    save_pair(model, env, Path(run_dir) / "model.zip")
    env.close()
    return Path(run_dir) / "model.zip"


class _Payload:
    """A pickle that runs code when unpickled: it creates ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


# --- output locations: checked while parsing, before the work -------------------------------------
def test_unwritable_outputs_fail_before_the_work(tmp_path, capsys, no_work):
    # before: --json to an unwritable place failed after the whole evaluation; the video tool
    # rendered every frame before it found that --out could not be written (or was a .png)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    cases = [(_evaluate, ["--env", "hawkmoth", "--json", str(blocker / "r.json")], "argument --json"),
             (_evaluate, ["--env", "hawkmoth", "--json", str(tmp_path)], "is a directory"),
             (_evaluate, ["--env", "hawkmoth", "--out", str(blocker)], "argument --out"),
             (_video, ["--env", "hawkmoth", "--out", str(blocker / "v.gif")], "argument --out"),
             (_video, ["--env", "hawkmoth", "--out", str(tmp_path / "v.png")], "unknown extension '.png'; one of .gif, .mp4"),
             (_video, ["--env", "hawkmoth", "--out", str(tmp_path / "v.gif"), "--json", str(blocker / "i.json")],
              "argument --json")]
    for fn, argv, match in cases:
        assert _exit(fn, argv) == cli.EXIT_USAGE, argv
        err = capsys.readouterr().err
        assert "error: " in err and match in err and "Traceback" not in err, (argv, err)


def test_output_type_is_one_reusable_check(tmp_path):
    blocker = tmp_path / "f"
    blocker.write_text("")
    assert cli.writable_path(tmp_path / "new" / "deeper" / "r.json") == tmp_path / "new" / "deeper" / "r.json"
    assert not (tmp_path / "new").exists()  # checked, nothing made
    assert cli.writable_path(tmp_path, directory=True) == tmp_path
    for path, kw, match in ((blocker / "x", {}, "is a file"), (blocker, {"directory": True}, "not a directory"),
                            (tmp_path, {}, "is a directory"), ("", {}, "empty"),
                            (tmp_path / "v.avi", {"suffixes": (".gif", ".mp4")}, "unknown extension"),
                            (tmp_path / ("n" * 300), {}, "too long|longer than")):
        with pytest.raises(ValueError, match=match):
            cli.writable_path(path, **kw)
    conv = cli.output_type(stdout=True)
    assert conv("-") == Path("-") and conv(str(tmp_path / "a.json")) == tmp_path / "a.json"
    with pytest.raises(Exception, match="cannot write"):
        conv(str(blocker / "a.json"))


# --- user agents whose code fails, or whose actions are not actions ----------------------------------
def test_failing_factories_are_named_with_exit_2(policies, capsys, no_work):
    # before: the factory's RuntimeError came out as a raw traceback
    for spec, match in (("user_policies:raises", "user_policies:raises('flapenv/HawkmothHover-v0') raised RuntimeError: "
                                                 "no weights here"),
                        ("user_policies:no_predict", "returned int 42, which has no predict"),
                        ("user_policies:missing", "user_policies has no missing")):
        for fn, argv in ((_evaluate, ["--env", "hawkmoth", *FAST]), (_video, ["--env", "hawkmoth", "--out",
                                                                              str(policies / "v.gif")])):
            assert _exit(fn, argv + ["--agent", spec]) == cli.EXIT_USAGE
            err = capsys.readouterr().err
            assert f"error: --agent {spec}: " in err and match in err and "Traceback" not in err, err


def test_policies_returning_nan_or_wrong_shapes_fail_their_row(policies, capsys):
    # before: NaN actions went into the env, a (n, 3) action a numpy error deep in the loop
    out = policies / "ev.json"
    rc = _evaluate(["--env", "hawkmoth", *FAST, "--json", str(out), "--agent", "ok=user_policies:good",
                    "--agent", "nan=user_policies:nan", "--agent", "wide=user_policies:wide"])
    captured = capsys.readouterr()
    assert rc == cli.EXIT_FAILED
    assert "| ok | nominal | 0% [0%, 66%] |" in captured.out  # the good row is still evaluated
    assert "| nan | nominal | failed |" in captured.out and "| wide | nominal | failed |" in captured.out
    res = json.loads(out.read_text())["results"][flapenv.HAWKMOTH_ID]
    assert "success_rate" in res["ok"] and "failed" not in res["ok"]
    assert "--agent nan=user_policies:nan: predict() returned non-finite actions (4 of 4 components NaN" in res["nan"]["failed"]
    assert "returned actions of shape (2, 3) for 2 observation(s); expected (2, 2)" in res["wide"]["failed"]
    assert "nan=user_policies:nan" in captured.err and "Traceback" not in captured.err
    from controllers.benchmark.evaluate import summary_table

    assert "| hawkmoth | nan | failed / — / — / — % |" in summary_table(json.loads(out.read_text()))


def test_video_of_a_policy_returning_nan_is_a_named_error(policies, capsys):
    out = policies / "v.gif"
    assert _exit(_video, ["--env", "hawkmoth", "--out", str(out), "--decisions", "1", "--frames-per-decision", "1",
                          "--no-progress", "--agent", "user_policies:nan"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "error: --agent user_policies:nan: " in err and "non-finite actions" in err and "nothing written" in err
    assert not out.exists() and "Traceback" not in err


def test_policy_actions_checks_what_predict_returns():
    from controllers.benchmark.episodes import PolicyError, policy_actions

    class P:
        def __init__(self, out):
            self.out = out

        def predict(self, obs, deterministic=True):
            if isinstance(self.out, Exception):
                raise self.out
            return self.out

    obs = np.zeros((3, 10))
    assert policy_actions(P((np.zeros((3, 2)), None)), obs, 2).shape == (3, 2)
    assert policy_actions(P((np.zeros(2), None)), obs[:1], 2).shape == (1, 2)
    for out, match in ((np.zeros((3, 2)), r"must return \(actions, state\)"), ((["a", "b"], None), "not numbers"),
                       ((np.zeros(6), None), r"shape \(6,\)"), ((np.full((3, 2), np.inf), None), "non-finite"),
                       (ZeroDivisionError("oops"), "raised ZeroDivisionError: oops")):
        with pytest.raises(PolicyError, match="mine: .*" + match):
            policy_actions(P(out), obs, 2, name="mine")


# --- video arguments that used to fail late ----------------------------------------------------
def test_video_refuses_bad_perturbation_and_frame_counts_before_rendering(tmp_path, capsys, no_work):
    # before: a traceback (or an env error after the designs) once the rendering began
    out = str(tmp_path / "v.gif")
    assert _exit(_video, ["--env", "hawkmoth", "--out", out, "--perturbation", "-1"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "error: argument --perturbation: must be a finite number in [0, inf)" in err
    assert _exit(_video, ["--env", "hawkmoth", "--out", out, "--frames-per-decision", "7"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "error: argument --frames-per-decision: must divide the 30 RK4 steps of a hawkmoth decision" in err
    assert "one of 1, 2, 3, 5, 6, 10, 15, 30; got 7" in err and "Traceback" not in err


# --- a bare model that fits several envs ---------------------------------------------------------
def test_bare_model_of_ambiguous_env_says_how_to_name_it(tmp_path, capsys, no_work):
    from controllers.benchmark.evaluate import build_parser, load_agent

    mp = _pair(tmp_path / "bare")  # no summary.json: the env is not recorded
    # before: exit 0 and an empty table, "trained on an env outside --env"
    assert _exit(_evaluate, ["--env", "hawkmoth", "hawkmoth_altitude", "bird", *FAST, "--agent", str(mp)]) == 2
    err = capsys.readouterr().err
    assert "the env of" in err and "is ambiguous" in err and "fit hawkmoth, hawkmoth_altitude;" in err
    assert f"--agent hawkmoth:{mp}" in err and "Traceback" not in err
    ids = [flapenv.HAWKMOTH_ID, flapenv.HAWKMOTH_ALTITUDE_ID, flapenv.BIRD_ID]
    (env_id, label, _), = load_agent(f"hawkmoth_altitude:{mp}", ids)
    assert (env_id, label) == (flapenv.HAWKMOTH_ALTITUDE_ID, "PPO")
    (env_id, label, _), = load_agent(f"mine=flapenv/HawkmothAltitude-v0:{mp}", ids)
    assert (env_id, label) == (flapenv.HAWKMOTH_ALTITUDE_ID, "mine")
    assert load_agent(f"bird_climb:{mp}", ids) == []  # named outside --env: left out
    with pytest.raises(ValueError, match="observation shape"):  # named, but not what it fits
        load_agent(f"bird:{mp}", ids)
    assert "ENV:" in build_parser().format_help()


# --- pickles: hashes checked before anything is unpickled ------------------------------------------
def test_malicious_statistics_are_refused_before_they_are_unpickled(tmp_path, capsys):
    mp = _pair(tmp_path / "run")
    marker = tmp_path / "pwned"
    (tmp_path / "run" / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    # before: the pickle ran (the marker appeared) and only then was its model tag compared
    rc = _exit(_evaluate, ["--env", "hawkmoth", *FAST, "--agent", str(mp)])
    assert not marker.exists(), "the statistics were unpickled before their hash was checked"
    assert rc == cli.EXIT_USAGE and "belongs to another model" in capsys.readouterr().err
    from controllers.agents.storage import load_pair, pair_record_path

    record = json.loads(pair_record_path(mp).read_text())
    assert record["model"] == "model.zip" and len(record["vecnormalize_sha256"]) == 64
    with pytest.raises(ValueError, match="belongs to another model"):
        load_pair(mp, trust_pickles=True)  # trust is for files without a record, never against one
    assert not marker.exists()
    # a pair saved by an earlier version (no record): refused, saying how to trust it
    pair_record_path(mp).unlink()
    assert _exit(_evaluate, ["--env", "hawkmoth", *FAST, "--agent", str(mp)]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "no record of its files' SHA-256" in err and "pickles" in err and "--trust-pickles" in err
    assert not marker.exists()


def test_pairs_without_a_record_load_when_trusted_or_covered_by_the_summary(tmp_path):
    from controllers.agents.storage import UnrecordedPickle, load_pair, pair_record_path, sha256

    mp = _pair(tmp_path / "old")
    pair_record_path(mp).unlink()
    with pytest.raises(UnrecordedPickle, match="--trust-pickles"):
        load_pair(mp)
    assert load_pair(mp, trust_pickles=True)[2]["checked"] == "trusted"
    files = {n: sha256((mp.parent / n).read_bytes()) for n in ("model.zip", "vecnormalize.pkl")}
    (mp.parent / "summary.json").write_text(json.dumps({"files": files}))  # a finished run of an earlier version
    assert load_pair(mp)[2]["checked"] == "summary"
    (mp.parent / "summary.json").write_text(json.dumps({"files": dict(files, **{"vecnormalize.pkl": "0" * 64})}))
    with pytest.raises(ValueError, match="belongs to another model"):
        load_pair(mp, trust_pickles=True)


def test_a_save_stopped_half_way_leaves_a_pair_that_loads_or_is_refused(tmp_path):
    from controllers.agents import PPOConfig, make_model, make_training_env
    from controllers.agents.storage import load_pair, save_pair, sha256
    from flapenv.jsonio import write_atomic

    env = make_training_env(flapenv.HAWKMOTH_ID, 2, seed=0)
    model = make_model("ppo", env, PPOConfig(n_envs=2, n_steps=8, batch_size=16, n_epochs=1, net_arch=(8, 8)), seed=0)
    mp = tmp_path / "model.zip"
    save_pair(model, env, mp)
    first = sha256(mp.read_bytes())
    env.obs_rms.mean += 1.0  # other statistics, and so another model file (the statistics are not in it)...
    model.num_timesteps += 1  # ... than the one saved
    for writes in (1, 2):  # stopped after the record / after the record and the statistics

        def write(path, data, left=[writes]):
            if left[0] == 0:
                raise OSError(28, "No space left on device")
            left[0] -= 1
            write_atomic(path, data)

        with pytest.raises(OSError):
            save_pair(model, env, mp, write=write)
        if writes == 1:  # the files are still the whole previous pair
            assert load_pair(mp)[2]["model_sha256"] == first
        else:  # new statistics, old model: torn, refused
            with pytest.raises(ValueError, match="belongs to another model"):
                load_pair(mp)
    save_pair(model, env, mp)  # a save that completes
    assert load_pair(mp)[2]["model_sha256"] == sha256(mp.read_bytes()) != first
    env.close()


def test_help_says_model_files_are_pickles():
    from controllers.benchmark.evaluate import build_parser
    from controllers.benchmark.video import build_parser as video_parser

    for ap in (build_parser(), video_parser()):
        text = " ".join(ap.format_help().split())
        assert "--trust-pickles" in text and "pickles: loading one can run any code it holds" in text
        assert "only from sources you trust" in text


# --- any SB3 checkpoint ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plain_sac(tmp_path_factory):
    """A SAC model saved by SB3 itself after a few hundred steps, and VecNormalize statistics."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    d = tmp_path_factory.mktemp("plain")
    model = SAC("MlpPolicy", gym.make(flapenv.HAWKMOTH_ID), learning_starts=100, buffer_size=1000, batch_size=32,
                policy_kwargs={"net_arch": [16, 16]}, seed=0, device="cpu")
    model.learn(300)
    model.save(d / "sac.zip")
    vn = VecNormalize(make_vec_env(flapenv.HAWKMOTH_ID, n_envs=1))
    vn.save(str(d / "stats.pkl"))
    return d


def test_evaluator_takes_a_plainly_saved_sb3_model(plain_sac, tmp_path, capsys, monkeypatch):
    sac = str(plain_sac / "sac.zip")
    # before: refused because the file is not named <prefix>_model.zip, with no way to say "no statistics"
    assert _exit(_evaluate, ["--env", "hawkmoth", *FAST, "--agent", sac]) == cli.EXIT_USAGE
    err = capsys.readouterr().err
    assert "--vecnormalize PATH" in err and "--no-normalize" in err
    out = tmp_path / "ev.json"
    assert _evaluate(["--env", "hawkmoth", *FAST, "--agent", sac, "--no-normalize", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"SAC of {sac} acts on raw observations (--no-normalize" in text and "| SAC | nominal |" in text
    assert 0.0 <= json.loads(out.read_text())["results"][flapenv.HAWKMOTH_ID]["SAC"]["success_rate"] <= 1.0
    assert _evaluate(["--env", "hawkmoth", *FAST, "--agent", sac, "--vecnormalize", str(plain_sac / "stats.pkl")]) == 0
    assert "normalises its observations with" in capsys.readouterr().out
    # the documented module:factory example loads the same model
    monkeypatch.syspath_prepend(str(ROOT))
    monkeypatch.setenv("FLAPENV_SB3_MODEL", sac)
    assert _evaluate(["--env", "hawkmoth", *FAST, "--agent", "mine=examples.sb3_factory:make"]) == 0
    assert "| mine | nominal |" in capsys.readouterr().out


def test_no_normalize_refuses_a_model_saved_with_statistics(tmp_path, capsys, no_work):
    mp = _pair(tmp_path / "run")
    assert _exit(_evaluate, ["--env", "hawkmoth", *FAST, "--agent", str(mp), "--no-normalize"]) == cli.EXIT_USAGE
    assert "would act on unnormalised observations" in capsys.readouterr().err
