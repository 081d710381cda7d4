"""The scalar Gymnasium environment of every declared task."""

from __future__ import annotations

import math
from typing import Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import checks, registry
from ..models.protocol import Mods
from .config import check_action, check_gusts, check_seed, make_task_and_config
from .control import ControlModel
from .manual import manual
from .render import display_title
from .simulation import SUCCESS_RADIUS, FlierCore

__all__ = ["FlierEnv", "observation_and_action_spaces"]


def observation_and_action_spaces(core: FlierCore):
    """The single-member observation and action boxes of a core."""
    n_a = core.task.n_action
    hi = np.concatenate([core.obs_bound, np.ones(2 + n_a)]).astype(np.float32)
    obs = spaces.Box(-hi, hi, dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(n_a,), dtype=np.float32)
    return obs, act


def _one_of(name, short, long, default):
    """The value of a size given as ``name`` or ``render_name`` (both: they must agree)."""
    if short is not None and long is not None and short != long:
        raise ValueError(f"{name}={short!r} and render_{name}={long!r} disagree; give one of them")
    v = short if short is not None else long
    return default if v is None else v


class FlierEnv(gym.Env):
    """The scalar environment of every declared task (``task``: an alias or id of
    :data:`flapenv.registry.TASKS`; ``gym.make(id)`` passes it). The other keyword arguments are
    the task's (its manual: ``env.unwrapped.manual()`` or :func:`flapenv.envs.manual.manual`).

    Rendering: ``render_mode="rgb_array"`` returns the frame of the current state;
    ``"rgb_array_list"`` returns the ``render_frames_per_decision`` frames *inside* the last
    decision interval (for smooth video, e.g. with Gymnasium's ``RecordVideo``); ``"human"``
    shows those frames in a window. ``metadata["render_fps"]`` is simulated time slowed down by
    ``render_slow_motion``: frames per decision / (decision interval × slow-motion factor).
    Frame size: ``render_width``/``render_height`` or, as Gymnasium's MuJoCo envs name them,
    ``width``/``height`` (600 × 400 pixels by default).
    """

    metadata = {"render_modes": ["human", "rgb_array", "rgb_array_list"], "render_fps": 30}

    def __init__(self, render_mode: Optional[str] = None, *, task: str = "hawkmoth", render_width=None,
                 render_height=None, render_frames_per_decision=1, render_slow_motion=None, width=None, height=None,
                 **arguments):
        spec = registry.task(task)
        # ``width``/``height`` as Gymnasium's MuJoCo envs name them; ``render_*`` as before
        render_width = _one_of("width", width, render_width, 600)
        render_height = _one_of("height", height, render_height, 400)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.task_spec = spec
        self.task, self.cfg = make_task_and_config(spec, arguments)
        self.core = FlierCore(self.task, self.cfg, 1)
        # the episode length the registration's TimeLimit gives this task (gym.make)
        check_gusts(self.cfg, self.core, spec.max_episode_steps)
        self.observation_space, self.action_space = observation_and_action_spaces(self.core)
        self.render_mode = render_mode
        m = self.core.m
        F = checks.integer("render_frames_per_decision", render_frames_per_decision, lo=1)
        if m % F:
            divs = [d for d in range(1, m + 1) if m % d == 0]
            raise ValueError(f"render_frames_per_decision must divide the {m} RK4 steps of a decision; allowed: {divs}")
        flier = spec.flier_spec
        self.render_scale = flier.render_scale  # metres across the frame
        self.render_slow_motion = flier.render_slow_motion  # default slow-motion factor of videos
        slow = self.render_slow_motion if render_slow_motion is None else render_slow_motion
        slow = checks.number("render_slow_motion", slow, lo=0.0, lo_open=True)
        w = checks.integer("render_width", render_width, lo=64, hi=4096, unit="pixels")
        h = checks.integer("render_height", render_height, lo=64, hi=4096, unit="pixels")
        self._render_size = (w, h)
        self._frames_per_decision = F
        self._slow = slow
        self.metadata = dict(type(self).metadata, render_fps=F / (self.core.dt * self._slow))
        self._renderer = None
        self._ended = None  # why the episode terminated (the frames say it), or None
        self._frames = []
        self._u = self.task.u_trim.copy()
        self._shape = (self.task.n_action,)
        self._zero = np.zeros(1, dtype=np.intp)

    def control_model(self) -> ControlModel:
        """What a controller designer needs (trim cycle, decision phases, cycle maps or the
        averaged linear model, named states and inputs, observation layout)."""
        return ControlModel.from_env(self)

    def manual(self) -> str:
        """The manual of this env's task (:func:`flapenv.envs.manual.manual`)."""
        return manual(self.task_spec.alias)

    def reset(self, *, seed=None, options=None):
        check_seed(seed)
        super().reset(seed=seed)
        self.core.reset_members(self._zero, [self.np_random], options)
        self._u = self.task.u_trim.copy()
        self._ended = None
        _, dev = self.core.observe()
        if self.render_mode in ("human", "rgb_array_list"):
            self._frames = [self._draw()]
        return self.core.measured()[0], self._info(dev)

    def step(self, action):
        a = check_action(self.task, action, self._shape)[None]
        noise = self.np_random.normal(size=(1, 2)) if self.cfg.turbulence is not None else None
        k = self.core.n_normals()
        z = self.np_random.normal(size=(1, k)) if k else None
        sub = self._sub_frames_start() if self.render_mode in ("human", "rgb_array_list") else None
        obs, rew, term, dev, ok = self.core.step(a, noise, z)
        self._u = self.task.u_trim + self.core.applied[0] * self.task.action_scale + self.core.u_offset[0]
        if term[0]:
            self._ended = self._why_terminated(bool(ok[0]))
        if sub is not None:
            self._frames = self._sub_frames(*sub)
        info = self._info(dev)
        c = self.core
        term0 = bool(term[0])
        info["integration_ok"] = bool(ok[0])
        info["reward_tracking"] = 0.0 if term0 else math.exp(-0.5 * float(c.cost[0]))
        info["reward_effort"] = 0.0 if term0 else -c.effort_w * float(c.effort[0])
        info["is_success"] = (not term0) and float(c.cost[0]) <= SUCCESS_RADIUS ** 2
        if c.own_cycle is not None:
            info["is_success_own_cycle"] = (not term0) and float(c.own_cycle.cost[0]) <= SUCCESS_RADIUS ** 2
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

    def _why_terminated(self, ok: bool) -> str:
        if not ok:
            return "integration not finite"
        labels = self.task.spec.state_labels
        out = [labels[i] for i in np.flatnonzero(self.core.state_margin[0] < 0)]
        return (", ".join(out) + " outside the envelope") if out else "envelope left"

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
        now = x is None  # the current state (not a sub-instant re-integrated for display)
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
                                              metres_across=self.render_scale, title=display_title(self.task.name))
        t = float(c.t_grid[k])
        ref = c.x_ref[k]
        lines = self.task.side_view(t, x, self._u)
        ghost = self.task.side_view(t, ref, self.task.u_trim)
        centre = self.task.view_centre(t, ref)
        hud = {"time_s": t_ep, "wingbeat": beat, "phase": k / c.nodes, "actions": c.a_prev[0],
               "action_labels": self.task.action_labels(), "legend": self.task.legend,
               "terminated": self._ended if now else None}
        ref_speed = c.wind_scale()
        if ref_speed is not None:
            hud["wind"], hud["wind_ref"] = c.wind_at(t_ep), ref_speed
        title = display_title(self.task.name) + (f"  (slow motion ×{self._slow:g})" if self._slow != 1 else "")
        return self._renderer.frame(lines, ghost, centre, title, hud, inset=self.task.top_view(t, x, self._u))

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


def _task_list() -> str:
    return "\n    Tasks (``task=``; the manual of each: ``flapenv.manual(alias)``):\n\n" + "\n".join(
        f"    * ``{t.alias}`` (``{t.id}``): {t.summary}" for t in registry.TASKS.values()) + "\n"


FlierEnv.__doc__ += _task_list()
