"""LQR with integral action as a policy."""

from __future__ import annotations

import numpy as np

from flapenv.envs.control import decode_observation, observation_layout

from .memory import EpisodeState

__all__ = ["LQIPolicy"]


class LQIPolicy(EpisodeState):
    """LQR with integral action, ``δu = −K_j [δx; ξ]`` at decision ``j`` of the design's ``D``
    per wingbeat, integrators ``ξ ← ξ + h C δx`` updated after each decision (per member).

    Reads the observation like :class:`~controllers.policies.LinearPolicy` (holds its previous action between the
    design's decisions). Anti-windup (``anti_windup=True``): a member's integrators are not
    updated at a decision whose action saturates (conditional integration). The integrator
    state is reset at episode start — see :class:`~controllers.policies.memory.EpisodeState` for how (``episode_start``,
    ``reset(mask)``, or automatically from the observation).
    """

    def __init__(self, K, C, h, state_scale, action_scale, name="LQI", *, anti_windup=True, auto_reset=True,
                 layout=None):
        self.K = np.asarray(K, dtype=float)
        if self.K.ndim == 2:
            self.K = self.K[None]
        self.C = np.atleast_2d(np.asarray(C, float))
        self.h = float(h)
        self.s = np.asarray(state_scale, float)
        self.a = np.asarray(action_scale, float)
        self.n, self.ni = self.s.size, self.C.shape[0]
        self.D = self.K.shape[0]
        if self.K.shape[1:] != (self.a.size, self.n + self.ni) or self.C.shape[1] != self.n:
            raise ValueError(f"K must have shape (D, {self.a.size}, {self.n + self.ni}) and C ({self.ni}, {self.n}); "
                             f"got {self.K.shape}, {self.C.shape}")
        self.name = name
        self.layout = observation_layout(self.n, self.a.size) if layout is None else dict(layout)
        self.anti_windup = bool(anti_windup)
        self.auto_reset = bool(auto_reset)
        self._B = None
        self.xi = None

    @classmethod
    def from_design(cls, design, model, **kw):
        """The policy of an LQI design on a ControlModel (or a task: the default layout)."""
        kw.setdefault("layout", getattr(model, "obs_layout", None))
        return cls(design.K, design.C, design.h, model.state_scale, model.action_scale, name=design.name, **kw)

    def _init_memory(self, B):
        self.xi = np.zeros((B, self.ni))

    def _reset_members(self, mask):
        self.xi[mask] = 0.0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        dev, j, update, a_prev, single = decode_observation(obs, self.layout, self.s, self.D)
        self._prepare(dev.shape[0], a_prev, episode_start)
        aug = np.concatenate([dev, self.xi], axis=1)
        raw = -np.einsum("bij,bj->bi", self.K[j], aug) / self.a
        act = np.clip(raw, -1.0, 1.0)
        integrate = update & (~np.any(np.abs(raw) > 1.0, axis=1) if self.anti_windup else True)
        self.xi = np.where(integrate[:, None], self.xi + self.h * dev @ self.C.T, self.xi)
        act = np.where(update[:, None], act, a_prev).astype(np.float32)
        return (act[0] if single else act), state
