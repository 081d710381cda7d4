"""Constrained periodic MPC as a policy."""

from __future__ import annotations

import numpy as np

from flapenv.envs.control import as_control_model, decode_observation, observation_layout

from ..designs.mpc import PeriodicMPC
from .memory import EpisodeState

__all__ = ["MPCPolicy"]


class MPCPolicy(EpisodeState):
    """Constrained periodic MPC (:class:`controllers.designs.mpc.PeriodicMPC`) as a policy: one QP per
    decision per member, warm-started from that member's previous solution (shifted by one
    decision); the warm starts are per-member memory, reset at episode start like
    :class:`~controllers.policies.LQIPolicy`'s integrators. Between the controller's decisions (an env deciding more
    often than the controller's ``D``) the previous action is held. ``solve_times`` collects the
    wall time of every QP [s].
    """

    def __init__(self, mpc, state_scale, name="MPC", *, auto_reset=True, layout=None):
        self.mpc = mpc
        self.s = np.asarray(state_scale, float)
        self.n = self.s.size
        self.D = mpc.D
        self.n_a = mpc.n_u
        self.name = name
        self.layout = observation_layout(self.n, self.n_a) if layout is None else dict(layout)
        self.auto_reset = bool(auto_reset)
        self._B = None
        self.solve_times = []
        self.statuses = []

    @classmethod
    def from_model(cls, model, maps=None, name="MPC", **mpc_kw):
        """The MPC of a ControlModel (or a task) as a policy (:meth:`PeriodicMPC.from_model`)."""
        model = as_control_model(model)
        return cls(PeriodicMPC.from_model(model, maps=maps, **mpc_kw), model.state_scale, name=name,
                   layout=model.obs_layout)

    from_task = from_model  # the name of earlier versions

    def solve_time_stats(self):
        """``{n, mean, median, p95, max}`` of the QP wall times so far [s] (NaNs before any)."""
        t = np.asarray(self.solve_times, float)
        if t.size == 0:
            return {"n": 0, "mean": float("nan"), "median": float("nan"), "p95": float("nan"), "max": float("nan")}
        return {"n": int(t.size), "mean": float(t.mean()), "median": float(np.median(t)),
                "p95": float(np.percentile(t, 95)), "max": float(t.max())}

    def _init_memory(self, B):
        self._warm = [None] * B

    def _reset_members(self, mask):
        for i in np.flatnonzero(mask):
            self._warm[i] = None

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        dev, j, update, a_prev, single = decode_observation(obs, self.layout, self.s, self.D)
        self._prepare(dev.shape[0], a_prev, episode_start)
        act = np.array(a_prev, dtype=float)
        for i in np.flatnonzero(update):
            a, info = self.mpc.solve(dev[i], int(j[i]), warm=self._warm[i])
            self._warm[i] = info["warm"]
            self.solve_times.append(info["solve_time"])
            self.statuses.append(info["status"])
            act[i] = a
        act = np.clip(act, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), state
