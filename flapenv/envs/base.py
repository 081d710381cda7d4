"""Scalar and native-vector Gymnasium environments around a trim cycle (model-agnostic)."""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .core import EnvConfig, FlierCore, FlierTask, parse_perturbation
from .disturbances import DiscreteGust, Turbulence

__all__ = ["FlierEnv", "FlierVectorEnv", "make_config"]


def make_config(task: FlierTask, *, decisions_per_wingbeat, perturbation,
                perturbation_direction, gust, turbulence, randomize) -> EnvConfig:
    if isinstance(decisions_per_wingbeat, bool) or not isinstance(decisions_per_wingbeat, (int, np.integer)) or decisions_per_wingbeat < 1:
        raise ValueError(f"decisions_per_wingbeat must be an integer >= 1, got {decisions_per_wingbeat!r}")
    pert = float(perturbation)
    if not (np.isfinite(pert) and pert >= 0):
        raise ValueError(f"perturbation must be a finite number >= 0, got {perturbation}")
    parse_perturbation(perturbation_direction)
    gust = _disturbance("gust", gust, DiscreteGust)
    turbulence = _disturbance("turbulence", turbulence, Turbulence)
    randomize = dict(randomize or {})
    task.draw_mods(np.random.default_rng(0), randomize, 1)  # validates names and ranges
    return EnvConfig(int(decisions_per_wingbeat), pert, perturbation_direction, gust, turbulence, randomize)


def _disturbance(name, value, cls):
    """None/False (off), True (defaults), a dict of keyword arguments, or an instance of ``cls``."""
    if value is None or value is False:
        return None
    if value is True:
        return cls()
    if isinstance(value, dict):
        return cls(**value)
    if isinstance(value, cls):
        return value
    raise TypeError(f"{name} must be None, True, a dict or a {cls.__name__}, got {type(value).__name__}")


def _spaces(core: FlierCore):
    n_s, n_a = core.task.n_state, core.task.n_action
    hi = np.concatenate([core.obs_bound, np.ones(2 + n_a)]).astype(np.float32)
    obs = spaces.Box(-hi, hi, dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(n_a,), dtype=np.float32)
    return obs, act


class FlierEnv(gym.Env):
    """Base of the scalar flier environments (see the subclasses for the manuals)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}
    render_scale = 0.3  # metres across the frame

    def __init__(self, task: FlierTask, cfg: EnvConfig, render_mode: Optional[str] = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.task, self.cfg = task, cfg
        self.core = FlierCore(task, cfg, 1)
        self.observation_space, self.action_space = _spaces(self.core)
        self.render_mode = render_mode
        self._renderer = None
        self._u = task.u_trim.copy()

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.core.reset_members(np.array([0]), [self.np_random], options)
        self._u = self.task.u_trim.copy()
        dev = self.core.deviation()
        obs = self.core.observe(dev)[0]
        if self.render_mode == "human":
            self.render()
        return obs, self._info(dev)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(1, -1)
        if a.shape[1] != self.task.n_action:
            raise ValueError(f"action must have shape ({self.task.n_action},), got {np.shape(action)}")
        noise = self.np_random.normal(size=(1, 2)) if self.cfg.turbulence is not None else None
        obs, rew, term, dev, ok = self.core.step(a, noise)
        self._u = self.task.u_trim + np.clip(a[0], -1, 1) * self.task.action_scale
        info = self._info(dev)
        info["integration_ok"] = bool(ok[0])
        if self.render_mode == "human":
            self.render()
        return obs[0], float(rew[0]), bool(term[0]), False, info

    def _info(self, dev):
        d = self.core.info_arrays(dev)
        return {k: (v[0].item() if np.ndim(v[0]) == 0 else v[0]) for k, v in d.items()}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; set render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from .render import SideViewRenderer

            self._renderer = SideViewRenderer(mode=self.render_mode, fps=self.metadata["render_fps"],
                                              metres_across=self.render_scale, title=self.task.name)
        c = self.core
        t = float(c.t_abs()[0])
        x = c.x[0]
        ref = c.x_ref[c.k[0]]
        lines = self.task.side_view(t, x, self._u)
        ghost = self.task.side_view(t, ref, self.task.u_trim)
        centre = self.task.view_centre(t, ref)
        text = f"{self.task.name}  wingbeat {int(c.beat[0])}  phase {c.k[0] / c.nodes:.2f}"
        return self._renderer.frame(lines, ghost, centre, text)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class FlierVectorEnv(VectorEnv):
    """Native vector environment: ``num_envs`` fliers stepped in one batched numpy call.

    Autoreset mode ``SAME_STEP``: a member that terminates or truncates is reset inside the same
    ``step``; the returned observation is the new episode's first one and
    ``infos["final_obs"]`` / ``infos["final_info"]`` (masked by ``infos["_final_obs"]``) hold the
    last observation and info of the finished episode. ``reset(options={"reset_mask": mask})``
    resets only the masked members. Member ``i`` is seeded with ``seed + i``, so a
    ``num_envs = 1`` vector environment reproduces the scalar one step for step.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, task: FlierTask, cfg: EnvConfig, num_envs: int, max_episode_steps: Optional[int] = None,
                 render_mode: Optional[str] = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.task, self.cfg = task, cfg
        self.num_envs = int(num_envs)
        self.core = FlierCore(task, cfg, self.num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self.core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        if max_episode_steps is not None and (int(max_episode_steps) < 1):
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = render_mode
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._episode_steps = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self, *, seed=None, options=None):
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer)) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds")
            from gymnasium.utils import seeding

            for i, s in enumerate(seeds):
                if mask is None or mask[i]:
                    self._rngs[i] = seeding.np_random(s)[0]
        idx = np.arange(self.num_envs) if mask is None else np.flatnonzero(np.asarray(mask, bool))
        self.core.reset_members(idx, [self._rngs[i] for i in idx], options)
        self._episode_steps[idx] = 0
        dev = self.core.deviation()
        return self.core.observe(dev), self._masked(self.core.info_arrays(dev))

    def _masked(self, info):
        """Gymnasium's vector-info convention: every key ``k`` comes with a boolean mask ``_k``."""
        out = dict(info)
        for k in info:
            out["_" + k] = np.ones(self.num_envs, dtype=bool)
        return out

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, self.task.n_action):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.task.n_action}), got {a.shape}")
        noise = None
        if self.cfg.turbulence is not None:
            noise = np.stack([r.normal(size=2) for r in self._rngs])
        obs, rew, term, dev, ok = self.core.step(a, noise)
        self._episode_steps += 1
        trunc = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            trunc = (self._episode_steps >= self.max_episode_steps) & ~term
        infos = self._masked(self.core.info_arrays(dev))
        infos["integration_ok"], infos["_integration_ok"] = ok, np.ones(self.num_envs, bool)
        done = term | trunc
        if np.any(done):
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
            dev2 = self.core.deviation()
            obs = self.core.observe(dev2)
            fresh = self.core.info_arrays(dev2)
            for k, v in fresh.items():  # the new episodes' first infos
                infos[k] = np.where(done.reshape((-1,) + (1,) * (v.ndim - 1)), v, infos[k])
        return obs, rew.astype(np.float64), term, trunc, infos

    def render(self):
        return None

    def close_extras(self, **kwargs):
        pass
