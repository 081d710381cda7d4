"""Policies with the interface of a stable-baselines3 model's ``predict``."""

from __future__ import annotations

import numpy as np

__all__ = ["LinearPolicy", "ZeroPolicy"]


class ZeroPolicy:
    """Open loop: the trim inputs (action 0) at every decision."""

    name = "open loop"

    def __init__(self, n_action: int):
        self.n_action = int(n_action)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        shape = obs.shape[:-1] + (self.n_action,)
        return np.zeros(shape, dtype=np.float32), state


class LinearPolicy:
    """``δu = −K_j δx`` at decision ``j`` of the wingbeat, in physical units.

    Reads the environment's observation ``[δx/s, cos φ, sin φ, a_prev]``: ``δx`` is recovered
    with the task's scales ``s`` and the decision index ``j`` from the phase; the action is
    ``clip(δu / action_scale, −1, 1)``. ``K`` holds ``D`` gains per wingbeat; when the
    environment decides more often than ``D`` times per wingbeat, the policy updates only at
    the phases ``j/D`` and holds its previous action (read from the observation) in between —
    the sample-and-hold the design assumed.
    """

    def __init__(self, K, state_scale, action_scale, name="linear"):
        self.K = np.asarray(K, dtype=float)
        if self.K.ndim == 2:
            self.K = self.K[None]
        self.D = self.K.shape[0]
        self.s = np.asarray(state_scale, float)
        self.a = np.asarray(action_scale, float)
        self.n = self.s.size
        if self.K.shape[1:] != (self.a.size, self.n):
            raise ValueError(f"K must have shape (D, {self.a.size}, {self.n}), got {self.K.shape}")
        self.name = name

    @classmethod
    def from_design(cls, design, task):
        return cls(design.K, task.state_scale, task.action_scale, name=design.name)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs, dtype=float)
        single = obs.ndim == 1
        o = obs[None] if single else obs
        dev = o[:, : self.n] * self.s
        phase = np.mod(np.arctan2(o[:, self.n + 1], o[:, self.n]) / (2 * np.pi), 1.0)
        pd = phase * self.D
        j = np.rint(pd).astype(int) % self.D
        update = np.abs(pd - np.rint(pd)) < 1e-4
        du = -np.einsum("bij,bj->bi", self.K[j], dev)
        act = np.clip(du / self.a, -1.0, 1.0)
        act = np.where(update[:, None], act, o[:, self.n + 2:self.n + 2 + self.a.size])
        act = act.astype(np.float32)
        return (act[0] if single else act), state
