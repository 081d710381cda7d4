"""Environment throughput, with Gymnasium's CartPole-v1 timed in the same run
(``python -m pytest -m bench -s tests/benchmarks/test_env_bench.py``).

Reports env-steps/s (and wingbeats/s) for the scalar env (with ``action_space.sample()`` each
step, and with the actions drawn beforehand: Gymnasium's Box sampler alone costs more than
CartPole's whole step), the native vector env at
N = 64, 256, 1024, SB3's ``make_vec_env(id, n_envs=4)`` (scalar envs in a DummyVecEnv) and the
raw model (``flier.advance`` over the same simulated time), so the env's own overhead is a
ratio measured in the same run; and the start-up time of a fresh process (warm numba cache).
"""

import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest

import flapenv
from flapenv.models._threads import available_cores

pytestmark = pytest.mark.bench

IDS = ["CartPole-v1", flapenv.HAWKMOTH_ID, flapenv.BIRD_ID]
RESULTS = {}


def _rate(fn, min_s=1.5):
    fn()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_s:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


def _vector_rate(env_id, N, **kw):
    """env-steps/s of the native vector env with N members (eight action batches drawn once)."""
    v = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point", **kw)
    v.reset(seed=0)
    acts = [v.action_space.sample() for _ in range(8)]
    i = [0]

    def vstep():
        v.step(acts[i[0] % 8])
        i[0] += 1

    return _rate(vstep) * N, v


def _beats(env_id):
    if env_id == "CartPole-v1":
        return None
    return gym.make(env_id).unwrapped.core.cfg.decisions_per_wingbeat


@pytest.mark.parametrize("env_id", IDS)
def test_env_throughput(env_id):
    rng = np.random.default_rng(0)
    env = gym.make(env_id)
    env.reset(seed=0)
    space = env.action_space

    def scalar_step():
        _, _, term, trunc, _ = env.step(space.sample())
        if term or trunc:
            env.reset()

    # Gymnasium's Box.sample() costs ~16 µs, Discrete's ~1 µs: drawn beforehand, the env alone
    drawn = [space.sample() for _ in range(16)]
    j = [0]

    def scalar_step_drawn():
        _, _, term, trunc, _ = env.step(drawn[j[0] % 16])
        j[0] += 1
        if term or trunc:
            env.reset()

    row = {"scalar": _rate(scalar_step), "scalar, actions drawn": _rate(scalar_step_drawn)}
    for N in (64, 256, 1024):
        row[f"N={N}"] = _vector_rate(env_id, N)[0]
    from stable_baselines3.common.env_util import make_vec_env

    sb = make_vec_env(env_id, n_envs=4, seed=0)
    sb.reset()
    acts = np.stack([sb.action_space.sample() for _ in range(4)])
    row["sb3 x4"] = _rate(lambda: sb.step(acts)) * 4
    if env_id != "CartPole-v1":
        core = gym.make_vec(env_id, num_envs=1024, vectorization_mode="vector_entry_point").unwrapped.core
        task = core.task
        X, U, T = core.x.copy(), np.tile(task.u_trim, (1024, 1)), core.t_abs()
        ones = np.ones(1024)
        row["raw N=1024"] = _rate(lambda: task.flier.advance_raw(T, X, U, core.h, core.m, None, ones, ones)) * 1024
        c1 = env.unwrapped.core
        x1, u1, t1, one = c1.x.copy(), task.u_trim[None].copy(), c1.t_abs(), np.ones(1)
        row["raw N=1"] = _rate(lambda: c1.task.flier.advance_raw(t1, x1, u1, c1.h, c1.m, None, one, one))
    RESULTS[env_id] = row
    beats = _beats(env_id)
    print(f"\n{env_id}: " + ", ".join(f"{k} {v:,.0f}" for k, v in row.items()) + " env-steps/s"
          + (f" ({beats} decisions per wingbeat)" if beats else ""))


def test_report_ratios():
    if len(RESULTS) < len(IDS):
        pytest.skip("run with the throughput tests")
    cp = RESULTS["CartPole-v1"]
    cols = ["scalar", "scalar, actions drawn", "N=64", "N=256", "N=1024", "sb3 x4"]
    print("\n| env | " + " | ".join(cols) + " | env overhead (N=1 / N=1024) |")
    print("|---|" + "---|" * (len(cols) + 1))
    for env_id, row in RESULTS.items():
        beats = _beats(env_id)
        cells = []
        for c in cols:
            s = f"{row[c]:,.0f}"
            if beats:
                s += f" ({row[c] / beats:,.0f} wb/s, {row[c] / cp[c]:.4f}× CartPole)"
            cells.append(s)
        ovh = f"{row['raw N=1'] / row['scalar'] - 1:.0%} / {row['raw N=1024'] / row['N=1024'] - 1:.0%}" if beats else "—"
        print(f"| {env_id} | " + " | ".join(cells) + f" | {ovh} |")


@pytest.mark.parametrize("env_id", [flapenv.HAWKMOTH_ID, flapenv.BIRD_ID])
def test_thread_scaling(env_id):
    """Native vector env at N = 1024 per ``num_threads`` (1, 2 and all cores where more exist),
    and the raw physics (``advance_raw``) beside it: env-steps/s and the speed-up over one thread."""
    counts = sorted({1, 2, available_cores()})
    rows = {}
    for k in counts:
        env_rate, v = _vector_rate(env_id, 1024, num_threads=k)
        core = v.unwrapped.core
        X, U, T, ones = core.x.copy(), np.tile(core.task.u_trim, (1024, 1)), core.t_abs(), np.ones(1024)
        raw = _rate(lambda: core.task.flier.advance_raw(T, X, U, core.h, core.m, None, ones, ones, k)) * 1024
        rows[k] = (env_rate, raw)
    print(f"\n{env_id}, N = 1024, {available_cores()} cores: " + "; ".join(
        f"{k} thread(s) {env:,.0f} env-steps/s ({env / rows[1][0]:.2f}×), physics {raw:,.0f} ({raw / rows[1][1]:.2f}×)"
        for k, (env, raw) in rows.items()))


@pytest.mark.parametrize("env_id", [flapenv.HAWKMOTH_ID, flapenv.BIRD_ID])
def test_fresh_process_start(env_id):
    """``import flapenv; gym.make; reset; step`` in a new interpreter, warm numba cache."""
    code = ("import time; t0 = time.perf_counter(); import gymnasium as gym, flapenv, numpy as np; "
            f"e = gym.make({env_id!r}); e.reset(seed=0); e.step(np.zeros(2, np.float32)); "
            "print(time.perf_counter() - t0)")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # warm the cache
    times = []
    for _ in range(3):
        out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
        times.append(float(out.stdout.strip().splitlines()[-1]))
    print(f"\n{env_id}: fresh process import + make + reset + step: {min(times):.2f} s (min of 3, warm cache)")
