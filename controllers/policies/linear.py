"""Linear state feedback at the decisions of the wingbeat."""

from __future__ import annotations

import numpy as np

from flapenv.envs.control import decode_observation, observation_layout

__all__ = ["LinearPolicy"]


class LinearPolicy:
    """``δu = −K_j δx`` at decision ``j`` of the wingbeat, in physical units.

    Reads the environment's observation through its layout (``layout``, the ControlModel's
    ``obs_layout``; default the environments' ``[δx/s, cos φ, sin φ, a_prev]``): ``δx`` is
    recovered with the scales ``s`` and the decision index ``j`` from the phase; the action is
    ``clip(δu / action_scale, −1, 1)``. ``K`` holds ``D`` gains per wingbeat; when the
    environment decides more often than ``D`` times per wingbeat, the policy updates only at
    the phases ``j/D`` and holds its previous action (read from the observation) in between —
    the sample-and-hold the design assumed.
    """

    def __init__(self, K, state_scale, action_scale, name="linear", *, layout=None):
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
        self.layout = observation_layout(self.n, self.a.size) if layout is None else dict(layout)

    @classmethod
    def from_design(cls, design, model):
        """The policy of a design on a ControlModel (or a task: the default layout)."""
        return cls(design.K, model.state_scale, model.action_scale, name=design.name,
                   layout=getattr(model, "obs_layout", None))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        dev, j, update, a_prev, single = decode_observation(obs, self.layout, self.s, self.D)
        du = -np.einsum("bij,bj->bi", self.K[j], dev)
        act = np.clip(du / self.a, -1.0, 1.0)
        act = np.where(update[:, None], act, a_prev).astype(np.float32)
        return (act[0] if single else act), state
