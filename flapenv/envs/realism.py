"""Sensor and actuator realism and named constraints for the flier environments.

All off by default; every random draw comes from the member's own generator (seeded), and what
was applied is reported in ``info`` when an option is on.

Sensors
    ``obs_noise``: Gaussian noise on the measured deviation, per-state standard deviations in
    physical units (the state's own: m, rad, m/s, rad/s), on every observation including the
    first one of each episode (reset and autoreset); ``obs_delay``: the observation is that of
    ``k`` decisions ago (the first ``k`` observations of an episode repeat its first, noisy,
    measurement).
Actuators
    ``act_noise``: Gaussian disturbance added to the commanded action (normalised units, ±1 =
    the action range); ``act_delay``: the command reaches the actuator ``k`` decisions later;
    ``act_lag``: first-order actuator with time constant τ [s]: the input held over a decision
    moves from the previous one towards the (delayed, disturbed) command by 1 − exp(−Δt/τ).
    The applied action is clipped to ±1 and is what the physics, the reward's effort term and
    the previous-action observation slots see.
Constraints
    The envelope (one constraint per state) and the action bounds (one per input) are reported
    every step as margins in ``info["constraint_margin"]``: ``1 − |δxᵢ|/envelopeᵢ`` and
    ``1 − |a_cmd,j|`` (negative = violated), and ``info["constraint_violation"]`` (any negative).
    ``terminate_on_violation=False`` continues through envelope violations, subtracting
    ``violation_cost · Σ max(0, −margin)`` from the reward; the episode then terminates only
    beyond ``hard_envelope_factor`` × the envelope or on a non-finite integration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .. import checks

__all__ = ["Realism", "parse_realism", "REALISM_KEYS"]

REALISM_KEYS = ("obs_noise", "obs_delay", "act_noise", "act_delay", "act_lag", "terminate_on_violation",
                "violation_cost", "hard_envelope_factor")


def _nonneg_int(name, v, hi=100):
    # a wrong type is a ValueError here too: a delay is a count of decisions, never 1.5
    if not checks.is_integer(v):
        raise ValueError(f"realism {name} must be an integer in [0, {hi}] (decisions), got {v!r}")
    return checks.integer(f"realism {name}", v, lo=0, hi=hi, unit="(decisions)")


def _nonneg(name, v, hi=math.inf, open_lo=False):
    return checks.number(f"realism {name}", v, lo=0.0, hi=None if hi == math.inf else hi, lo_open=open_lo)


@dataclass(frozen=True)
class Realism:
    """Validated realism settings (see the module docstring). ``obs_noise`` is an (n,) array."""

    obs_noise: Optional[np.ndarray] = None
    obs_delay: int = 0
    act_noise: float = 0.0
    act_delay: int = 0
    act_lag: Optional[float] = None
    terminate_on_violation: bool = True
    violation_cost: float = 1.0
    hard_envelope_factor: float = 10.0

    @property
    def sensors(self) -> bool:
        return self.obs_noise is not None or self.obs_delay > 0

    @property
    def actuators(self) -> bool:
        return self.act_noise > 0 or self.act_delay > 0 or self.act_lag is not None

    @property
    def active(self) -> bool:
        return self.sensors or self.actuators or not self.terminate_on_violation


def parse_realism(value, state_names) -> Realism:
    """None (all off), a dict of :data:`REALISM_KEYS`, or a :class:`Realism`."""
    if value is None:
        return Realism()
    if isinstance(value, Realism):
        return value
    if not isinstance(value, dict):
        raise TypeError(f"realism must be None, a dict or a Realism, got {type(value).__name__}")
    unknown = [k for k in value if k not in REALISM_KEYS]
    if unknown:
        raise ValueError(f"realism: unknown key(s) {unknown}; allowed: {REALISM_KEYS}")
    kw = {}
    n = len(state_names)
    if value.get("obs_noise") is not None:
        sd = value["obs_noise"]
        if isinstance(sd, dict):
            bad = [k for k in sd if k not in state_names]
            if bad:
                raise ValueError(f"realism obs_noise: unknown state(s) {bad}; states: {tuple(state_names)}")
            arr = np.array([float(sd.get(k, 0.0)) for k in state_names])
        else:
            try:
                arr = np.asarray(sd, dtype=float)
            except (TypeError, ValueError):
                raise TypeError("realism obs_noise must be a dict {state: std} or an array of "
                                f"{n} standard deviations") from None
            if arr.shape != (n,):
                raise ValueError(f"realism obs_noise must have shape ({n},) = {tuple(state_names)}, got {arr.shape}")
        if not np.all(np.isfinite(arr) & (arr >= 0)):
            raise ValueError("realism obs_noise standard deviations must be finite and >= 0")
        kw["obs_noise"] = arr
    for k in ("obs_delay", "act_delay"):
        if k in value:
            kw[k] = _nonneg_int(k, value[k])
    if "act_noise" in value:
        kw["act_noise"] = _nonneg("act_noise", value["act_noise"], hi=10.0)
    if value.get("act_lag") is not None:
        kw["act_lag"] = _nonneg("act_lag [s]", value["act_lag"], hi=100.0, open_lo=True)
    if "terminate_on_violation" in value:
        t = value["terminate_on_violation"]
        if not isinstance(t, (bool, np.bool_)):
            raise TypeError(f"realism terminate_on_violation must be a bool, got {type(t).__name__}")
        kw["terminate_on_violation"] = bool(t)
    if "violation_cost" in value:
        kw["violation_cost"] = _nonneg("violation_cost", value["violation_cost"], hi=1e6)
    if "hard_envelope_factor" in value:
        kw["hard_envelope_factor"] = _nonneg("hard_envelope_factor", value["hard_envelope_factor"], hi=1e3)
        if kw["hard_envelope_factor"] < 1:
            raise ValueError("realism hard_envelope_factor must be >= 1")
    return Realism(**kw)


class RealismState:
    """Per-member buffers of one core (delays, lag filter) and the per-step application."""

    def __init__(self, realism: Realism, n: int, n_obs: int, n_state: int, n_action: int, dt: float):
        self.r = realism
        self.n, self.n_state, self.n_action = n, n_state, n_action
        self.obs_buf = np.zeros((n, realism.obs_delay + 1, n_obs), np.float32)
        self.act_buf = np.zeros((n, realism.act_delay + 1, n_action))
        self.u_lag = np.zeros((n, n_action))
        self.alpha = 1.0 if realism.act_lag is None else 1.0 - math.exp(-dt / realism.act_lag)

    def n_normals(self) -> int:
        """Standard normals a member draws per step (sensor + actuator noise)."""
        return (self.n_state if self.r.obs_noise is not None else 0) + (self.n_action if self.r.act_noise > 0 else 0)

    def reset(self, idx, obs):
        self.obs_buf[idx] = obs[:, None, :]
        self.act_buf[idx] = 0.0
        self.u_lag[idx] = 0.0

    def actuate(self, a_cmd, z):
        """Applied actions (N, n_a) from commanded ones, with normals ``z`` (N, k) or None."""
        r = self.r
        a = a_cmd
        if r.act_noise > 0:
            a = a + r.act_noise * z[:, -self.n_action:]
        if r.act_delay > 0:
            self.act_buf[:, :-1] = self.act_buf[:, 1:]
            self.act_buf[:, -1] = a
            a = self.act_buf[:, 0].copy()
        if r.act_lag is not None:
            self.u_lag += self.alpha * (np.clip(a, -1.0, 1.0) - self.u_lag)
            a = self.u_lag.copy()
        return np.clip(a, -1.0, 1.0)

    def sense(self, obs, dev, scale, bound, z):
        """Measured observations: noisy deviation slots, then the delay line."""
        r = self.r
        if r.obs_noise is not None:
            meas = dev + r.obs_noise * z[:, :self.n_state]
            ob = bound / scale
            obs = obs.copy()
            obs[:, :self.n_state] = np.clip(meas / scale, -ob, ob)
        if r.obs_delay > 0:
            self.obs_buf[:, :-1] = self.obs_buf[:, 1:]
            self.obs_buf[:, -1] = obs
            obs = self.obs_buf[:, 0].copy()
        else:
            self.obs_buf[:, 0] = obs  # the last measurement (what a partial reset hands out)
        return obs
