"""Scalar and native-vector Gymnasium environments around a trim cycle (model-agnostic)."""

from __future__ import annotations

import math
from typing import Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .core import SUCCESS_RADIUS, EnvConfig, FlierCore, FlierTask, parse_perturbation, parse_size
from .disturbances import DiscreteGust, GustSchedule, Turbulence
from .realism import parse_realism

__all__ = ["FlierEnv", "FlierVectorEnv", "make_config", "INFO_DOC", "COMMON_ARGS_DOC"]

#: The arguments both environments share, for their manuals (``{slow}``: the default slow motion).
COMMON_ARGS_DOC = """``realism=None`` (sensor noise and delay,
    actuator noise, delay and first-order lag, and continuing through envelope violations at a
    cost: a dict of :data:`flapenv.envs.realism.REALISM_KEYS`, documented in
    :mod:`flapenv.envs.realism`; all off by default, seeded), ``render_mode`` (``"human"``,
    ``"rgb_array"``, ``"rgb_array_list"``), ``render_width=600``, ``render_height=400``,
    ``render_frames_per_decision=1`` (frames inside each decision with
    ``render_mode="rgb_array_list"``), ``render_slow_motion`` (``metadata["render_fps"]`` =
    frames per decision / (decision interval × slow motion); default {slow}). Parameters other
    than the defaults get their own trim cycle, solved once and cached (``~/.cache/flapenv``;
    ``$FLAPENV_CACHE_DIR``)."""

#: The "Info" and "Invalid input" sections of both environments' manuals.
INFO_DOC = """
    ## Info
    ``phase`` (in [0, 1)), ``wingbeat``, ``deviation`` (δx, physical units),
    ``floquet_coordinates`` (shape (n, 2): real and imaginary parts of ``c`` with
    ``δx = P(t) c``, ``P`` the periodic Floquet basis, so that for the linearised flow ``cᵢ``
    grows as ``μᵢ`` per wingbeat; no complex numbers in info), and after a step
    ``integration_ok``, ``reward_tracking`` and ``reward_effort`` (the reward's two terms) and
    ``is_success`` (not terminated and √(Σ wᵢ (δxᵢ/sᵢ)²) ≤ 0.5: what an episode ending now
    would count as), ``constraint_margin`` (one margin per state, ``1 − |δxᵢ|/envelopeᵢ``, then
    per action, ``1 − |aⱼ|``; negative = violated), ``constraint_violation``, and with actuator
    realism on ``applied_action``.

    ## Invalid input
    Non-finite actions are refused with a ``ValueError`` before anything is integrated (the
    state is unchanged); unknown reset options, out-of-range randomisation and malformed
    disturbances raise ``ValueError``/``TypeError`` naming the argument.
"""


def edit_manual(doc, *pairs):
    """``doc`` with each ``old`` paragraph replaced (each must be present: the task manuals are
    the regulation env's with some paragraphs changed, so a reworded source fails loudly)."""
    for old, new in pairs:
        if old not in doc:
            raise RuntimeError(f"manual text not found: {old[:60]!r}")
        doc = doc.replace(old, new)
    return doc


def make_config(task: FlierTask, *, decisions_per_wingbeat, perturbation,
                perturbation_direction, gust, turbulence, randomize, realism=None,
                gust_schedule=None) -> EnvConfig:
    if isinstance(decisions_per_wingbeat, bool) or not isinstance(decisions_per_wingbeat, (int, np.integer)) \
            or decisions_per_wingbeat < 1:
        raise ValueError(f"decisions_per_wingbeat must be an integer >= 1, got {decisions_per_wingbeat!r}")
    pert = parse_size("perturbation", perturbation)
    direction = parse_perturbation(perturbation_direction, task.n_state)
    gust = _disturbance("gust", gust, DiscreteGust)
    turbulence = _disturbance("turbulence", turbulence, Turbulence)
    gust_schedule = _disturbance("gust_schedule", gust_schedule, GustSchedule)
    for name, g in (("gust", gust), ("gust_schedule", gust_schedule)):
        if g is not None and (1 if g.direction == "vertical" else 0) not in task.wind_components:
            raise ValueError(f"{name}: the {task.name} model does not feel {g.direction} wind: allowed directions are "
                             + ", ".join(("horizontal", "vertical")[c] for c in task.wind_components))
    randomize = task.check_randomize(randomize)
    realism = parse_realism(realism, task.state_names)
    return EnvConfig(int(decisions_per_wingbeat), pert, direction, gust, turbulence, randomize, realism,
                     gust_schedule)


def _disturbance(name, value, cls):
    """None/False (off), True (defaults), a dict of keyword arguments, or an instance of ``cls``."""
    if value is None or value is False:
        return None
    if value is True:
        return cls()
    if isinstance(value, dict):
        try:
            return cls(**value)
        except TypeError as e:  # unknown keyword
            raise TypeError(f"{name}: {e}") from None
    if isinstance(value, cls):
        return value
    raise TypeError(f"{name} must be None, True, a dict or a {cls.__name__}, got {type(value).__name__}")


def _check_seed(seed):
    if seed is None:
        return
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be None or an integer >= 0, got {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"seed must be None or an integer >= 0, got {seed}")


def check_action(task: FlierTask, action, shape) -> np.ndarray:
    """The action as float64 of ``shape``; non-finite actions are rejected before anything is
    integrated (ValueError naming the members), so no NaN ever reaches the physics."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"action must be numeric with shape {shape}, got {type(action).__name__}") from None
    if a.shape != shape:
        if a.size == int(np.prod(shape)) and len(shape) == 1:
            a = a.reshape(shape)
        else:
            raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a.reshape(-1, task.n_action)), axis=1))
        raise ValueError(f"action must be finite (NaN/inf rejected before integration); non-finite in member(s) "
                         f"{bad.tolist()}")
    return a


def _spaces(core: FlierCore):
    n_a = core.task.n_action
    hi = np.concatenate([core.obs_bound, np.ones(2 + n_a)]).astype(np.float32)
    obs = spaces.Box(-hi, hi, dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(n_a,), dtype=np.float32)
    return obs, act


class FlierEnv(gym.Env):
    """Base of the scalar flier environments (see the subclasses for the manuals).

    Rendering: ``render_mode="rgb_array"`` returns the frame of the current state;
    ``"rgb_array_list"`` returns the ``render_frames_per_decision`` frames *inside* the last
    decision interval (for smooth video, e.g. with Gymnasium's ``RecordVideo``); ``"human"``
    shows those frames in a window. ``metadata["render_fps"]`` is simulated time slowed down by
    ``render_slow_motion``: frames per decision / (decision interval × slow-motion factor).
    """

    metadata = {"render_modes": ["human", "rgb_array", "rgb_array_list"], "render_fps": 30}
    render_scale = 0.3  # metres across the frame
    render_slow_motion = 1.0  # default slow-motion factor of videos

    def __init__(self, task: FlierTask, cfg: EnvConfig, render_mode: Optional[str] = None, *, render_width=600,
                 render_height=400, render_frames_per_decision=1, render_slow_motion=None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.task, self.cfg = task, cfg
        self.core = FlierCore(task, cfg, 1)
        self.observation_space, self.action_space = _spaces(self.core)
        self.render_mode = render_mode
        F = render_frames_per_decision
        m = self.core.m
        if isinstance(F, bool) or not isinstance(F, (int, np.integer)) or F < 1 or m % F:
            divs = [d for d in range(1, m + 1) if m % d == 0]
            raise ValueError(f"render_frames_per_decision must divide the {m} RK4 steps of a decision; allowed: {divs}")
        slow = self.render_slow_motion if render_slow_motion is None else render_slow_motion
        if isinstance(slow, bool) or not isinstance(slow, (int, float, np.integer, np.floating)) \
                or not (math.isfinite(slow) and slow > 0):
            raise ValueError(f"render_slow_motion must be a number > 0, got {slow!r}")
        for name, v in (("render_width", render_width), ("render_height", render_height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 64 <= v <= 4096:
                raise ValueError(f"{name} must be an integer in [64, 4096] pixels, got {v!r}")
        self._render_size = (int(render_width), int(render_height))
        self._frames_per_decision = int(F)
        self._slow = float(slow)
        self.metadata = dict(type(self).metadata, render_fps=F / (self.core.dt * self._slow))
        self._renderer = None
        self._frames = []
        self._u = task.u_trim.copy()
        self._shape = (task.n_action,)
        self._zero = np.zeros(1, dtype=np.intp)

    def reset(self, *, seed=None, options=None):
        _check_seed(seed)
        super().reset(seed=seed)
        self.core.reset_members(self._zero, [self.np_random], options)
        self._u = self.task.u_trim.copy()
        obs, dev = self.core.observe()
        if self.render_mode in ("human", "rgb_array_list"):
            self._frames = [self._draw()]
        return obs[0], self._info(dev)

    def step(self, action):
        a = check_action(self.task, action, self._shape)[None]
        noise = self.np_random.normal(size=(1, 2)) if self.cfg.turbulence is not None else None
        k = self.core.n_normals()
        z = self.np_random.normal(size=(1, k)) if k else None
        sub = self._sub_frames_start() if self.render_mode in ("human", "rgb_array_list") else None
        obs, rew, term, dev, ok = self.core.step(a, noise, z)
        self._u = self.task.u_trim + self.core.applied[0] * self.task.action_scale + self.core.u_offset[0]
        if sub is not None:
            self._frames = self._sub_frames(*sub)
        info = self._info(dev)
        c = self.core
        term0 = bool(term[0])
        info["integration_ok"] = bool(ok[0])
        info["reward_tracking"] = 0.0 if term0 else math.exp(-0.5 * float(c.cost[0]))
        info["reward_effort"] = 0.0 if term0 else -c.effort_w * float(c.effort[0])
        info["is_success"] = (not term0) and float(c.cost[0]) <= SUCCESS_RADIUS ** 2
        margin = np.concatenate([c.state_margin[0], c.input_margin[0]])
        info["constraint_margin"] = margin
        info["constraint_violation"] = bool(np.any(margin < 0))
        if c.rs is not None and c.rs.r.actuators:
            info["applied_action"] = c.applied[0].copy()
        return obs[0].copy(), float(rew[0]), term0, False, info

    def _info(self, dev):
        c = self.core
        k = int(c.k[0])
        d = dev[0].copy()
        fc = c.P_inv[k] @ d
        return {"phase": k / c.nodes, "wingbeat": int(c.beat[0]), "deviation": d,
                "floquet_coordinates": np.stack([fc.real, fc.imag], axis=-1)}

    # -- rendering ------------------------------------------------------------------------------
    def _sub_frames_start(self):
        c = self.core
        return c.x.copy(), int(c.k[0]), float(c.t_episode[0]), int(c.beat[0]), c._wind()

    def _sub_frames(self, x0, k0, t_ep0, beat0, wind):
        """Frames at the F sub-instants of the decision just taken (re-integrated for display)."""
        c = self.core
        F = self._frames_per_decision
        q = c.m // F
        u = (self.task.u_trim + c.applied[0] * self.task.action_scale + c.u_offset[0])[None]
        from ..models.protocol import Mods

        frames, x = [], x0
        for j in range(1, F + 1):
            if j < F:
                w = None if wind is None else wind[:, (j - 1) * q:j * q]
                t0 = c.t_grid[(k0 + (j - 1) * q) % c.nodes]
                x = c.task.flier.advance(np.array([t0]), x, u, c.h, q, wind=w,
                                         mods=Mods(c.mass_scale, c.inertia_scale)).x
                kk = k0 + j * q
                frames.append(self._draw(x[0], kk % c.nodes, t_ep0 + j * q * c.h, beat0 + kk // c.nodes))
            else:
                frames.append(self._draw())
        return frames

    def _draw(self, x=None, k=None, t_ep=None, beat=None):
        c = self.core
        x = c.x[0] if x is None else x
        k = int(c.k[0]) if k is None else int(k)
        t_ep = float(c.t_episode[0]) if t_ep is None else t_ep
        beat = int(c.beat[0]) if beat is None else beat
        if not np.all(np.isfinite(x)):
            x = c.x[0]
        if self._renderer is None:
            from .render import SideViewRenderer

            self._renderer = SideViewRenderer(*self._render_size, mode=self.render_mode if self.render_mode == "human"
                                              else "rgb_array", fps=self.metadata["render_fps"],
                                              metres_across=self.render_scale, title=self.task.name)
        t = float(c.t_grid[k])
        ref = c.x_ref[k]
        lines = self.task.side_view(t, x, self._u)
        ghost = self.task.side_view(t, ref, self.task.u_trim)
        centre = self.task.view_centre(t, ref)
        hud = {"time_s": t_ep, "wingbeat": beat, "phase": k / c.nodes, "actions": c.a_prev[0],
               "action_names": self.task.action_names}
        title = self.task.name + (f"  (slow motion ×{self._slow:g})" if self._slow != 1 else "")
        return self._renderer.frame(lines, ghost, centre, title, hud)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; set render_mode='rgb_array' or 'human'")
            return None
        if self.render_mode == "rgb_array":
            return self._draw()
        frames, self._frames = self._frames, []
        return frames if self.render_mode == "rgb_array_list" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class FlierVectorEnv(VectorEnv):
    """Native vector environment: ``num_envs`` fliers stepped in one compiled call.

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

    def __init__(self, task: FlierTask, cfg: EnvConfig, num_envs: int, max_episode_steps: Optional[int] = None,
                 render_mode: Optional[str] = None):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the native vector env does not render (render_mode must be None); render a scalar "
                             "env of the same id instead")
        self.task, self.cfg = task, cfg
        self.num_envs = int(num_envs)
        self.core = FlierCore(task, cfg, self.num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self.core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool)
                                              or not isinstance(max_episode_steps, (int, np.integer))
                                              or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got {max_episode_steps!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = None
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._episode_steps = np.zeros(self.num_envs, dtype=np.int64)
        self._shape = (self.num_envs, task.n_action)
        self._state = "new"  # "new" -> "running" -> "closed"

    def _seeds(self, seed):
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            _check_seed(seed)
            return [int(seed) + i for i in range(self.num_envs)]
        if isinstance(seed, (list, tuple, np.ndarray)):
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} ints (or None), got {len(seeds)}")
            for s in seeds:
                _check_seed(s)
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
            from gymnasium.utils import seeding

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
            trunc = (self._episode_steps >= self.max_episode_steps) & ~term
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
