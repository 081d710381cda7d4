"""Reference returns of every registered task: what a score means before you train.

    python docs/analyses/reference_returns.py [--episodes 100] [--runs runs] [--json FILE]

Mean episode return (sum of rewards; at most 1 per decision) with its 95 % t interval over
seeded episodes, for the zero action (open loop), uniformly random actions (seeded), the
Floquet-LQR of the task's target cycle, and the newest PPO run of ``train.py`` found under
``--runs`` (``<runs>/<alias>__ppo/latest``; skipped when there is none). Episodes are those of
the evaluator (seeds 20000, 20001, ...), run as members of the native vector env.
"""

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
from scipy import stats

import flapenv  # noqa: F401  (registers the ids)
from controllers import registry as controllers
from controllers.agents.policy import SB3Policy
from controllers.agents.storage import latest_pointer
from controllers.policies import ZeroPolicy
from flapenv import jsonio
from flapenv.registry import TASKS

EPISODE_SEED = 20_000


class RandomPolicy:
    """Uniform actions in [-1, 1], seeded."""

    def __init__(self, n_action, seed=0):
        self.n, self.rng = n_action, np.random.default_rng(seed)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.rng.uniform(-1, 1, (len(obs), self.n)).astype(np.float32), None


def returns(policy, env_id, n):
    """Return of the first episode of each of ``n`` members (member i seeded EPISODE_SEED + i)."""
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=EPISODE_SEED)
    total, alive = np.zeros(n), np.ones(n, bool)
    start = np.ones(n, bool)
    while alive.any():
        a, _ = policy.predict(obs, episode_start=start, deterministic=True)
        obs, r, term, trunc, _ = venv.step(np.asarray(a, np.float32))
        start = term | trunc
        total[alive] += r[alive]
        alive &= ~start
    venv.close()
    return total


def summary(x):
    m = float(np.mean(x))
    h = float(stats.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x))) if len(x) > 1 else 0.0
    return {"mean": m, "ci95": [m - h, m + h]}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python docs/analyses/reference_returns.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--runs", type=Path, default=Path("runs"))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    out = {}
    print("| task | max | open loop | random | Floquet LQR | PPO |\n|---|---|---|---|---|---|")
    for alias, spec in TASKS.items():
        model = gym.make(spec.id).unwrapped.control_model()
        row = {"max": float(spec.max_episode_steps),
               "open_loop": summary(returns(ZeroPolicy(model.n_action), spec.id, args.episodes)),
               "random": summary(returns(RandomPolicy(model.n_action), spec.id, args.episodes)),
               "floquet_lqr": summary(returns(controllers.build("floquet_lqr", model), spec.id, args.episodes))}
        ptr = latest_pointer(args.runs, alias, "ppo")
        if ptr.exists():
            row["ppo"] = summary(returns(SB3Policy.from_run(ptr, env_id=spec.id), spec.id, args.episodes))
        out[alias] = row
        cell = lambda k: f"{row[k]['mean']:.1f}" if k in row else "—"  # noqa: E731
        print(f"| {alias} | {spec.max_episode_steps} | {cell('open_loop')} | {cell('random')} | "
              f"{cell('floquet_lqr')} | {cell('ppo')} |", flush=True)
    if args.json:
        jsonio.write_json(args.json, {"episodes": args.episodes, "episode_seed": EPISODE_SEED, "returns": out})


if __name__ == "__main__":
    main()
