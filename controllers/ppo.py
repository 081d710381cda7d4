"""PPO (stable-baselines3) on the flier environments: documented hyper-parameters per env.

Training runs on the native batched vector environment through
:class:`flapenv.envs.sb3.SB3VecEnv` (or SB3's ``make_vec_env`` over the scalar env), wrapped in
``VecNormalize``: the observations are already scaled by the physical deviation scales, but
their spreads still differ by an order of magnitude between the body and the wing states, and
running normalisation of observations and rewards makes one set of PPO settings work for both
fliers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

import flapenv

__all__ = ["PPOConfig", "PPO_CONFIGS", "make_training_env", "make_ppo", "SB3Policy"]


@dataclass(frozen=True)
class PPOConfig:
    """Hyper-parameters (SB3 names) and environment settings for one env id."""

    n_envs: int = 32
    n_steps: int = 128  # rollout length per env: 32 × 128 = 4096 samples per update
    batch_size: int = 1024
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.98  # horizon ≈ 50 decisions ≈ 12 wingbeats: several e-folds of the unstable mode
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    net_arch: tuple = (64, 64)
    log_std_init: float = -1.5  # exploration noise std 0.22 (≈ 1 % of U†): noise is itself a disturbance
    total_timesteps: int = 300_000  # 100 % success from ≈ 200k on; 3 min on 2 idle cores
    env_kwargs: dict = field(default_factory=dict)

    def ppo_kwargs(self):
        return dict(n_steps=self.n_steps, batch_size=self.batch_size, n_epochs=self.n_epochs,
                    learning_rate=self.learning_rate, gamma=self.gamma, gae_lambda=self.gae_lambda,
                    clip_range=self.clip_range, ent_coef=self.ent_coef, max_grad_norm=self.max_grad_norm,
                    policy_kwargs=dict(net_arch=list(self.net_arch), log_std_init=self.log_std_init))


PPO_CONFIGS = {
    flapenv.HAWKMOTH_ID: PPOConfig(),
    flapenv.BIRD_ID: PPOConfig(n_envs=32, n_steps=64, batch_size=512, gamma=0.98, total_timesteps=200_000),
}


def make_training_env(env_id, n_envs, seed, *, native=True, env_kwargs=None, norm=True):
    """The vectorised training environment (native batched env by default), normalised."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env_kwargs = dict(env_kwargs or {})
    if native:
        from flapenv.envs.sb3 import SB3VecEnv

        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        env = VecMonitor(SB3VecEnv(venv, seed=seed))
    else:
        from stable_baselines3.common.env_util import make_vec_env

        env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    if norm:
        env = VecNormalize(env, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=PPO_CONFIGS.get(env_id, PPOConfig()).gamma)
    return env


def make_ppo(env, config: PPOConfig, seed=0, tensorboard_log=None, verbose=0):
    from stable_baselines3 import PPO

    return PPO("MlpPolicy", env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose, device="cpu",
               **config.ppo_kwargs())


class SB3Policy:
    """An SB3 model plus its ``VecNormalize`` statistics, as a ``predict``-policy on raw env
    observations (so it evaluates exactly like the classical controllers)."""

    def __init__(self, model, vecnormalize=None, name="PPO"):
        self.model, self.vn, self.name = model, vecnormalize, name

    @classmethod
    def load(cls, model_path, vecnormalize_path=None, name="PPO"):
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import VecNormalize

        model = PPO.load(model_path, device="cpu")
        vn = None
        if vecnormalize_path is not None:
            import pickle

            with open(vecnormalize_path, "rb") as fh:
                vn = pickle.load(fh)
            vn.training = False
            vn.norm_reward = False
        return cls(model, vn, name)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o = np.asarray(obs, dtype=np.float32)
        if self.vn is not None:
            o = self.vn.normalize_obs(o)
        return self.model.predict(o, state=state, episode_start=episode_start, deterministic=deterministic)
