"""Adapter so stable-baselines3 can train on the native (batched) vector environments.

SB3 does not accept Gymnasium ``VectorEnv`` objects; :class:`SB3VecEnv` wraps one (with
``SAME_STEP`` autoreset: the flapenv vector envs' default, ``autoreset_mode="same_step"``) into
SB3's ``VecEnv`` API:
``dones = terminated | truncated``, ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"]`` as SB3 expects, and the finished episode's
``infos[i]["is_success"]`` (SB3 logs it as ``rollout/success_rate``; ``VecMonitor(...,
info_keywords=("is_success",))`` records it per episode). Works for on- and off-policy
algorithms (PPO, SAC, TD3, ...), which all accept a multi-env ``VecEnv``.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

__all__ = ["SB3VecEnv"]


class SB3VecEnv(VecEnv):
    """Wrap a Gymnasium ``VectorEnv`` with same-step autoreset for stable-baselines3."""

    def __init__(self, venv, seed=None):
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs a vector env with SAME_STEP autoreset, got {mode}: make it with "
                             "autoreset_mode=\"same_step\" (the flapenv vector envs' default)")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._seed = seed
        self._actions = None
        self.render_mode = None

    def reset(self):
        # SB3 keeps one options dict per env (set_options); the native vector env takes one
        opts = [o for o in getattr(self, "_options", []) if o]
        if any(o != opts[0] for o in opts):
            raise ValueError("SB3VecEnv: set_options must give every member the same options (one native vector env)")
        obs, _ = self.venv.reset(seed=self._seed, options=dict(opts[0]) if opts else None)
        self._seed = None  # seed once; later resets continue the streams
        self._reset_options()
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos = [{} for _ in range(self.num_envs)]
        final = info.get("final_info", {})
        success = final.get("is_success")
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            if success is not None:
                infos[i]["is_success"] = bool(success[i])
        return obs, rew.astype(np.float32), dones, infos

    def seed(self, seed=None):
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def close(self):
        self.venv.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        fn = getattr(self.venv, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]
