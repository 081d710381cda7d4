"""Machinery shared by the flier environments: the model-facing task interface, the batched
simulation core (used by both the scalar and the native vector environment, so that they agree
step for step), observation, reward, termination and rendering.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..trim import TrimCycle
from .disturbances import DiscreteGust, Turbulence

__all__ = ["FlierTask", "FlierCore", "EnvConfig", "parse_perturbation"]


class FlierTask(abc.ABC):
    """The model-specific half of an environment.

    Subclasses set the attributes below and implement :meth:`advance` (batched integration of
    the full time-periodic model with inputs held) and :meth:`side_view` (polylines to draw).
    """

    name: str
    state_names: tuple
    action_names: tuple
    trim: TrimCycle
    u_trim: np.ndarray  # (n_u,) physical trim inputs
    action_scale: np.ndarray  # (n_u,) physical input deviation at action = ±1
    state_scale: np.ndarray  # (n,) typical deviation: observation normalisation and reward
    envelope: np.ndarray  # (n,) |deviation| beyond which the episode terminates
    reward_weights: np.ndarray  # (n,)
    effort_weight: float = 0.05
    randomizable: tuple = ()  # names accepted by ``randomize``

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def n_action(self) -> int:
        return len(self.action_names)

    @abc.abstractmethod
    def advance(self, t, x, u, h, n_steps, wind=None, mods=None) -> np.ndarray:
        """Integrate ``n_steps`` RK4 steps of size ``h`` from times ``t`` (N,), states ``x``
        (N, n), inputs ``u`` (N, n_u) held, wind (N, 2) held or None, per-member parameter
        modifications ``mods`` (dict of (N,) arrays) or None. Returns the new states."""

    @abc.abstractmethod
    def side_view(self, t, x, u) -> list:
        """Polylines ``[(points (k, 2) in metres, x forward / z up), kind]`` of one flier."""

    def draw_mods(self, rng, spec: dict, n: int) -> dict:
        """Per-member parameter modifications: uniform in ±spec[name] (relative or absolute,
        as documented by the task)."""
        out = {}
        for k, v in spec.items():
            if k not in self.randomizable:
                raise ValueError(f"randomize: unknown parameter {k!r}; allowed: {self.randomizable}")
            v = float(v)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"randomize[{k!r}] must be a finite number >= 0, got {v}")
            out[k] = rng.uniform(-v, v, size=n)
        return out


@dataclass(frozen=True)
class EnvConfig:
    """Episode settings common to both environments (validated)."""

    decisions_per_wingbeat: int
    perturbation: float
    perturbation_direction: str
    gust: Optional[DiscreteGust]
    turbulence: Optional[Turbulence]
    randomize: dict

    DIRECTIONS = ("random", "unstable", "stable")


def parse_perturbation(direction):
    if isinstance(direction, str):
        if direction not in EnvConfig.DIRECTIONS:
            raise ValueError(f"perturbation_direction must be one of {EnvConfig.DIRECTIONS} or an array, got {direction!r}")
        return direction
    d = np.asarray(direction, dtype=float)
    if d.ndim != 1 or not np.all(np.isfinite(d)) or not np.any(d):
        raise ValueError("perturbation_direction array must be a finite non-zero 1-D vector")
    return d


class FlierCore:
    """Batched simulation of ``N`` fliers around a trim cycle.

    Time is discretised on the trim cycle's own RK4 grid (``N_nodes`` steps per wingbeat, the
    grid the cycle was solved on), so a flier started on the cycle with zero action stays on it
    to the shooting residual. A control decision spans ``steps_per_decision`` grid steps.
    """

    def __init__(self, task: FlierTask, cfg: EnvConfig, n: int):
        self.task, self.cfg, self.n = task, cfg, int(n)
        tr = task.trim
        nodes = tr.n_nodes
        D = cfg.decisions_per_wingbeat
        if nodes % D:
            divs = [d for d in range(1, nodes + 1) if nodes % d == 0]
            raise ValueError(f"decisions_per_wingbeat must divide the trim grid ({nodes} steps); allowed: {divs}")
        self.m = nodes // D
        self.nodes = nodes
        self.h = tr.period / nodes
        self.dt = self.m * self.h
        self.x_ref = tr.x[:-1]  # (nodes, n)
        self.u_ref = np.asarray(task.u_trim, float)
        P = tr.floquet_basis()[:-1]
        self.P = P
        self.P_inv = np.linalg.inv(P)
        self.unstable = np.abs(tr.multipliers) > 1.0
        self.scale = np.asarray(task.state_scale, float)
        self.env_bound = np.asarray(task.envelope, float)
        self.obs_bound = self.env_bound / self.scale
        self.weights = np.asarray(task.reward_weights, float)
        # state
        self.k = np.zeros(self.n, dtype=np.int64)  # grid index within the wingbeat
        self.beat = np.zeros(self.n, dtype=np.int64)
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.x = np.tile(self.x_ref[0], (self.n, 1))
        self.a_prev = np.zeros((self.n, task.n_action))
        self.t_episode = np.zeros(self.n)
        self.gust_start = np.zeros(self.n)
        self.turb = np.zeros((self.n, 2))
        self.mods = None

    # -- phase and reference --------------------------------------------------------------------
    def t_abs(self, idx=slice(None)):
        """Model time of each member (the model is T-periodic; the wingbeat count is kept apart
        to keep the argument of the periodic functions small)."""
        return self.task.trim.t[0] + self.k[idx] * self.h

    def deviation(self, idx=slice(None)):
        return self.x[idx] - self.x_ref[self.k[idx]]

    def floquet_coordinates(self, dev, k):
        return np.einsum("bij,bj->bi", self.P_inv[k], dev)

    # -- reset ----------------------------------------------------------------------------------
    def reset_members(self, idx, rngs, options=None):
        """Reset members ``idx`` (array of indices), each with its own generator."""
        options = dict(options or {})
        size = float(options.get("perturbation", self.cfg.perturbation))
        if not (np.isfinite(size) and size >= 0):
            raise ValueError(f"perturbation must be a finite number >= 0, got {size}")
        direction = parse_perturbation(options.get("perturbation_direction", self.cfg.perturbation_direction))
        phase = options.get("phase", None)
        randomize = dict(self.cfg.randomize)
        randomize.update(options.get("randomize", {}) or {})
        D = self.cfg.decisions_per_wingbeat
        for i, rng in zip(idx, rngs):
            if phase is None:
                j = int(rng.integers(D))
            else:
                ph = float(phase)
                if not (0.0 <= ph < 1.0):
                    raise ValueError(f"phase must be in [0, 1), got {ph}")
                j = int(round(ph * D)) % D
            k = j * self.m
            d = self._direction(direction, k, rng)
            nrm = np.linalg.norm(d / self.scale)
            dev = d * (size / nrm) if nrm > 0 else np.zeros_like(d)
            self.k[i], self.beat[i], self.steps[i] = k, 0, 0
            self.x[i] = self.x_ref[k] + dev
            self.a_prev[i] = 0.0
            self.t_episode[i] = 0.0
            if self.cfg.gust is not None:
                self.gust_start[i] = self.cfg.gust.draw_start(rng)
            if self.cfg.turbulence is not None:
                self.turb[i] = self.cfg.turbulence.initial(rng, 1)[0]
        if randomize:
            if self.mods is None:
                self.mods = {name: np.zeros(self.n) for name in self.task.randomizable}
            for i, rng in zip(idx, rngs):
                drawn = self.task.draw_mods(rng, randomize, 1)
                for name in self.mods:
                    self.mods[name][i] = drawn[name][0] if name in drawn else 0.0

    def _direction(self, direction, k, rng):
        n = self.task.n_state
        if isinstance(direction, np.ndarray):
            if direction.shape != (n,):
                raise ValueError(f"perturbation_direction must have shape ({n},), got {direction.shape}")
            return direction.copy()
        if direction == "random":
            return rng.normal(size=n) * self.scale
        modes = np.flatnonzero(self.unstable if direction == "unstable" else (~self.unstable & (np.abs(self.task.trim.multipliers) < 1 - 1e-6)))
        if modes.size == 0:
            raise ValueError(f"the trim cycle has no {direction} Floquet mode")
        i = modes[int(rng.integers(modes.size))]
        psi = rng.uniform(0, 2 * np.pi)
        return np.real(self.P[k][:, i] * np.exp(1j * psi))

    # -- step -----------------------------------------------------------------------------------
    def wind(self, t_ep):
        w = np.zeros((self.n, 2))
        if self.cfg.gust is not None:
            w += self.cfg.gust.wind(t_ep, self.gust_start)
        if self.cfg.turbulence is not None:
            w += self.turb
        return w

    def step(self, actions, noise=None):
        """Advance every member by one decision. Returns (obs, reward, terminated, dev, ok)."""
        a = np.clip(np.asarray(actions, dtype=float).reshape(self.n, -1), -1.0, 1.0)
        u = self.u_ref + a * self.task.action_scale
        disturbed = self.cfg.gust is not None or self.cfg.turbulence is not None
        x = self.x
        t = self.t_abs()
        with np.errstate(all="ignore"):
            if not disturbed:
                x = self.task.advance(t, x, u, self.h, self.m, None, self.mods)
            else:
                for s in range(self.m):  # wind re-evaluated at every RK4 step midpoint
                    w = self.wind(self.t_episode + (s + 0.5) * self.h)
                    x = self.task.advance(t + s * self.h, x, u, self.h, 1, w, self.mods)
        if self.cfg.turbulence is not None:
            self.turb = self.cfg.turbulence.advance(self.turb, self.dt, noise)
        ok = np.all(np.isfinite(x), axis=-1)
        x = np.where(ok[:, None], x, self.x)  # never propagate NaN/inf into observations
        self.x = x
        self.k = self.k + self.m
        wrap = self.k >= self.nodes
        self.beat = self.beat + wrap
        self.k = np.where(wrap, self.k - self.nodes, self.k)
        self.steps += 1
        self.t_episode = self.t_episode + self.dt
        self.a_prev = a
        dev = self.deviation()
        outside = np.any(np.abs(dev) > self.env_bound, axis=-1)
        terminated = outside | ~ok
        reward = self.reward(dev, a)
        reward = np.where(terminated, 0.0, reward)
        return self.observe(dev), reward, terminated, dev, ok

    def reward(self, dev, a):
        q = np.sum(self.weights * (dev / self.scale) ** 2, axis=-1)
        return np.exp(-0.5 * q) - self.task.effort_weight * np.mean(a * a, axis=-1)

    def observe(self, dev=None, idx=slice(None)):
        dev = self.deviation(idx) if dev is None else dev
        ph = 2 * np.pi * self.k[idx] / self.nodes
        obs = np.concatenate(
            [np.clip(dev / self.scale, -self.obs_bound, self.obs_bound), np.cos(ph)[:, None], np.sin(ph)[:, None], self.a_prev[idx]],
            axis=-1,
        )
        return obs.astype(np.float32)

    def info_arrays(self, dev, idx=slice(None)):
        return {
            "phase": self.k[idx] / self.nodes,
            "wingbeat": self.beat[idx].copy(),
            "deviation": dev.copy(),
            "floquet_coordinates": self.floquet_coordinates(dev, self.k[idx]),
        }
