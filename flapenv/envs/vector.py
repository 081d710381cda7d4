"""The native vector Gymnasium environment of every declared task (one compiled call per step)."""

from __future__ import annotations

from typing import Optional

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import checks, registry
from .config import check_action, check_seed, make_task_and_config
from .control import ControlModel
from .manual import manual
from .scalar import _task_list, observation_and_action_spaces
from .simulation import FlierCore

__all__ = ["FlierVectorEnv"]


class FlierVectorEnv(VectorEnv):
    """Native vector environment of every declared task: ``num_envs`` fliers stepped in one
    compiled call (``task`` and the other keyword arguments as for :class:`~flapenv.envs.FlierEnv`).

    Autoreset mode ``SAME_STEP``: a member that terminates or truncates is reset inside the same
    ``step``; the returned observation is the new episode's first one and
    ``infos["final_obs"]`` / ``infos["final_info"]`` (masked by ``infos["_final_obs"]``) hold the
    last observation and info of the finished episode. ``reset(options={"reset_mask": mask})``
    resets only the masked members (``mask``: boolean array of shape ``(num_envs,)``). Member
    ``i`` is seeded with ``seed + i`` (or ``seed[i]`` for a list), so a ``num_envs = 1`` vector
    environment reproduces the scalar one step for step. ``step`` before the first ``reset`` or
    after ``close`` raises a RuntimeError.
    """

    metadata = {"render_modes": [], "render_fps": 30, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: Optional[int] = None, render_mode: Optional[str] = None,
                 *, task: str = "hawkmoth", **arguments):
        spec = registry.task(task)
        num_envs = checks.integer("num_envs", num_envs, lo=1)
        if render_mode is not None:
            raise ValueError("the native vector env does not render (render_mode must be None); render a scalar "
                             "env of the same id instead")
        if max_episode_steps is not None:
            max_episode_steps = checks.integer("max_episode_steps", max_episode_steps, lo=1)
        self.task_spec = spec
        self.task, self.cfg = make_task_and_config(spec, arguments)
        self.num_envs = num_envs
        self.core = FlierCore(self.task, self.cfg, self.num_envs)
        self.single_observation_space, self.single_action_space = observation_and_action_spaces(self.core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._episode_steps = np.zeros(self.num_envs, dtype=np.int64)
        self._shape = (self.num_envs, self.task.n_action)
        self._state = "new"  # "new" -> "running" -> "closed"

    def control_model(self) -> ControlModel:
        """What a controller designer needs (see :meth:`flapenv.envs.FlierEnv.control_model`)."""
        return ControlModel.from_env(self)

    def manual(self) -> str:
        """The manual of this env's task (:func:`flapenv.envs.manual.manual`)."""
        return manual(self.task_spec.alias)

    def _seeds(self, seed):
        if checks.is_integer(seed):
            check_seed(seed)
            return [int(seed) + i for i in range(self.num_envs)]
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} ints (or None), got {len(seeds)}")
            for s in seeds:
                check_seed(s)
            return seeds
        raise TypeError(f"seed must be None, an int or a list of {self.num_envs} ints, got {type(seed).__name__}")

    def reset(self, *, seed=None, options=None):
        if self._state == "closed":
            raise RuntimeError("reset() on a closed environment")
        if options is not None and not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask must be a boolean array of shape ({self.num_envs},), got dtype "
                                 f"{mask.dtype} and shape {mask.shape}")
            if self._state == "new" and not mask.all():
                raise RuntimeError("the first reset must reset every member (no reset_mask, or all True)")
        opt = self.core.parse_options(options)
        if seed is not None:
            for i, s in enumerate(self._seeds(seed)):
                if mask is None or mask[i]:
                    self._rngs[i] = seeding.np_random(s)[0]
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        self.core.reset_members(idx, [self._rngs[i] for i in idx], opt)
        self._episode_steps[idx] = 0
        self._state = "running"
        obs, dev = self.core.observe()
        return obs, self._masked(self.core.info_arrays(dev))

    def _masked(self, info):
        """Gymnasium's vector-info convention: every key ``k`` comes with a boolean mask ``_k``."""
        out = dict(info)
        ones = np.ones(self.num_envs, dtype=bool)
        for k in info:
            out["_" + k] = ones
        return out

    def step(self, actions):
        if self._state != "running":
            raise RuntimeError("step() before reset()" if self._state == "new" else "step() on a closed environment")
        a = check_action(self.task, actions, self._shape)
        noise = None
        if self.cfg.turbulence is not None:
            noise = np.stack([r.normal(size=2) for r in self._rngs])
        k = self.core.n_normals()
        z = np.stack([r.normal(size=k) for r in self._rngs]) if k else None
        obs, rew, term, dev, ok = self.core.step(a, noise, z)
        obs, rew, term = obs.copy(), rew.copy(), term.copy()
        self._episode_steps += 1
        trunc = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            # as Gymnasium's TimeLimit (the scalar env's wrapper): truncated at the limit even if
            # the member also terminated, so that scalar and vector report the same flags
            trunc = self._episode_steps >= self.max_episode_steps
        infos = self._masked(self.core.info_arrays(dev, stepped=True))
        infos["integration_ok"], infos["_integration_ok"] = ok, np.ones(self.num_envs, bool)
        done = term | trunc
        if done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in idx:
                final_obs[i] = obs[i].copy()
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
            infos["final_info"] = {k: v.copy() for k, v in infos.items() if not k.startswith(("final", "_"))}
            infos["final_info"].update({"_" + k: done.copy() for k in list(infos["final_info"])})
            infos["_final_info"] = done.copy()
            self.core.reset_members(idx, [self._rngs[i] for i in idx], None)
            self._episode_steps[idx] = 0
            o2, dev2 = self.core.observe(idx)
            obs[idx] = o2
            for k, v in self.core.info_arrays(dev2, idx).items():  # the new episodes' first infos (phase etc.)
                infos[k] = infos[k].copy()
                infos[k][idx] = v
        return obs, rew, term, trunc, infos

    def render(self):
        return None

    def close_extras(self, **kwargs):
        self._state = "closed"


FlierVectorEnv.__doc__ += _task_list()
