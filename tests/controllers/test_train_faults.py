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
