"""train.py in-process: argument validation, the run directory (lock, refusal, file pairs),
strict JSON, and --resume from every kind of saved file (issue 10, points 1, 3, 4, 5).

The subprocess fault injection (SIGINT, concurrent runs) is in test_train_faults.py.
"""

import json
import os
import pickle
import shutil

import numpy as np
import pytest

import train
from controllers.ppo import load_pair, policy_digest, sha256, vecnormalize_path

TINY = ["--n-envs", "4", "--eval-episodes", "2", "--no-progress"]  # one rollout = 4 x 128 = 512 steps
# 512-sample rollouts against the config's 1024 batch: SB3 warns, harmlessly, for these tiny runs
pytestmark = pytest.mark.filterwarnings("ignore:You have specified a mini-batch size")


def _reject(s):
    raise ValueError(f"non-strict JSON constant {s}")


def strict_load(path):
    return json.loads(path.read_text(), parse_constant=_reject)


def fake_evaluate(success_rate=0.0):
    """A constant stand-in for controllers.evaluate.evaluate_policy (ties on purpose, and fast)."""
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
    rc = train.main(["--timesteps", "512", "--eval-freq", "512", "--checkpoint-freq", "256", "--out", str(out)] + TINY)
    assert rc == 0
    return out


def copy_run(src, dst):
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".lock"))
    return dst


# --- point 4: argparse errors --------------------------------------------------------------------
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
])
def test_bad_arguments_are_argparse_errors(argv, match, capsys, tmp_path):
    with pytest.raises(SystemExit) as ex:
        train.parse_args(argv + ["--out", str(tmp_path / "o")])
    assert ex.value.code == 2
    assert match in capsys.readouterr().err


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


# --- points 1 and 5: the files of a run belong together; strict JSON ----------------------------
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


# --- point 3: --resume finds the statistics of the file it resumes -----------------------------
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
    monkeypatch.setattr("controllers.evaluate.evaluate_policy", ev)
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
    monkeypatch.setattr("controllers.evaluate.evaluate_policy", fake_evaluate())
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
