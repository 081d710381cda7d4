"""RL benchmark: PPO, SAC and TD3 side by side on both envs with the tuned configurations of
``controllers.agents.CONFIGS`` (``python -m pytest -m bench -s tests/benchmarks/test_rl_bench.py``),
and the throughput of the common stable-baselines3 paths.

Training: ``train.py --algo <algo> --env <env>`` as the user runs it (in-process, its own run
directory), reporting the steps, the wall time of training, and the final evaluation over 100
seeded episodes (success with its Wilson 95 % interval, mean cost). ``RL_BENCH_ALGOS`` /
``RL_BENCH_ENVS`` (comma-separated) pick a subset; ``RL_BENCH_TIMESTEPS_<ALGO>_<ENV>`` (e.g.
``RL_BENCH_TIMESTEPS_SAC_BIRD=20000``) overrides a budget. Target: SAC stabilises the hover
(≥ 95 % success over the 100 episodes) in ≤ 15 min on 2 cores; the success is asserted, the wall
time reported (no wall-clock asserts).

Throughput: env-steps/s (and wingbeats/s) with random actions of SB3's ``make_vec_env(id,
n_envs=4)`` (scalar envs in a DummyVecEnv), ``SubprocVecEnv`` with 2 processes, and the native
adapter ``SB3VecEnv`` over 64 members, measured in one run.
"""

import os
import time

import gymnasium as gym
import numpy as np
import pytest

import flapenv

pytestmark = pytest.mark.bench

ENVS = {"hawkmoth": flapenv.HAWKMOTH_ID, "bird": flapenv.BIRD_ID}
ALGOS = ("ppo", "sac", "td3")
TRAIN, PATHS = {}, {}


def _pick(var, default):
    v = os.environ.get(var)
    return [s.strip() for s in v.split(",") if s.strip()] if v else list(default)


def _rate(venv, n_envs, min_s=2.0):
    """env-steps/s of ``venv.step`` with random actions (after a warm-up)."""
    rng = np.random.default_rng(0)
    shape = (n_envs,) + venv.action_space.shape
    acts = [rng.uniform(-1, 1, shape).astype(np.float32) for _ in range(16)]
    venv.reset()
    for a in acts:
        venv.step(a)
    k, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < min_s:
        venv.step(acts[k % 16])
        k += 1
    return k * n_envs / (time.perf_counter() - t0)


@pytest.mark.parametrize("alias", list(ENVS))
def test_sb3_path_throughput(alias):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from flapenv.envs.sb3 import SB3VecEnv

    env_id = ENVS[alias]
    D = gym.make(env_id).unwrapped.core.cfg.decisions_per_wingbeat
    paths = {
        "make_vec_env, 4 scalar envs (DummyVecEnv)": lambda: (make_vec_env(env_id, n_envs=4, seed=0), 4),
        "SubprocVecEnv, 2 processes": lambda: (make_vec_env(env_id, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                                                            vec_env_kwargs=dict(start_method="fork")), 2),
        "SB3VecEnv, native vector env, 64 members": lambda: (SB3VecEnv(gym.make_vec(
            env_id, num_envs=64, vectorization_mode="vector_entry_point"), seed=0), 64),
    }
    rows = {}
    for name, make in paths.items():
        venv, n = make()
        try:
            rows[name] = _rate(venv, n)
        finally:
            venv.close()
    PATHS[alias] = rows
    print(f"\n{env_id}: SB3 paths, random actions")
    print("| path | env-steps/s | wingbeats/s |")
    print("|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r:,.0f} | {r / D:,.0f} |")
    assert all(r > 0 for r in rows.values())


CASES = [(a, e) for e in _pick("RL_BENCH_ENVS", ENVS) for a in _pick("RL_BENCH_ALGOS", ALGOS)]


@pytest.mark.parametrize("algo, alias", CASES, ids=[f"{a}-{e}" for a, e in CASES])
def test_train_and_evaluate(algo, alias, tmp_path):
    import json

    from controllers.agents import training as train
    from controllers.agents import CONFIGS

    cfg = CONFIGS[algo][ENVS[alias]]
    steps = int(os.environ.get(f"RL_BENCH_TIMESTEPS_{algo.upper()}_{alias.upper()}", cfg.total_timesteps))
    out = tmp_path / f"{alias}__{algo}"
    t0 = time.perf_counter()
    rc = train.main(["--algo", algo, "--env", alias, "--timesteps", str(steps), "--out", str(out), "--seeds", "0",
                     "--no-progress"])
    wall = time.perf_counter() - t0
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    fin = s["final"]
    TRAIN[(alias, algo)] = dict(steps=s["timesteps"], train_s=s["train_seconds"], wall_s=wall, **fin)
    print(f"\n| {alias} | {algo.upper()} | {s['timesteps']:,} | {s['train_seconds'] / 60:.1f} min "
          f"({wall / 60:.1f} with evaluations) | {fin['success_rate']:.0%} [{fin['success_rate_ci95'][0]:.0%}, "
          f"{fin['success_rate_ci95'][1]:.0%}] | {fin['mean_cost']:.2f} | {fin['mean_effort']:.4f} |")
    if (algo, alias) == ("sac", "hawkmoth") and steps == cfg.total_timesteps:
        assert fin["success_rate"] >= 0.95  # the target: SAC stabilises the hover


def test_zz_report():
    """The tables of the tests above, together."""
    if PATHS:
        print("\n| env | " + " | ".join(next(iter(PATHS.values()))) + " |")
        print("|---|" + "---|" * len(next(iter(PATHS.values()))))
        for alias, rows in PATHS.items():
            print(f"| {alias} | " + " | ".join(f"{r:,.0f}" for r in rows.values()) + " |")
    if TRAIN:
        print("\n| env | algo | steps | train time | wall time | success (100 episodes) [95 % CI] | mean cost | effort |")
        print("|---|---|---|---|---|---|---|---|")
        for (alias, algo), r in TRAIN.items():
            lo, hi = r["success_rate_ci95"]
            print(f"| {alias} | {algo.upper()} | {r['steps']:,} | {r['train_s'] / 60:.1f} min | {r['wall_s'] / 60:.1f} min | "
                  f"{r['success_rate']:.0%} [{lo:.0%}, {hi:.0%}] | {r['mean_cost']:.2f} | {r['mean_effort']:.4f} |")
