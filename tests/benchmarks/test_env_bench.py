"""Environment throughput (``pytest -m bench -s tests/benchmarks/test_env_bench.py``).

For each env: scalar env-steps/s, native vector env-steps/s for N = 64, 256, 1024, and the raw
cost of integrating the model over the same simulated time (``task.advance`` alone), so that
the env's own overhead is reported as a ratio measured in the same run.
"""

import time

import gymnasium as gym
import numpy as np
import pytest

import flapenv

pytestmark = pytest.mark.bench

IDS = [i for i in (flapenv.HAWKMOTH_ID, flapenv.BIRD_ID) if i in gym.registry]


def _rate(fn, min_s=2.0):
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_s:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


@pytest.mark.parametrize("env_id", IDS)
def test_env_throughput(env_id):
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, np.float32)
    scalar = _rate(lambda: env.step(a))
    core = env.core
    x, u = core.x.copy(), np.tile(env.task.u_trim, (1, 1))
    t = core.t_abs()
    raw1 = _rate(lambda: env.task.advance(t, x, u, core.h, core.m))
    beats = core.cfg.decisions_per_wingbeat
    print(f"\n{env_id}: scalar {scalar:.0f} env-steps/s ({scalar / beats:.1f} wingbeats/s); raw model "
          f"{raw1:.0f} intervals/s -> env overhead {raw1 / scalar - 1:.1%}")
    for N in (64, 256, 1024):
        v = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point")
        v.reset(seed=0)
        A = np.zeros((N,) + env.action_space.shape)
        r = _rate(lambda: v.step(A))
        c = v.core
        X, U, T = c.x.copy(), np.tile(v.task.u_trim, (N, 1)), c.t_abs()
        raw = _rate(lambda: v.task.advance(T, X, U, c.h, c.m))
        print(f"  vector N={N}: {r * N:.0f} env-steps/s ({r * N / beats:.0f} wingbeats/s); raw model "
              f"{raw * N:.0f} member-intervals/s -> env overhead {raw / r - 1:.1%}")


@pytest.mark.parametrize("env_id", IDS)
def test_soak_million_random_steps(env_id):
    """10⁶ random-action env steps (1000 members × 1000 decisions): no non-finite output."""
    v = gym.make_vec(env_id, num_envs=1000, vectorization_mode="vector_entry_point")
    v.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(1000):
        obs, r, term, trunc, _ = v.step(rng.uniform(-1, 1, v.action_space.shape))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
    print(f"\n{env_id}: 1e6 random steps finite ({time.perf_counter() - t0:.0f} s)")
