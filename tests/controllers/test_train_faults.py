"""Fault injection for train.py: real subprocesses, SIGINT mid-run and during the final
evaluation, a second run on a directory a live run holds, and resuming the interrupted run.
Nothing may be lost or mixed: checked by the SHA-256 of the saved files and of the policy
parameters (``controllers.agents.storage.policy_digest``).
"""

import json
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from controllers.agents.storage import load_pair, policy_digest, sha256, vecnormalize_path

ROOT = Path(__file__).resolve().parents[2]
TINY = ["--n-envs", "4", "--episodes", "2", "--no-progress"]  # one rollout = 512 steps


def _reject(s):
    raise ValueError(f"non-strict JSON constant {s}")


class Run:
    """``python train.py ...`` with its output collected line by line."""

    def __init__(self, *args):
        self.proc = subprocess.Popen(
            [sys.executable, "-u", str(ROOT / "train.py"), *map(str, args)], cwd=ROOT, text=True,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            # a background shell starts children with SIGINT ignored: give train.py the default
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.lines, self.err_lines = [], []
        self._t = threading.Thread(target=lambda: self.lines.extend(iter(self.proc.stdout.readline, "")), daemon=True)
        self._te = threading.Thread(target=lambda: self.err_lines.extend(iter(self.proc.stderr.readline, "")), daemon=True)
        self._t.start()
        self._te.start()  # both pipes drained: a full stderr pipe would block the child

    def wait_for(self, text, timeout=120):
        t0 = time.monotonic()
        while not any(text in ln for ln in self.lines):
            if self.proc.poll() is not None and not self._t.is_alive():
                raise AssertionError(f"train.py ended ({self.proc.returncode}) before printing {text!r}:\n"
                                     + "".join(self.lines) + "".join(self.err_lines))
            if time.monotonic() - t0 > timeout:
                raise AssertionError(f"no {text!r} after {timeout} s:\n" + "".join(self.lines))
            time.sleep(0.05)

    def finish(self, timeout=120):
        rc = self.proc.wait(timeout=timeout)
        self._t.join(timeout=10)
        self._te.join(timeout=10)
        self.err = "".join(self.err_lines)
        self.out = "".join(self.lines)
        return rc


def check_run_dir(run):
    """Every saved model sits beside its own statistics and the summary describes the files on disk."""
    summ = json.loads((run / "summary.json").read_text(), parse_constant=_reject)
    for name, digest in summ["files"].items():
        assert sha256((run / name).read_bytes()) == digest, f"{name} is not the file the summary describes"
    for mp in [run / "model.zip", run / "best_model.zip", *sorted((run / "checkpoints").glob("*.zip"))]:
        if mp.exists():
            vn = pickle.loads(vecnormalize_path(mp).read_bytes())
            assert vn.model_sha256 == sha256(mp.read_bytes()), f"{vecnormalize_path(mp).name} is not {mp.name}'s"
    model, _, _ = load_pair(run)
    assert policy_digest(model) == summ["policy_sha256"] and model.num_timesteps == summ["timesteps"]
    assert not list(run.rglob("*.tmp"))
    return summ, model


@pytest.fixture(scope="module")
def interrupted_run(tmp_path_factory):
    """A long run, a second run on its directory while it lives, then SIGINT mid-run."""
    out = tmp_path_factory.mktemp("faults") / "hawkmoth"
    a = Run("--timesteps", 10**7, "--eval-freq", 0, "--checkpoint-freq", 512, "--out", out, "--seeds", 3, *TINY)
    a.wait_for("training flapenv/HawkmothHover-v0")
    b = Run("--timesteps", 512, "--eval-freq", 0, "--checkpoint-freq", 0, "--out", out, "--seeds", 4, *TINY)
    rc_b = b.finish()
    a.wait_for("[512] checkpoint")  # the first rollout is done: the update to come must not be lost
    a.proc.send_signal(signal.SIGINT)
    rc_a = a.finish()
    return out, a, rc_a, b, rc_b


def test_second_run_on_a_live_run_directory_is_refused(interrupted_run):
    out, a, rc_a, b, rc_b = interrupted_run
    # before: both runs exited 0 and their files ended up mixed
    assert rc_b == 3 and "in use by another train.py run" in b.err and f"pid {a.proc.pid}" in b.err
    assert "Traceback" not in b.err
    assert not any(out.rglob(".*.tmp")) and "seed\": 4" not in (out / "progress.json").read_text()


def test_sigint_mid_run_saves_model_statistics_and_summary(interrupted_run):
    out, a, rc_a, b, rc_b = interrupted_run
    # before: KeyboardInterrupt traceback, no model, no summary
    assert rc_a == 130 and "Traceback" not in a.err, a.err
    assert f"resume with: python train.py --resume {out}" in a.out
    summ, model = check_run_dir(out)
    assert summ["interrupted"] and summ["interrupted_during"] == "training" and summ["final"] is None
    # one checkpoint per 512-step rollout, each saved just before its rollout's PPO update (the
    # run goes on while the second run starts: how many rollouts it completes depends on timing)
    ckpts = summ["checkpoints"]
    assert ckpts == list(range(512, 512 * len(ckpts) + 1, 512)) and model.num_timesteps >= ckpts[-1]
    last = max(c for c in ckpts if c < model.num_timesteps) if model.num_timesteps > 512 else None
    if last is not None:  # (None: the signal came while the first checkpoint was being saved)
        ck, _, _ = load_pair(out / "checkpoints" / f"ppo_{last}_steps.zip")
        assert policy_digest(model) != policy_digest(ck)  # the PPO update after the checkpoint was kept


def test_sigint_in_final_evaluation_of_resumed_run_leaves_a_consistent_directory(interrupted_run):
    out, a, rc_a, b, rc_b = interrupted_run
    before, _ = check_run_dir(out)
    start = before["timesteps"]
    # 1000 evaluation episodes (seconds, not the milliseconds of 2): the signal surely lands inside
    r = Run("--resume", out, "--timesteps", start + 1, "--eval-freq", 0, "--checkpoint-freq", 0, *TINY,
            "--episodes", 1000)
    r.wait_for("final evaluation over")
    r.proc.send_signal(signal.SIGINT)
    assert r.finish() == 130 and "Traceback" not in r.err, r.err
    # before: the new model.zip stood beside the previous run's summary.json
    summ, model = check_run_dir(out)
    assert summ["interrupted_during"] == "final evaluation" and summ["final"] is None and not summ["complete"]
    assert summ["timesteps"] == model.num_timesteps >= start + 1
    assert summ["resumed_from"]["policy_sha256"] == before["policy_sha256"]  # resumed from exactly those weights
    assert summ["resumed_from"]["vecnormalize_sha256"] == before["files"]["vecnormalize.pkl"]
    assert summ["history"][: len(before["history"])] == before["history"]
    assert summ["env_id"] == "flapenv/HawkmothHover-v0" and summ["seed"] == 3  # env and seed of the resumed run
    assert "evaluate the saved policy" in r.out


def test_sigint_mid_sac_run_saves_its_replay_buffer_and_resume_continues_it(tmp_path):
    """SAC (off-policy): the interrupted run keeps its replay buffer, tagged with the model, and
    the resumed run appends to it (tiny budget: still in the random-action warm-up)."""
    out = tmp_path / "sac"
    a = Run("--algo", "sac", "--timesteps", 10**6, "--eval-freq", 0, "--checkpoint-freq", 256, "--out", out,
            "--n-envs", 2, "--episodes", 2, "--no-progress")
    a.wait_for("[256] checkpoint")
    a.proc.send_signal(signal.SIGINT)
    assert a.finish() == 130 and "Traceback" not in a.err, a.err
    summ, model = check_run_dir(out)
    assert type(model).__name__ == "SAC" and summ["algo"] == "sac" and summ["interrupted_during"] == "training"
    rb = pickle.loads((out / "replay_buffer.pkl").read_bytes())
    assert rb.model_sha256 == sha256((out / "model.zip").read_bytes()) == summ["files"]["model.zip"]
    n = summ["timesteps"]
    assert rb.pos * 2 == n - 2  # every transition but the last step's (training stopped before storing it)
    r = Run("--resume", out, "--timesteps", n + 64, "--eval-freq", 0, "--checkpoint-freq", 0, "--episodes", 2,
            "--no-progress")
    assert r.finish() == 0, r.err
    summ2, _ = check_run_dir(out)
    assert summ2["resumed_from"]["replay_buffer"] == str(out / "replay_buffer.pkl") and summ2["n_envs"] == 2
    rb2 = pickle.loads((out / "replay_buffer.pkl").read_bytes())
    assert rb2.pos * 2 == n - 2 + 64


# --- the filesystem fails: a full disk and unwritable places at every save point ----------------------
FAST = ["--n-envs", "2", "--episodes", "2", "--no-progress"]  # one rollout = 256 steps


def _run_files(d):
    return {p.relative_to(d).as_posix(): p.read_bytes() for p in Path(d).rglob("*") if p.is_file() and p.name != ".lock"}


def _limited(limit_bytes):
    """preexec_fn: files may grow to ``limit_bytes`` (``ulimit -f``); a write beyond fails with
    EFBIG instead of killing the process (SIGXFSZ ignored, as Python itself does)."""
    import resource

    def pre():
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return pre


def _train_limited(limit_bytes, *args):
    return subprocess.run([sys.executable, str(ROOT / "train.py"), *map(str, args)], cwd=ROOT, text=True,
                          capture_output=True, timeout=300, preexec_fn=_limited(limit_bytes))


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A finished run of 256 steps (2 envs): model, statistics, summary, checkpoint and best model."""
    from controllers.agents import training

    out = tmp_path_factory.mktemp("small") / "run"
    assert training.main(["--timesteps", "256", "--eval-freq", "256", "--checkpoint-freq", "256",
                          "--out", str(out)] + FAST) == 0
    return out


def _assert_previous_state(run, before):
    """The files of ``before`` are all there, byte for byte, and the run loads as it did."""
    after = _run_files(run)
    for name in ("model.zip", "vecnormalize.pkl"):
        assert after[name] == before[name], f"{name} changed"
    check_run_dir(run)  # (a new best model may have been saved before the failure: the summary says so)


def test_full_disk_in_the_final_save_of_a_resumed_run_keeps_the_previous_state(small_run, tmp_path):
    import shutil

    from controllers.agents import training

    run = tmp_path / "run"
    shutil.copytree(small_run, run, ignore=shutil.ignore_patterns(".lock"))
    before = _run_files(run)
    assert len(before["vecnormalize.pkl"]) < 100_000 < len(before["model.zip"])
    # ulimit -f: the statistics fit, the model does not (before: new vecnormalize.pkl beside the
    # old model.zip, summary.json deleted: neither loadable nor resumable)
    r = _train_limited(100_000, "--resume", run, "--timesteps", 512, "--eval-freq", 0, "--checkpoint-freq", 0, *FAST)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "cannot write" in r.stderr and "model.zip" in r.stderr and "intact" in r.stderr
    _assert_previous_state(run, before)
    assert strict_load(run / "progress.json")["status"] == "failed"
    # and it resumes
    assert training.main(["--resume", str(run), "--timesteps", "512", "--eval-freq", "0", "--checkpoint-freq", "0"]
                         + FAST) == 0
    summ, model = check_run_dir(run)
    assert summ["status"] == "complete" and model.num_timesteps == 512


def test_full_disk_at_the_first_checkpoint_of_a_fresh_run_is_an_error_without_orphans(tmp_path):
    out = tmp_path / "run"
    # before: OSError traceback, checkpoints/ppo_vecnormalize_256_steps.pkl without its model
    r = _train_limited(20_000, "--timesteps", 2048, "--checkpoint-freq", 256, "--eval-freq", 0, "--out", out, *FAST)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "training failed at 256 steps: cannot write" in r.stderr and "ppo_256_steps.zip" in r.stderr
    assert not list((out / "checkpoints").glob("*")) and not list(out.rglob("*.tmp"))
    assert not (out / "model.zip").exists() and not (out / "vecnormalize.pkl").exists()
    assert strict_load(out / "summary.json")["status"] == "failed"


def strict_load(path):
    return json.loads(path.read_text(), parse_constant=_reject)


@pytest.fixture
def fail_writes(monkeypatch):
    """``fail_writes(name, k, how)``: the k-th write of a file named ``name`` fails, as on a full
    disk (``"full"``: ENOSPC once its bytes are out, at the flush to disk) or in an unwritable
    directory (``"unwritable"``: EACCES when its temporary file is created)."""
    import errno
    import os
    import tempfile

    real_fsync, real_mkstemp = os.fsync, tempfile.mkstemp
    rules = []

    def hit(name, kind):
        for rule in rules:
            if rule["name"] == name and rule["how"] == kind:
                rule["seen"] += 1
                if rule["seen"] == rule["k"]:
                    return True
        return False

    def fsync(fd):
        name = os.path.basename(os.readlink(f"/proc/self/fd/{fd}"))
        if name.endswith(".tmp") and hit(name[1:].rsplit(".", 2)[0], "full"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_fsync(fd)

    def mkstemp(*a, prefix=None, **k):
        if prefix and prefix.startswith(".") and hit(prefix[1:-1], "unwritable"):
            raise PermissionError(errno.EACCES, "Permission denied")
        return real_mkstemp(*a, prefix=prefix, **k)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)

    def add(name, k=1, how="full"):
        rules.append(dict(name=name, k=k, how=how, seen=0))
    return add


@pytest.mark.parametrize("point, name, k, how", [
    ("checkpoint", "ppo_512_steps.zip", 1, "full"),
    ("best model", "best_model.zip", 1, "full"),
    ("final save", "model.zip", 1, "unwritable"),
    ("summary with the best model", "summary.json", 1, "full"),
    ("summary after the final evaluation", "summary.json", 3, "full"),  # (2: the final save)
])
def test_a_failed_save_at_each_save_point_leaves_a_loadable_resumable_run(small_run, tmp_path, monkeypatch,
                                                                           fail_writes, capsys, point, name, k, how):
    import shutil

    from controllers.agents import training

    def better(policy, env_id, n_episodes=100, seed=0, **kw):  # every periodic evaluation a new best
        better.calls += 1
        return {"success_rate": min(1.0, 0.5 + 0.1 * better.calls), "terminated_rate": 0.0,
                "mean_time_in_envelope_s": 1.0, "mean_cost": 1.0, "mean_effort": 0.0, "mean_final_deviation": 0.0,
                "episodes": n_episodes, "episode_s": 1.0}
    better.calls = 0
    monkeypatch.setattr("controllers.agents.training.evaluate_controller", better)
    run = tmp_path / "run"
    shutil.copytree(small_run, run, ignore=shutil.ignore_patterns(".lock"))
    before = _run_files(run)
    fail_writes(name, k, how)
    rc = training.main(["--resume", str(run), "--timesteps", "768", "--eval-freq", "512", "--checkpoint-freq", "512"]
                       + FAST)
    err = capsys.readouterr().err
    assert rc == 1 and f"cannot write {run}" in err and name in err, err
    assert not list(run.rglob("*.tmp"))
    for pkl in run.rglob("*vecnormalize*.pkl"):  # no statistics without their model
        assert any(z.is_file() and vecnormalize_path(z) == pkl for z in pkl.parent.glob("*.zip")), pkl
    if point == "summary after the final evaluation":  # the final save landed whole: model, statistics, summary
        summ, model = check_run_dir(run)
        assert summ["status"] == "saved" and model.num_timesteps == 768
    else:
        _assert_previous_state(run, before)
        model, _, _ = load_pair(run)
        assert model.num_timesteps == 256
        if point == "final save":  # (one real resume after a failure: it continues from the saved state)
            monkeypatch.undo()
            assert training.main(["--resume", str(run), "--timesteps", "768", "--eval-freq", "0",
                                  "--checkpoint-freq", "0"] + FAST) == 0
            assert check_run_dir(run)[1].num_timesteps == 768


def test_an_unwritable_checkpoint_directory_stops_the_run_with_a_clear_error(tmp_path, capsys):
    from controllers.agents import training

    out = tmp_path / "run"
    out.mkdir()
    (out / "checkpoints").write_text("")  # (root ignores permissions: a file where the directory goes)
    rc = training.main(["--timesteps", "512", "--checkpoint-freq", "256", "--eval-freq", "0", "--out", str(out)] + FAST)
    err = capsys.readouterr().err
    assert rc == 1 and "cannot write" in err and "checkpoints" in err and "Traceback" not in err
    assert not (out / "model.zip").exists() and strict_load(out / "summary.json")["status"] == "failed"
