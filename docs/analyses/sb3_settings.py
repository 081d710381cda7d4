"""What the README's stable-baselines3 settings buy, measured: torch threads and SB3's defaults.

    python docs/analyses/sb3_settings.py [--json docs/sb3_settings.json] [--episodes 50]

1. The README's PPO snippet (300k steps on the hawkmoth, 32 native members, ``VecNormalize``)
   run as written and without ``torch.set_num_threads(1)`` (torch's default: one thread per
   core): wall time of ``learn`` and success over seeded episodes, on an idle machine and with
   one busy process beside it (a second job sharing the cores, as on a shared workstation).
   The same snippet with SB3's PPO defaults for the two settings the README names (γ 0.99,
   ``log_std_init`` 0) instead of γ 0.98 and −1.5.
2. SAC on the hawkmoth and the bird through SB3's own ``make_vec_env(id, n_envs=4)`` (the
   budget of ``train.py --algo sac``: 50k and 40k steps), with SB3's default hyper-parameters
   and with ``train.py``'s (lr 1e-3, γ 0.98, two gradient steps per step, ``learning_starts``
   2000, ``VecNormalize``).

Each case runs in its own process (torch's thread count is fixed once set). Success is
``info["is_success"]`` at the end of each of ``--episodes`` scalar episodes seeded 20000, 20001, ...
(the evaluator's seeds), deterministic actions.
"""

import argparse
import json
import multiprocessing as mp
import os
import time

ENV_ID = "flapenv/HawkmothHover-v0"
SAC_BUDGET = {"flapenv/HawkmothHover-v0": 50_000, "flapenv/BirdFlight-v0": 40_000}
EPISODE_SEED = 20_000


def _busy(stop):
    while not stop.is_set():
        sum(range(10_000))


def _success(env_id, model, norm, episodes):
    import gymnasium as gym
    import numpy as np

    env = gym.make(env_id)
    wins = 0
    for k in range(episodes):
        obs, _ = env.reset(seed=EPISODE_SEED + k)
        done, info = False, {}
        while not done:
            o = norm.normalize_obs(obs[None]) if norm is not None else obs[None]
            a, _ = model.predict(o, deterministic=True)
            obs, _, term, trunc, info = env.step(np.asarray(a[0], np.float32))
            done = term or trunc
        wins += bool(info.get("is_success"))
    env.close()
    return wins / episodes


def _ppo(threads_one, episodes, out, defaults=False):
    import torch

    if threads_one:
        torch.set_num_threads(1)
    import gymnasium as gym

    import flapenv  # noqa: F401
    from flapenv.envs.sb3 import SB3VecEnv
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    venv = gym.make_vec(ENV_ID, num_envs=32, vectorization_mode="vector_entry_point")
    gamma, log_std = (0.99, 0.0) if defaults else (0.98, -1.5)
    env = VecNormalize(SB3VecEnv(venv, seed=0), gamma=gamma)
    t = time.perf_counter()
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=1024, gamma=gamma, seed=0,
                policy_kwargs=dict(net_arch=[64, 64], log_std_init=log_std)).learn(300_000)
    elapsed = time.perf_counter() - t
    env.training = False
    out.put({"torch_threads": torch.get_num_threads(), "gamma": gamma, "log_std_init": log_std, "learn_s": elapsed,
             "success": _success(ENV_ID, model, env, episodes)})


def _sac(env_id, tuned, episodes, out):
    import torch

    torch.set_num_threads(1)
    import flapenv  # noqa: F401
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    env = make_vec_env(env_id, n_envs=4, seed=0)
    kw = {}
    if tuned:
        env = VecNormalize(env, gamma=0.98)
        kw = dict(learning_rate=1e-3, gamma=0.98, gradient_steps=2, learning_starts=2000)
    t = time.perf_counter()
    model = SAC("MlpPolicy", env, seed=0, **kw).learn(SAC_BUDGET[env_id])
    elapsed = time.perf_counter() - t
    norm = None
    if tuned:
        env.training = False
        norm = env
    out.put({"env": env_id, "settings": "train.py" if tuned else "SB3 defaults", "steps": SAC_BUDGET[env_id],
             "learn_s": elapsed, "success": _success(env_id, model, norm, episodes)})


def _ppo_defaults(episodes, out):
    _ppo(True, episodes, out, defaults=True)


def _run(target, *args, load=0):
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    stop = ctx.Event()
    hogs = [ctx.Process(target=_busy, args=(stop,)) for _ in range(load)]
    for h in hogs:
        h.start()
    p = ctx.Process(target=target, args=(*args, q))
    p.start()
    r = q.get()
    p.join()
    stop.set()
    for h in hogs:
        h.join()
    return dict(r, busy_processes_beside=load)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--json", default=None, help="write the report here")
    ap.add_argument("--only", choices=("ppo", "ppo-defaults", "sac"), default=None, help="run one part")
    ap.add_argument("--sac-env", choices=tuple(SAC_BUDGET), nargs="+", default=list(SAC_BUDGET),
                    help="the envs of the SAC part")
    args = ap.parse_args()
    report = {"cpus": len(os.sched_getaffinity(0)), "episodes": args.episodes}
    if args.only in (None, "ppo"):
        report["ppo_snippet"] = [_run(_ppo, one, args.episodes, load=load) for load in (0, 1) for one in (True, False)]
    if args.only in (None, "ppo-defaults"):
        report["ppo_snippet_sb3_defaults"] = [_run(_ppo_defaults, args.episodes)]
    if args.only in (None, "sac"):
        report["sac_make_vec_env"] = [_run(_sac, env_id, tuned, args.episodes)
                                      for env_id in args.sac_env for tuned in (False, True)]
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
