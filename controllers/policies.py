"""Policies with the interface of a stable-baselines3 model's ``predict``."""

from __future__ import annotations

import numpy as np

__all__ = ["LinearPolicy", "ZeroPolicy", "LQIPolicy", "MPCPolicy"]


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
        o, single, z, j, update, a_prev = _decode(obs, self.n, self.D, self.a.size)
        du = -np.einsum("bij,bj->bi", self.K[j], z * self.s)
        act = np.clip(du / self.a, -1.0, 1.0)
        act = np.where(update[:, None], act, a_prev).astype(np.float32)
        return (act[0] if single else act), state


def _decode(obs, n, D, n_a):
    """``(o (B, n_obs), single, δx/s (B, n), j (B,), update (B,), a_prev (B, n_a))`` from the env
    observation ``[δx/s, cos φ, sin φ, a_prev]``: ``j`` the design's decision index of the phase
    and ``update`` whether the phase is one of the design's ``D`` decision phases."""
    obs = np.asarray(obs, dtype=float)
    single = obs.ndim == 1
    o = obs[None] if single else obs
    phase = np.mod(np.arctan2(o[:, n + 1], o[:, n]) / (2 * np.pi), 1.0)
    pd = phase * D
    j = np.rint(pd).astype(int) % D
    update = np.abs(pd - np.rint(pd)) < 1e-4
    return o, single, o[:, :n], j, update, o[:, n + 2:n + 2 + n_a]


class _EpisodeState:
    """Per-member memory of a policy across the steps of an episode (integrators, warm starts),
    for the batched evaluator, which calls ``predict(obs)`` once per step for all members.

    Reset when an episode starts, in this order of precedence:

    * ``predict(obs, episode_start=mask)`` (SB3's convention: ``True`` where ``obs`` is the first
      observation of an episode);
    * ``reset(mask=None)``: the hook for an evaluator that knows when members reset (``None``:
      all members);
    * otherwise (``auto_reset=True``, default) a member whose previous-action slots in the
      observation are exactly 0 is taken to start an episode: the env resets them to 0 and the
      vector env's same-step autoreset hands out the new episode's observation, while during an
      episode these policies output an exactly zero action only when their memory is zero too
      (on the trim with nothing integrated), where a reset changes nothing. A change of the batch
      size also resets everything.
    """

    def _init_memory(self, B):
        raise NotImplementedError

    def _reset_members(self, mask):
        raise NotImplementedError

    def reset(self, mask=None):
        """Clear the memory of the members in ``mask`` (boolean (B,); ``None``: all)."""
        if getattr(self, "_B", None) is None:
            return
        if mask is None:
            mask = np.ones(self._B, bool)
        mask = np.asarray(mask, bool).reshape(-1)
        if mask.shape != (self._B,):
            raise ValueError(f"reset mask must have shape ({self._B},), got {mask.shape}")
        if mask.any():
            self._reset_members(mask)

    def _prepare(self, B, a_prev, episode_start):
        if getattr(self, "_B", None) != B:
            self._B = B
            self._init_memory(B)
        if episode_start is not None:
            self.reset(np.broadcast_to(np.asarray(episode_start, bool).reshape(-1), (B,)))
        elif self.auto_reset:
            self.reset(np.all(a_prev == 0.0, axis=1))


class LQIPolicy(_EpisodeState):
    """LQR with integral action, ``δu = −K_j [δx; ξ]`` at decision ``j`` of the design's ``D``
    per wingbeat, integrators ``ξ ← ξ + h C δx`` updated after each decision (per member).

    Reads the observation like :class:`LinearPolicy` (holds its previous action between the
    design's decisions). Anti-windup (``anti_windup=True``): a member's integrators are not
    updated at a decision whose action saturates (conditional integration). The integrator
    state is reset at episode start — see :class:`_EpisodeState` for how (``episode_start``,
    ``reset(mask)``, or automatically from the observation).
    """

    def __init__(self, K, C, h, state_scale, action_scale, name="LQI", *, anti_windup=True, auto_reset=True):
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
        self.anti_windup = bool(anti_windup)
        self.auto_reset = bool(auto_reset)
        self._B = None
        self.xi = None

    @classmethod
    def from_design(cls, design, task, **kw):
        return cls(design.K, design.C, design.h, task.state_scale, task.action_scale, name=design.name, **kw)

    def _init_memory(self, B):
        self.xi = np.zeros((B, self.ni))

    def _reset_members(self, mask):
        self.xi[mask] = 0.0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o, single, z, j, update, a_prev = _decode(obs, self.n, self.D, self.a.size)
        self._prepare(o.shape[0], a_prev, episode_start)
        dev = z * self.s
        aug = np.concatenate([dev, self.xi], axis=1)
        raw = -np.einsum("bij,bj->bi", self.K[j], aug) / self.a
        act = np.clip(raw, -1.0, 1.0)
        integrate = update & (~np.any(np.abs(raw) > 1.0, axis=1) if self.anti_windup else True)
        self.xi = np.where(integrate[:, None], self.xi + self.h * dev @ self.C.T, self.xi)
        act = np.where(update[:, None], act, a_prev).astype(np.float32)
        return (act[0] if single else act), state


class MPCPolicy(_EpisodeState):
    """Constrained periodic MPC (:class:`controllers.mpc.PeriodicMPC`) as a policy: one QP per
    decision per member, warm-started from that member's previous solution (shifted by one
    decision); the warm starts are per-member memory, reset at episode start like
    :class:`LQIPolicy`'s integrators. Between the controller's decisions (an env deciding more
    often than the controller's ``D``) the previous action is held. ``solve_times`` collects the
    wall time of every QP [s].
    """

    def __init__(self, mpc, state_scale, name="MPC", *, auto_reset=True):
        self.mpc = mpc
        self.s = np.asarray(state_scale, float)
        self.n = self.s.size
        self.D = mpc.D
        self.n_a = mpc.n_u
        self.name = name
        self.auto_reset = bool(auto_reset)
        self._B = None
        self.solve_times = []
        self.statuses = []

    @classmethod
    def from_task(cls, task, maps=None, name="MPC", **mpc_kw):
        from .mpc import PeriodicMPC

        return cls(PeriodicMPC.from_task(task, maps=maps, **mpc_kw), task.state_scale, name=name)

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
        o, single, z, j, update, a_prev = _decode(obs, self.n, self.D, self.n_a)
        self._prepare(o.shape[0], a_prev, episode_start)
        act = np.array(a_prev, dtype=float)
        dev = z * self.s
        for i in np.flatnonzero(update):
            a, info = self.mpc.solve(dev[i], int(j[i]), warm=self._warm[i])
            self._warm[i] = info["warm"]
            self.solve_times.append(info["solve_time"])
            self.statuses.append(info["status"])
            act[i] = a
        act = np.clip(act, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), state
