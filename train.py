#!/usr/bin/env python
"""Train a PPO policy on a flapenv environment (the project's main job).

``python train.py`` with no arguments trains on the hawkmoth hover (``flapenv/HawkmothHover-v0``)
on the native batched vector environment, evaluates periodically on 100 seeded episodes, keeps
checkpoints, and finally saves the policy and its normalisation statistics to ``runs/<env>``
with a ``summary.json`` of the final evaluation.

Examples::

    python train.py                                   # hawkmoth, defaults of controllers.ppo
    python train.py --env bird --timesteps 300000
    python train.py --resume runs/hawkmoth/checkpoints/ppo_200000_steps.zip --timesteps 200000
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import numpy as np

import flapenv
from controllers.evaluate import evaluate_policy
from controllers.ppo import PPO_CONFIGS, SB3Policy, make_ppo, make_training_env

ALIASES = {"hawkmoth": flapenv.HAWKMOTH_ID, "bird": flapenv.BIRD_ID}


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="hawkmoth", help="env id or alias (hawkmoth, bird); default hawkmoth")
    ap.add_argument("--timesteps", type=int, default=None, help="total environment steps (default: per-env config)")
    ap.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: per-env config)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="output directory (default runs/<alias>)")
    ap.add_argument("--eval-freq", type=int, default=100_000, help="evaluate every this many steps (0: never)")
    ap.add_argument("--eval-episodes", type=int, default=100)
    ap.add_argument("--checkpoint-freq", type=int, default=200_000, help="checkpoint every this many steps (0: never)")
    ap.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs to <out>/tb")
    ap.add_argument("--resume", type=Path, default=None, help="checkpoint .zip to continue from")
    ap.add_argument("--scalar-envs", action="store_true", help="SB3 make_vec_env over the scalar env instead of the native vector env")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    args.env_id = ALIASES.get(args.env, args.env)
    if args.env_id not in PPO_CONFIGS:
        ap.error(f"--env must be one of {sorted(ALIASES)} or {sorted(PPO_CONFIGS)}, got {args.env!r}")
    for name in ("timesteps", "n_envs", "eval_episodes"):
        v = getattr(args, name)
        if v is not None and v < 1:
            ap.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.tensorboard:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            ap.error("--tensorboard needs the tensorboard package: pip install tensorboard")
    if args.out is None:
        alias = next((k for k, v in ALIASES.items() if v == args.env_id), args.env_id.replace("/", "_"))
        args.out = Path("runs") / alias
    return args


def main(argv=None):
    args = parse_args(argv)
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    cfg = PPO_CONFIGS[args.env_id]
    n_envs = args.n_envs or cfg.n_envs
    total = args.timesteps or cfg.total_timesteps
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    env = make_training_env(args.env_id, n_envs, args.seed, native=not args.scalar_envs, env_kwargs=cfg.env_kwargs)
    tb = str(out / "tb") if args.tensorboard else None
    if args.resume is not None:
        from stable_baselines3 import PPO

        model = PPO.load(args.resume, env=env, device="cpu", tensorboard_log=tb)
        vn_path = args.resume.with_name(args.resume.stem.replace("ppo_", "ppo_vecnormalize_") + ".pkl")
        if vn_path.exists():
            from stable_baselines3.common.vec_env import VecNormalize

            env = VecNormalize.load(str(vn_path), env.venv)
            model.set_env(env)
    else:
        model = make_ppo(env, cfg, seed=args.seed, tensorboard_log=tb)

    history = []

    def evaluate_now(tag):
        vn = pickle.loads(pickle.dumps(env))  # frozen copy of the normalisation statistics
        vn.training, vn.norm_reward = False, False
        res = evaluate_policy(SB3Policy(model, vn), args.env_id, args.eval_episodes, seed=10_000 + args.seed,
                              env_kwargs=cfg.env_kwargs)
        res["timesteps"] = int(model.num_timesteps)
        res["tag"] = tag
        history.append(res)
        return res

    class Progress(BaseCallback):
        def __init__(self):
            super().__init__()
            self.bar = None
            self.next_eval = args.eval_freq
            self.best = -1.0

        def _on_training_start(self):
            if not args.no_progress:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=total, initial=model.num_timesteps if args.resume else 0, desc=f"PPO {args.env}", unit="step",
                                disable=None)  # no bar when stderr is not a terminal (CI logs)

        def _on_step(self):
            if self.bar is not None:
                self.bar.update(self.training_env.num_envs)
            if args.eval_freq and self.num_timesteps >= self.next_eval:
                self.next_eval += args.eval_freq
                res = evaluate_now("periodic")
                msg = f"[{self.num_timesteps}] success {res['success_rate']:.0%}, time in envelope {res['mean_time_in_envelope_s']:.2f} s"
                (self.bar.write if self.bar is not None else print)(msg)
                if res["success_rate"] > self.best:
                    self.best = res["success_rate"]
                    model.save(out / "best_model")
                    env.save(str(out / "best_vecnormalize.pkl"))
            return True

        def _on_training_end(self):
            if self.bar is not None:
                self.bar.close()

    cbs = [Progress()]
    if args.checkpoint_freq:
        cbs.append(CheckpointCallback(max(args.checkpoint_freq // n_envs, 1), str(out / "checkpoints"), name_prefix="ppo",
                                      save_vecnormalize=True))
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, callback=CallbackList(cbs), reset_num_timesteps=args.resume is None,
                tb_log_name="ppo")
    train_s = time.perf_counter() - t0
    model.save(out / "model")
    env.save(str(out / "vecnormalize.pkl"))
    final = evaluate_now("final")
    summary = {"env_id": args.env_id, "timesteps": int(model.num_timesteps), "n_envs": n_envs, "seed": args.seed,
               "train_seconds": train_s, "final": final, "history": history,
               "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.__dict__.items()}}
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"\n{args.env_id}: {model.num_timesteps} steps in {train_s / 60:.1f} min; final evaluation over "
          f"{args.eval_episodes} seeded episodes: success {final['success_rate']:.0%}, mean time in envelope "
          f"{final['mean_time_in_envelope_s']:.2f} of {final['episode_s']:.2f} s, mean cost {final['mean_cost']:.2f}, "
          f"effort {final['mean_effort']:.3f}")
    print(f"saved {out / 'model.zip'} and {out / 'vecnormalize.pkl'}")
    env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
