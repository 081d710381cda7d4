"""The training environment and fresh stable-baselines3 models.

Training runs on the native batched vector environment through
:class:`flapenv.envs.sb3.SB3VecEnv` (or SB3's ``make_vec_env`` over the scalar env), wrapped in
``VecMonitor`` (episode return, length and ``is_success``) and ``VecNormalize``. The
observations are already scaled by the physical deviation scales, but their spreads still differ
by an order of magnitude between the body and the wing states: running normalisation of the
observations makes one set of settings work for both fliers. PPO also normalises its rewards
(running return scale, as in SB3's zoo); SAC and TD3 do not (their replay buffer keeps raw
observations and rewards and normalises the observations when it samples; the per-step reward,
``exp(-cost / 2) - effort``, is O(1) already).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import flapenv  # noqa: F401  (registers the ids)
import flapenv.registry as registry

from .configs import config_for

__all__ = ["make_training_env", "make_model", "algo_class"]


def make_training_env(env_id, n_envs, seed, *, native=True, env_kwargs=None, norm=True, norm_reward=True,
                      gamma=None):
    """The vectorised training environment (native batched env by default), monitored
    (``is_success`` recorded per episode) and normalised.

    ``norm_reward``: also scale rewards by a running return std (PPO; not for off-policy
    algorithms). ``gamma``: the discount of that return (default: the env's PPO config).
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    env_id = registry.task(env_id).id
    env_kwargs = dict(env_kwargs or {})
    if native:
        from flapenv.envs.sb3 import SB3VecEnv  # (imports stable-baselines3: the [train] extra)

        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        env = VecMonitor(SB3VecEnv(venv, seed=seed), info_keywords=("is_success",))
    else:
        from stable_baselines3.common.env_util import make_vec_env

        env = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
                           monitor_kwargs=dict(info_keywords=("is_success",)))
    if norm:
        if gamma is None:
            gamma = config_for("ppo", env_id).gamma
        env = VecNormalize(env, norm_obs=True, norm_reward=norm_reward, clip_obs=10.0, gamma=gamma)
    return env


def algo_class(algo):
    """The SB3 class of an algorithm name (``ppo``, ``sac``, ``td3``, ``a2c``, ``ddpg``)."""
    import stable_baselines3 as sb3

    cls = getattr(sb3, str(algo).upper(), None)
    if cls is None:
        raise ValueError(f"unknown stable-baselines3 algorithm {algo!r}")
    return cls


def make_model(algo, env, config, seed=0, tensorboard_log=None, verbose=0):
    """A fresh SB3 model of ``algo`` with ``config`` (a :class:`~.configs.PPOConfig`,
    :class:`~.configs.SACConfig` or :class:`~.configs.TD3Config`) on ``env``."""
    kwargs = config.sb3_kwargs()
    if algo == "td3":
        from stable_baselines3.common.noise import NormalActionNoise

        n = int(np.prod(env.action_space.shape))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), np.full(n, config.action_noise_std))
    return algo_class(algo)("MlpPolicy", env, seed=seed, tensorboard_log=tensorboard_log, verbose=verbose,
                            device="cpu", **kwargs)
