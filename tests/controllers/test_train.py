"""train.py in-process: argument validation, the run directory (lock, refusal, file pairs),
strict JSON, and --resume from every kind of saved file.

The subprocess fault injection (SIGINT, concurrent runs) is in test_train_faults.py.
"""

import json
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from controllers.agents import training as train
from controllers.agents.storage import load_pair, policy_digest, sha256, vecnormalize_path

TINY = ["--n-envs", "4", "--episodes", "2", "--no-progress"]  # one rollout = 4 x 128 = 512 steps
# 512-sample rollouts against the config's 1024 batch: SB3 warns, harmlessly, for these tiny runs
pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")


def _reject(s):
    raise ValueError(f"non-strict JSON constant {s}")


def strict_load(path):
    return json.loads(path.read_text(), parse_constant=_reject)


def fake_evaluate(success_rate=0.0):
    """A constant stand-in for evaluate_controller (ties on purpose, and fast)."""
    calls = []

    def ev(policy, env_id, n_episodes=100, seed=0, **kw):
        calls.append(n_episodes)
        return {"success_rate": success_rate, "terminated_rate": 1.0, "mean_time_in_envelope_s": 0.1,
                "mean_cost": 1.0, "mean_effort": 0.0, "mean_final_deviation": float("nan"),
                "episodes": n_episodes, "episode_s": 1.0}
    ev.calls = calls
    return ev


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """One real run: 512 steps, checkpoints at 256 and 512, a periodic and the final evaluation."""
    out = tmp_path_factory.mktemp("run") / "hawkmoth"
    rc = train.main(["--timesteps", "512", "--eval-freq", "512", "--checkpoint-freq", "256", "--out", str(out),
                     "--json", str(out.parent / "summary-copy.json")] + TINY)
    assert rc == 0
    return out


def copy_run(src, dst):
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".lock"))
    return dst


# --- argparse errors ------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, match", [
    (["--eval-freq", "-1"], "--eval-freq"),          # before: evaluated after every vector step
    (["--checkpoint-freq", "-1"], "--checkpoint-freq"),  # before: a checkpoint every step
    (["--seed", "-1"], "--seed"),                    # before: ValueError traceback from numpy
    (["--seed", str(2**31)], "--seed"),
    (["--timesteps", "0"], "--timesteps"),
    (["--timesteps", "-5"], "--timesteps"),
    (["--n-envs", "0"], "--n-envs"),
    (["--eval-episodes", "0"], "--eval-episodes"),
    (["--eval-freq", "x"], "--eval-freq"),
    (["--env", "moth"], "--env"),
    (["--set", "learning_rat=1e-3"], "learning_rat"),  # a setting the config does not have
    (["--set", "gamma=1.5"], "gamma must be in (0, 1]"),
    (["--set", "n_steps=12.5"], "n_steps must be an integer"),
    (["--set", "learning_rate"], "KEY=VALUE"),
])
def test_bad_arguments_are_argparse_errors(argv, match, capsys, tmp_path):
    with pytest.raises(SystemExit) as ex:
        train.parse_args(argv + ["--out", str(tmp_path / "o")])
    assert ex.value.code == 2
    assert match in capsys.readouterr().err


def test_set_overrides_are_typed_recorded_and_kept_by_resume(tmp_path):
    out = tmp_path / "o"
    args = train.parse_args(["--set", "learning_rate=1e-3", "--set", "net_arch=32,32", "--out", str(out)])
    assert args.overrides == {"learning_rate": 1e-3, "net_arch": [32, 32]}
    (out / "model.zip").write_bytes(b"")  # a run to resume: its progress.json holds the overrides
    (out / "vecnormalize.pkl").write_bytes(b"")
    (out / "progress.json").write_text(json.dumps({"algo": "ppo", "env_id": "flapenv/HawkmothHover-v0",
                                                   "overrides": args.overrides}))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("controllers.agents.training.detect_algo", lambda path: "ppo")
        resumed = train.parse_args(["--resume", str(out), "--set", "n_epochs=3"])
    assert resumed.overrides == {"learning_rate": 1e-3, "net_arch": [32, 32], "n_epochs": 3}


def test_unwritable_out_is_an_argparse_error(tmp_path, capsys):
    # before: FileNotFoundError / NotADirectoryError traceback (root ignores permissions: a file in the way)
    (tmp_path / "f").write_text("")
    for out in (tmp_path / "f", tmp_path / "f" / "sub"):
        with pytest.raises(SystemExit) as ex:
            train.parse_args(["--out", str(out)])
        assert ex.value.code == 2 and "--out" in capsys.readouterr().err


@pytest.mark.parametrize("stem, pkl", [("model", "vecnormalize.pkl"), ("best_model", "best_vecnormalize.pkl"),
                                       ("ppo_256_steps", "ppo_vecnormalize_256_steps.pkl")])
def test_pairing_rule(tmp_path, stem, pkl):
    assert vecnormalize_path(tmp_path / f"{stem}.zip") == tmp_path / pkl
    with pytest.raises(ValueError, match="pairing rule"):
        vecnormalize_path(tmp_path / "policy.zip")


# --- the files of a run belong together; strict JSON -----------------------------------------
def test_run_files_are_paired_and_json_is_strict(base_run):
    summary = strict_load(base_run / "summary.json")  # before: a bare NaN (every episode terminated)
    progress = strict_load(base_run / "progress.json")
    assert summary["complete"] and not summary["interrupted"] and summary["final"] is not None
    if summary["final"]["terminated_rate"] == 1.0:
        assert summary["final"]["mean_final_deviation"] is None
    assert [h["tag"] for h in summary["history"]] == ["periodic", "final"] == [h["tag"] for h in progress["history"]]
    assert summary["checkpoints"] == [256, 512]
    for zip_name in ("model.zip", "best_model.zip", "checkpoints/ppo_256_steps.zip", "checkpoints/ppo_512_steps.zip"):
        mp = base_run / zip_name
        vn = pickle.loads(vecnormalize_path(mp).read_bytes())
        assert vn.model_sha256 == sha256(mp.read_bytes()), zip_name  # each model with its own statistics
    for name, digest in summary["files"].items():
        assert sha256((base_run / name).read_bytes()) == digest, name
    model, _, _ = load_pair(base_run)
    assert policy_digest(model) == summary["policy_sha256"] and model.num_timesteps == summary["timesteps"] == 512
    assert not [p for p in base_run.rglob("*.tmp")]  # no temporary files left behind


def test_json_option_writes_the_summary(base_run):
    assert strict_load(base_run.parent / "summary-copy.json") == strict_load(base_run / "summary.json")


def test_strict_json_maps_non_finite_to_null():
    s = train.dumps({"a": float("nan"), "b": [np.float32("inf"), 1.5], "c": np.int64(3), "d": np.bool_(True)})
    assert json.loads(s, parse_constant=_reject) == {"a": None, "b": [None, 1.5], "c": 3, "d": True}


def test_fresh_run_refuses_a_directory_holding_a_run(base_run, capsys):
    before = {p: p.read_bytes() for p in base_run.rglob("*") if p.is_file() and p.name != ".lock"}
    assert train.main(["--timesteps", "512", "--out", str(base_run)] + TINY) == 2
    assert "--resume" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in base_run.rglob("*") if p.is_file() and p.name != ".lock"} == before


def test_locked_directory_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    fd = train.acquire_lock(out)  # a live holder (flock is per open file: this conflicts too)
    try:
        assert train.main(["--timesteps", "512", "--out", str(out)] + TINY) == train.EXIT_LOCKED
        assert f"pid {os.getpid()}" in capsys.readouterr().err
        assert sorted(p.name for p in out.iterdir()) == [".lock"]
    finally:
        os.close(fd)


# --- --resume finds the statistics of the file it resumes -----------------------------
@pytest.mark.parametrize("kind", ["run directory", "model.zip", "best_model.zip", "checkpoint"])
def test_resume_resolves_the_paired_statistics(base_run, kind):
    path = {"run directory": base_run, "model.zip": base_run / "model.zip", "best_model.zip": base_run / "best_model.zip",
            "checkpoint": base_run / "checkpoints" / "ppo_256_steps.zip"}[kind]
    args = train.parse_args(["--resume", str(path)])
    assert args.out == base_run and args.same_dir and args.env_id == "flapenv/HawkmothHover-v0"
    model, vn, info = load_pair(args.resume)
    saved = pickle.loads(vecnormalize_path(args.resume).read_bytes())
    np.testing.assert_array_equal(vn.obs_rms.mean, saved.obs_rms.mean)
    assert vn.obs_rms.count == saved.obs_rms.count > 0
    assert info["vecnormalize"] == str(vecnormalize_path(args.resume))


def test_resume_refuses_missing_or_foreign_statistics(base_run, tmp_path, capsys):
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(base_run / "model.zip", lone / "model.zip")
    with pytest.raises(SystemExit):  # before: silently restarted the statistics
        train.parse_args(["--resume", str(lone / "model.zip")])
    assert "vecnormalize.pkl" in capsys.readouterr().err
    mixed = copy_run(base_run, tmp_path / "mixed")
    shutil.copy(mixed / "checkpoints" / "ppo_vecnormalize_256_steps.pkl", mixed / "vecnormalize.pkl")
    assert train.main(["--resume", str(mixed), "--timesteps", "1024"] + TINY) == 2
    assert "belongs to another model" in capsys.readouterr().err


def test_resume_into_same_directory_keeps_best_history_and_evaluation_schedule(base_run, tmp_path, monkeypatch):
    run = copy_run(base_run, tmp_path / "same")
    old = strict_load(run / "progress.json")
    old_policy = strict_load(run / "summary.json")["policy_sha256"]
    best_bytes = (run / "best_model.zip").read_bytes()
    ev = fake_evaluate(success_rate=old["best"]["success_rate"])  # every new evaluation ties with the best
    monkeypatch.setattr("controllers.agents.training.evaluate_controller", ev)
    assert train.main(["--resume", str(run), "--timesteps", "1024", "--eval-freq", "256", "--checkpoint-freq", "0"] + TINY) == 0
    summ = strict_load(run / "summary.json")
    # before: best_model.zip replaced on the tie, history dropped, evaluations at 516 (256, 512 due) back to back
    assert (run / "best_model.zip").read_bytes() == best_bytes
    assert summ["history"][: len(old["history"])] == old["history"]
    new = summ["history"][len(old["history"]):]
    assert [h["tag"] for h in new] == ["resumed", "periodic", "periodic", "final"]
    assert [h["timesteps"] for h in new[1:3]] == [768, 1024]
    assert len(ev.calls) == 3 and summ["best"] == old["best"]
    assert summ["resumed_from"]["policy_sha256"] == old_policy  # started from exactly the saved weights
    assert not (run / "checkpoints" / "ppo_768_steps.zip").exists()


def test_resume_from_checkpoint_continues_the_statistics(base_run, tmp_path, monkeypatch):
    monkeypatch.setattr("controllers.agents.training.evaluate_controller", fake_evaluate())
    ck = base_run / "checkpoints" / "ppo_256_steps.zip"
    saved = pickle.loads(vecnormalize_path(ck).read_bytes())
    src_model, _, _ = load_pair(ck)
    out = tmp_path / "from_ckpt"
    assert train.main(["--resume", str(ck), "--out", str(out), "--timesteps", "768", "--eval-freq", "0",
                       "--checkpoint-freq", "0"] + TINY) == 0
    summ = strict_load(out / "summary.json")
    assert summ["resumed_from"]["policy_sha256"] == policy_digest(src_model)  # started from exactly those weights
    assert summ["resumed_from"]["vecnormalize_sha256"] == sha256(vecnormalize_path(ck).read_bytes())
    after = pickle.loads((out / "vecnormalize.pkl").read_bytes())
    # before: statistics restarted (count ≈ the new steps only)
    assert after.obs_rms.count >= saved.obs_rms.count + 512
    assert summ["timesteps"] == 768 and (base_run / "checkpoints" / "ppo_256_steps.zip").exists()


# --- SAC/TD3, run directories that never collide, progress, TensorBoard ----------------
def tiny_off_policy(algo):
    """The tuned config, shrunk so that a few hundred steps include real gradient updates."""
    from dataclasses import replace

    from controllers.agents import CONFIGS

    return replace(CONFIGS[algo]["flapenv/HawkmothHover-v0"], n_envs=2, learning_starts=64, buffer_size=2048,
                   batch_size=32, net_arch=(16, 16), gradient_steps=1)


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory):
    """A real SAC run of 512 steps (updates from step 64), evaluations and checkpoints at 256, 512."""
    from controllers.agents import CONFIGS

    out = tmp_path_factory.mktemp("sac") / "run"
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(CONFIGS["sac"], "flapenv/HawkmothHover-v0", tiny_off_policy("sac"))
        rc = train.main(["--algo", "sac", "--timesteps", "512", "--eval-freq", "256", "--checkpoint-freq", "256",
                         "--out", str(out), "--episodes", "2", "--no-progress"])
    assert rc == 0
    return out


def test_sac_run_files_are_paired_with_its_replay_buffer(sac_run):
    from controllers.agents import detect_algo, replay_buffer_path

    summary = strict_load(sac_run / "summary.json")
    assert summary["algo"] == "sac" and summary["config"]["algo"] == "sac" and summary["complete"]
    assert summary["checkpoints"] == [256, 512] and summary["n_envs"] == 2
    for zip_name in ("model.zip", "best_model.zip", "checkpoints/sac_256_steps.zip", "checkpoints/sac_512_steps.zip"):
        mp = sac_run / zip_name
        assert pickle.loads(vecnormalize_path(mp).read_bytes()).model_sha256 == sha256(mp.read_bytes()), zip_name
        assert detect_algo(mp) == "sac"
    rb = pickle.loads((sac_run / "replay_buffer.pkl").read_bytes())
    assert rb.model_sha256 == sha256((sac_run / "model.zip").read_bytes())
    assert rb.pos * rb.n_envs == 512  # every transition of the run
    assert not replay_buffer_path(sac_run / "checkpoints" / "sac_256_steps.zip").exists()  # model.zip only
    for name, digest in summary["files"].items():
        assert sha256((sac_run / name).read_bytes()) == digest, name
    assert "replay_buffer.pkl" in summary["files"]
    model, vn, info = load_pair(sac_run, replay_buffer=True)
    assert type(model).__name__ == "SAC" and info["replay_buffer"] and model.replay_buffer.pos == 256
    assert policy_digest(model) == summary["policy_sha256"] and vn.norm_reward is False  # off-policy: raw rewards


def test_sac_resume_continues_the_replay_buffer_and_refuses_a_foreign_one(sac_run, tmp_path, monkeypatch):
    from controllers.agents import CONFIGS

    monkeypatch.setitem(CONFIGS["sac"], "flapenv/HawkmothHover-v0", tiny_off_policy("sac"))
    monkeypatch.setattr("controllers.agents.training.evaluate_controller", fake_evaluate())
    run = copy_run(sac_run, tmp_path / "sac")
    assert train.main(["--resume", str(run), "--timesteps", "768", "--eval-freq", "0", "--checkpoint-freq", "0",
                       "--no-progress"]) == 0
    summ = strict_load(run / "summary.json")
    assert summ["resumed_from"]["replay_buffer"].endswith("replay_buffer.pkl") and summ["timesteps"] == 768
    rb = pickle.loads((run / "replay_buffer.pkl").read_bytes())
    assert rb.pos * rb.n_envs == 768  # the 512 transitions of before, then 256 new ones
    # a checkpoint has no replay buffer: resumed with an empty one, refilled before updating
    out = tmp_path / "from_ckpt"
    assert train.main(["--resume", str(sac_run / "checkpoints" / "sac_256_steps.zip"), "--out", str(out),
                       "--timesteps", "512", "--eval-freq", "0", "--checkpoint-freq", "0", "--no-progress"]) == 0
    assert strict_load(out / "summary.json")["resumed_from"]["replay_buffer"] is None
    # a replay buffer of another model is refused
    shutil.copy(out / "replay_buffer.pkl", run / "replay_buffer.pkl")
    assert train.main(["--resume", str(run), "--timesteps", "1024", "--no-progress"]) == 2
    with pytest.raises(SystemExit):  # --algo must agree with the resumed model
        train.parse_args(["--resume", str(run), "--algo", "td3"])


@pytest.mark.parametrize("algo", ["td3"])
def test_td3_trains_saves_and_evaluates(algo, tmp_path, monkeypatch):
    from controllers.agents import CONFIGS, SB3Policy

    monkeypatch.setitem(CONFIGS[algo], "flapenv/HawkmothHover-v0", tiny_off_policy(algo))
    out = tmp_path / algo
    assert train.main(["--algo", algo, "--timesteps", "256", "--eval-freq", "0", "--checkpoint-freq", "0",
                       "--out", str(out), "--episodes", "2", "--no-progress"]) == 0
    pol = SB3Policy.from_run(out, env_id="flapenv/HawkmothHover-v0")
    assert pol.name == "TD3" and strict_load(out / "summary.json")["final"]["episodes"] == 2


def test_default_run_directories_never_collide_and_latest_follows(tmp_path, monkeypatch):
    from controllers.benchmark.evaluate import default_agents
    from controllers.agents import RUN_NAME_RE, read_pointer, resolve_model_path

    monkeypatch.chdir(tmp_path)  # runs/ is relative to the working directory
    monkeypatch.setattr("controllers.agents.training.evaluate_controller", fake_evaluate())
    base = ["--timesteps", "512", "--eval-freq", "0", "--checkpoint-freq", "0"] + TINY
    assert train.main(base) == 0 and train.main(base) == 0  # same env, algo, seed, (likely) same second
    runs = sorted(p for p in (tmp_path / "runs").iterdir() if p.name != "hawkmoth__ppo")
    assert len(runs) == 2 and all(RUN_NAME_RE.fullmatch(p.name)["algo"] == "ppo" for p in runs)
    assert all(p.name.startswith("hawkmoth__ppo__s0__") for p in runs)
    latest = tmp_path / "runs" / "hawkmoth__ppo" / "latest"
    newest = runs[-1]  # the later timestamp, or the same one with "-2" appended
    assert read_pointer(latest) == newest.resolve()
    assert resolve_model_path(latest) == newest.resolve() / "model.zip"
    assert resolve_model_path(latest.parent).resolve() == newest.resolve() / "model.zip"  # runs/<env>__<algo>
    args = train.parse_args(["--resume", str(latest)])
    assert args.out.resolve() == newest.resolve() and args.same_dir and args.pointer == latest
    (label, pol), = default_agents("hawkmoth", Path("runs"))  # the evaluator's PPO row finds it
    assert label == "PPO" and Path(pol.source).resolve() == newest.resolve() / "model.zip"
    # --out writes exactly there and moves no pointer
    assert train.main(base + ["--out", "elsewhere"]) == 0
    assert (tmp_path / "elsewhere" / "model.zip").exists() and read_pointer(latest) == newest.resolve()


def test_latest_pointer_falls_back_to_a_text_file(tmp_path, monkeypatch):
    from controllers.agents import point_latest, read_pointer, resolve_model_path

    run = tmp_path / "runs" / "hawkmoth__sac__s3__20250101-000000"
    run.mkdir(parents=True)
    (run / "model.zip").write_bytes(b"")

    def no_symlinks(*a, **k):
        raise OSError("symlinks not supported here")
    monkeypatch.setattr("os.symlink", no_symlinks)
    ptr = tmp_path / "runs" / "hawkmoth__sac" / "latest"
    point_latest(ptr, run)
    assert not ptr.is_symlink() and ptr.read_text().strip() == "../hawkmoth__sac__s3__20250101-000000"
    assert read_pointer(ptr) == run.resolve() and resolve_model_path(ptr) == run.resolve() / "model.zip"


def test_progress_lines_and_tensorboard_metrics(tmp_path, capsys):
    import re

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tb = tmp_path / "tb"
    out = tmp_path / "run"
    assert train.main(["--timesteps", "1024", "--eval-freq", "512", "--checkpoint-freq", "0", "--out", str(out),
                       "--n-envs", "4", "--episodes", "2", "--progress-every", "0.001",
                       "--tensorboard", str(tb)]) == 0
    text = capsys.readouterr().out  # captured: stdout is not a terminal, so progress comes as lines
    lines = re.findall(r"^\[([\d,]+)/1,024 steps \d+%\] [\d,]+ steps/s, elapsed \d+:\d\d:\d\d, (.*)$", text, re.M)
    assert len(lines) >= 2 and lines[0][1] == "no evaluation yet"
    assert re.fullmatch(r"success \d+% at 512 steps", lines[-1][1])  # the periodic evaluation's result
    events = list(tb.rglob("events.out.tfevents.*"))
    assert events, "no TensorBoard events file"
    acc = EventAccumulator(str(events[0].parent)).Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"eval/success_rate", "eval/time_in_envelope_s", "eval/mean_cost", "eval/mean_effort"} <= tags
    # SB3's own, beside ours; rollout/success_rate: SB3 picked up the env's info["is_success"]
    assert {"rollout/ep_rew_mean", "rollout/success_rate"} <= tags
    assert [e.step for e in acc.Scalars("eval/success_rate")] == [512, 1024]


def test_old_module_paths_warn_and_still_serve():
    import controllers.rl as old_rl
    import controllers.training as old_training
    from controllers import agents
    from controllers.agents import storage
    from flapenv import jsonio

    for name in ("CONFIGS", "SB3Policy", "load_pair", "make_model", "with_overrides", "vecnormalize_path"):
        with pytest.warns(DeprecationWarning, match=f"controllers.rl.{name} is deprecated"):
            assert getattr(old_rl, name) is getattr(agents, name)
    with pytest.warns(DeprecationWarning, match="jsonio"):
        assert old_rl.strict_json is jsonio.jsonable and old_rl.write_atomic is jsonio.write_atomic
    with pytest.warns(DeprecationWarning, match="CONFIGS\\['ppo'\\]"):
        assert old_rl.PPO_CONFIGS is agents.CONFIGS["ppo"]
    with pytest.warns(DeprecationWarning, match="make_model"):
        assert callable(old_rl.make_ppo)
    with pytest.warns(DeprecationWarning, match="sb3_kwargs"):
        assert agents.PPOConfig().ppo_kwargs() == agents.PPOConfig().sb3_kwargs()
    with pytest.warns(DeprecationWarning, match="controllers.agents.training.main"):
        assert old_training.main is train.main
    with pytest.warns(DeprecationWarning, match="controllers.agents.storage.acquire_lock"):
        assert old_training.acquire_lock is storage.acquire_lock
    with pytest.warns(DeprecationWarning, match="jsonio"):
        assert old_training.strict is jsonio.jsonable
    with pytest.raises(AttributeError):
        old_rl.no_such_name  # noqa: B018


def test_every_task_has_a_configuration_for_every_algorithm():
    import flapenv.registry as registry
    from controllers.agents import ALGOS, CONFIGS, config_for

    for algo in ALGOS:
        for spec in registry.TASKS.values():
            cfg = config_for(algo, spec.alias)
            assert cfg.algo == algo and cfg is config_for(algo, spec.id)
            if spec.id in CONFIGS[algo]:
                assert cfg is CONFIGS[algo][spec.id]
            else:  # its flier's first configured task
                first = next(t for t in registry.TASKS.values() if t.flier == spec.flier and t.id in CONFIGS[algo])
                assert cfg is CONFIGS[algo][first.id]
    with pytest.raises(ValueError, match="algo"):
        config_for("dqn", "hawkmoth")


# --- settings and output locations refused before any work ----------------------------------------
@pytest.mark.parametrize("setting, match", [
    ("net_arch=0", "layer widths must be integers in [1, "),     # before: a zero-width layer, actions ignore the obs
    ("net_arch=-3", "layer widths must be integers in [1, "),    # before: torch RuntimeError traceback
    ("net_arch=64,0", "got 0"),
    ("log_std_init=1000", "log_std_init must be in [-10, 2]"),   # before: NaN after 1024 steps, nothing saved
    ("learning_rate=1e6", "learning_rate must be in (0, 0.1]"),
    ("batch_size=1", "batch_size must be >= 2"),
])
def test_settings_out_of_their_documented_range_are_refused(setting, match, tmp_path, capsys):
    with pytest.raises(SystemExit) as ex:
        train.parse_args(["--set", setting, "--out", str(tmp_path / "o")])
    assert ex.value.code == 2 and match in capsys.readouterr().err


@pytest.mark.parametrize("env, kwargs, match", [
    ("bird_climb", '{"climb_m": 0.01}', "climb_m"),       # before: TypeError traceback when the env was built
    ("hawkmoth", '{"perturbation": -1}', "perturbation must be"),
    ("hawkmoth", '{"render_mode": "x"}', "render_mode must be"),
    ("hawkmoth", '{"params": 3}', "params must be"),
])
def test_env_kwargs_are_checked_by_building_one_env(env, kwargs, match, tmp_path, capsys):
    with pytest.raises(SystemExit) as ex:
        train.parse_args(["--env", env, "--set", f"env_kwargs={kwargs}", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert ex.value.code == 2 and "--set env_kwargs=" in err and match in err and "Traceback" not in err
    assert "raised from the environment creator" not in err


@pytest.mark.parametrize("option", ["--tensorboard", "--json"])
def test_unwritable_output_locations_are_refused_before_any_work(option, tmp_path, capsys):
    # before: FileNotFoundError traceback (--tensorboard at the first log; --json after the whole run)
    (tmp_path / "f").write_text("")  # (root ignores permissions: a file in the way)
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as ex:
        train.parse_args([option, str(tmp_path / "f" / "sub"), "--out", str(out)])
    assert ex.value.code == 2 and option in capsys.readouterr().err
    assert not out.exists()  # refused before the run directory was made


def test_a_task_without_a_tuned_configuration_says_what_is_missing(tmp_path, monkeypatch, capsys):
    from controllers.agents import CONFIGS, SACConfig

    assert train.parse_args(["--env", "bird_climb", "--algo", "sac", "--out", str(tmp_path / "a")]).env == "bird_climb"
    for env_id in [k for k in CONFIGS["sac"] if "Bird" in k]:  # a flier with no tuned SAC setting at all
        monkeypatch.delitem(CONFIGS["sac"], env_id)
    with pytest.raises(SystemExit) as ex:
        train.parse_args(["--env", "bird_climb", "--algo", "sac", "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    # before: "allowed values: ..., bird_climb, ..." (the task was in the list it was refused from)
    assert ex.value.code == 2 and "no tuned sac configuration for bird_climb" in err and "--set" in err
    args = train.parse_args(["--env", "bird_climb", "--algo", "sac", "--set", "total_timesteps=1000",
                             "--out", str(tmp_path / "c")])
    assert args.overrides == {"total_timesteps": 1000}
    assert train.config_for("sac", "bird_climb", untuned=True) == SACConfig()


def test_help_says_saved_files_are_pickles_and_the_docstring_matches_the_configs():
    from controllers.agents import CONFIGS

    text = train.build_parser().format_help()
    assert "pickles" in text and "trust" in text
    n = CONFIGS["sac"]["flapenv/HawkmothHover-v0"].n_envs
    assert f"(the native vector env, {n} members)" in train.__doc__  # before: 4 (the config has 8)


# --- a resume never overwrites a later model, never relabels a run -----------------------------------
def _named_run(base_run, root, name="hawkmoth__ppo__s0__20250101-000000"):
    from controllers.agents import latest_pointer, point_latest

    run = copy_run(base_run, root / name)
    point_latest(latest_pointer(root, "hawkmoth", "ppo"), run)
    return run


def _files(d):
    return {p: p.read_bytes() for p in Path(d).rglob("*") if p.is_file() and p.name != ".lock"}


def test_resume_on_another_env_is_refused_and_forks_with_fork(base_run, tmp_path, monkeypatch, capsys):
    from controllers.agents import latest_pointer, read_pointer

    monkeypatch.setattr("controllers.agents.training.evaluate_controller", fake_evaluate())
    runs = tmp_path / "runs"
    run = _named_run(base_run, runs)
    before = _files(run)
    # before: accepted; overwrote the hover model, relabelled env_id, moved runs/hawkmoth__ppo/latest
    with pytest.raises(SystemExit) as ex:
        train.main(["--resume", str(run), "--env", "hawkmoth_altitude", "--timesteps", "1024"] + TINY)
    assert ex.value.code == 2 and "--fork" in capsys.readouterr().err
    assert train.main(["--resume", str(run), "--env", "hawkmoth_altitude", "--timesteps", "1024", "--fork",
                       "--eval-freq", "0", "--checkpoint-freq", "0"] + TINY) == 0
    assert _files(run) == before and read_pointer(latest_pointer(runs, "hawkmoth", "ppo")) == run.resolve()
    forked = read_pointer(latest_pointer(runs, "hawkmoth_altitude", "ppo"))
    assert forked.parent == runs.resolve() and forked.name.startswith("hawkmoth_altitude__ppo__s0__")
    summ = strict_load(forked / "summary.json")
    assert summ["env_id"] == "flapenv/HawkmothAltitude-v0" and summ["timesteps"] == 1024
    assert summ["resumed_from"]["model_sha256"] == sha256(before[run / "model.zip"])


def test_resume_from_an_earlier_model_into_its_run_is_refused(base_run, tmp_path, capsys):
    run = copy_run(base_run, tmp_path / "run")
    before = _files(run)
    for earlier in (run / "best_model.zip", run / "checkpoints" / "ppo_256_steps.zip"):
        # before: trained and replaced the run's later model.zip without a word
        assert train.main(["--resume", str(earlier), "--timesteps", "1024"] + TINY) == 2
        err = capsys.readouterr().err
        assert "earlier model than" in err and "--fork" in err
    assert _files(run) == before


def test_resume_of_a_pointer_to_a_finished_run_says_what_it_is(base_run, tmp_path, capsys):
    runs = tmp_path / "runs"
    _named_run(base_run, runs)
    killed = runs / "hawkmoth__ppo__s0__20250102-000000"  # a later run killed after its checkpoints
    (killed / "checkpoints").mkdir(parents=True)
    for f in ("ppo_256_steps.zip", "ppo_vecnormalize_256_steps.pkl", "ppo_512_steps.zip", "ppo_vecnormalize_512_steps.pkl"):
        shutil.copy(base_run / "checkpoints" / f, killed / "checkpoints" / f)
    shutil.copy(base_run / "progress.json", killed / "progress.json")
    before = _files(runs)
    # before: trained over the finished run (given --timesteps), or "already has 512 steps"
    assert train.main(["--resume", str(runs / "hawkmoth__ppo" / "latest")] + TINY) == 2
    err = capsys.readouterr().err
    assert "is a finished run (512 of 512 steps" in err and "--timesteps above 512" in err
    assert f"continue it with --resume {killed / 'checkpoints' / 'ppo_512_steps.zip'}" in err
    # a run directory without model.zip names its newest checkpoint (before: "no saved model" only)
    with pytest.raises(SystemExit):
        train.parse_args(["--resume", str(killed)])
    assert f"--resume {killed / 'checkpoints' / 'ppo_512_steps.zip'}" in capsys.readouterr().err
    args = train.parse_args(["--resume", str(killed / "checkpoints" / "ppo_512_steps.zip"), "--timesteps", "1024"])
    assert args.same_dir
    train._check_resume(args)  # the newest model of its run: continues in place
    with pytest.raises(train.RunError, match="earlier model"):
        train._check_resume(train.parse_args(["--resume", str(killed / "checkpoints" / "ppo_256_steps.zip"),
                                              "--timesteps", "1024"]))
    assert _files(runs) == before


# --- runs that die save what they have --------------------------------------------------------------
def test_a_run_whose_policy_diverges_saves_its_checkpoint_and_a_failed_summary(tmp_path, monkeypatch, capsys):
    import torch

    from controllers.agents import builders

    real = builders.make_model

    def diverging(*a, **k):  # the first update leaves NaN weights (as learning_rate=1e6 did)
        model = real(*a, **k)
        update = model.train

        def train_then_nan():
            update()
            with torch.no_grad():
                for p in model.policy.parameters():
                    p.fill_(float("nan"))
        model.train = train_then_nan
        return model
    monkeypatch.setattr("controllers.agents.training.make_model", diverging)
    out = tmp_path / "run"
    rc = train.main(["--timesteps", "1024", "--n-envs", "2", "--checkpoint-freq", "256", "--eval-freq", "0",
                     "--out", str(out), "--episodes", "2", "--no-progress"])
    err = capsys.readouterr().err
    # before: a ValueError traceback from torch after 1024 steps, no model, no summary
    assert rc == 1 and "training failed at 2" in err and "non-finite" in err and "Traceback" not in err
    assert "ppo_256_steps.zip" in err and not (out / "model.zip").exists()
    summ = strict_load(out / "summary.json")
    assert summ["status"] == "failed" and "diverged" in summ["error"] and summ["checkpoints"] == [256]
    model, _, _ = load_pair(out / "checkpoints" / "ppo_256_steps.zip")  # the last good state loads
    assert model.num_timesteps == 256 and not list(out.rglob("*.tmp"))


def test_a_run_that_raises_mid_training_saves_its_model_marked_failed(tmp_path, monkeypatch, capsys):
    def broken(*a, **k):
        raise RuntimeError("evaluation env lost")
    monkeypatch.setattr("controllers.agents.training.evaluate_controller", broken)
    out = tmp_path / "run"
    rc = train.main(["--timesteps", "1024", "--n-envs", "2", "--checkpoint-freq", "0", "--eval-freq", "256",
                     "--out", str(out), "--episodes", "2", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 1 and "RuntimeError: evaluation env lost" in err and "Traceback" not in err
    summ = strict_load(out / "summary.json")
    assert summ["status"] == "failed" and summ["timesteps"] == 256 and "evaluation env lost" in summ["error"]
    model, _, _ = load_pair(out)
    assert policy_digest(model) == summ["policy_sha256"] and summ["files"]["model.zip"] == sha256(
        (out / "model.zip").read_bytes())


# --- TensorBoard: the final evaluation, and a resumed run logging on; time over segments ------------
def test_final_evaluation_is_logged_and_a_resumed_run_keeps_logging(tmp_path, monkeypatch, capsys):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    monkeypatch.setattr("controllers.agents.training.evaluate_controller", fake_evaluate(0.5))
    out = tmp_path / "run"
    base = ["--eval-freq", "0", "--checkpoint-freq", "0", "--n-envs", "2", "--episodes", "2", "--no-progress"]
    assert train.main(["--timesteps", "256", "--out", str(out), "--tensorboard"] + base) == 0
    capsys.readouterr()
    assert train.main(["--resume", str(out), "--timesteps", "512"] + base) == 0  # no --tensorboard given again
    text = capsys.readouterr().out
    steps = []
    for ev in sorted((out / "tb").rglob("events.out.tfevents.*")):
        acc = EventAccumulator(str(ev)).Reload()
        if "eval/success_rate" in acc.Tags()["scalars"]:
            steps += [e.step for e in acc.Scalars("eval/success_rate")]
    # before: no eval/* at all (the final evaluation was never logged), no events from the resumed run
    assert sorted(steps) == [256, 512]
    summ = strict_load(out / "summary.json")
    assert summ["segments"] == 2 and summ["train_seconds_total"] > summ["train_seconds"] > 0
    assert "over 2 segments (this one" in text  # before: the last segment's time only
