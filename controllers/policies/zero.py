"""The open loop: the trim inputs at every decision."""

from __future__ import annotations

import numpy as np

__all__ = ["ZeroPolicy"]


class ZeroPolicy:
    """Open loop: the trim inputs (action 0) at every decision."""

    name = "open loop"

    def __init__(self, n_action: int):
        self.n_action = int(n_action)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        shape = obs.shape[:-1] + (self.n_action,)
        return np.zeros(shape, dtype=np.float32), state
