"""Atmospheric disturbances for the flier environments (all off by default, all seeded).

Wind is an inertial air velocity ``(W_x, W_z)`` in m/s: ``W_x`` forward, ``W_z`` **downward**
(the same axes as the models' inertial frames). Each model turns it into the air velocity its
aerodynamics sees.

* :class:`DiscreteGust` — the classical "1 − cosine" discrete gust (as in certification gust
  loads): ``W(t) = ½ A (1 − cos(2π (t − t_s)/D))`` for ``t_s ≤ t ≤ t_s + D``, zero otherwise.
* :class:`GustSchedule` — several 1 − cos gusts per episode, each in its own time window (so they
  never overlap), onsets, peak speeds and signs drawn at every reset from the episode's seed.
* :class:`Turbulence` — continuous turbulence as first-order (Dryden-like) coloured noise per
  component, an Ornstein–Uhlenbeck process with standard deviation ``σ`` and correlation time
  ``τ`` (for hover there is no mean airspeed to turn a length scale into a time scale, so the
  time scale is the parameter). Sampled exactly at the control decisions and held in between.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .. import checks

__all__ = ["DiscreteGust", "GustSchedule", "Turbulence", "GUST_DIRECTIONS"]

GUST_DIRECTIONS = ("vertical", "horizontal")


def _num(name, v):
    return checks.number(name, v)


def _pos(name, v, allow_zero=False):
    return checks.number(name, v, lo=0.0, lo_open=not allow_zero)


@dataclass(frozen=True)
class DiscreteGust:
    """A 1 − cos gust.

    Parameters
    ----------
    amplitude : float
        Peak gust speed A (m/s); positive = along +x (forward) or +z (down).
    duration : float
        Gust length in time D (s).
    start : float or None
        Onset time t_s (s) after the episode start; ``None`` draws it uniformly in
        ``start_range`` at every reset.
    direction : {"vertical", "horizontal"}
    start_range : (float, float)
        Range for a random onset (s).
    """

    amplitude: float = 0.5
    duration: float = 0.1
    start: Optional[float] = None
    direction: str = "vertical"
    start_range: tuple = (0.0, 1.0)

    def __post_init__(self):
        _num("gust amplitude [m/s]", self.amplitude)
        _pos("gust duration [s]", self.duration)
        if self.start is not None:
            _pos("start", self.start, allow_zero=True)
        if self.direction not in GUST_DIRECTIONS:
            raise ValueError(f"direction must be one of {GUST_DIRECTIONS}, got {self.direction!r}")
        try:
            lo, hi = self.start_range
        except (TypeError, ValueError):
            raise TypeError(f"start_range must be a pair (lo, hi) of times [s], got {self.start_range!r}") from None
        lo, hi = _num("start_range[0]", lo), _num("start_range[1]", hi)
        if not (0 <= lo <= hi):
            raise ValueError(f"start_range must satisfy 0 <= lo <= hi, got {self.start_range}")

    def draw_start(self, rng) -> float:
        return float(self.start) if self.start is not None else float(rng.uniform(*self.start_range))

    def wind(self, t, t_start) -> np.ndarray:
        """Wind ``(..., 2)`` at episode times ``t`` for onsets ``t_start`` (broadcast)."""
        s = (np.asarray(t, float) - np.asarray(t_start, float)) / self.duration
        mag = np.where((s >= 0) & (s <= 1), 0.5 * self.amplitude * (1 - np.cos(2 * np.pi * s)), 0.0)
        out = np.zeros(mag.shape + (2,))
        out[..., 1 if self.direction == "vertical" else 0] = mag
        return out


@dataclass(frozen=True)
class GustSchedule:
    """A seeded schedule of ``count`` 1 − cos gusts per episode.

    Gust ``i`` (``i = 0 … count − 1``) lives in its own window ``[first + i·spacing,
    first + (i + 1)·spacing]``: its onset is drawn uniformly in
    ``[first + i·spacing, first + (i + 1)·spacing − duration]`` (so it ends inside its window and
    gusts never overlap), its peak speed uniformly in ``amplitude_range``, and with
    ``random_sign`` its sign (+ = down / forward, − = up / backward) with probability ½ each. All
    gusts are over by :attr:`end` = ``first + count·spacing``. The defaults suit the hawkmoth
    (each gust like the evaluator's single gust: ≤ 0.5 m/s over 4 wingbeats = 0.152 s, one per
    0.3 s, all over by 1.2 s of the 1.52 s episode, leaving 8 wingbeats to settle).

    Parameters
    ----------
    count : int
        Gusts per episode, in [1, 50].
    amplitude_range : (float, float)
        Range of the peak speed |A| [m/s], ``0 <= lo <= hi``.
    duration : float
        Length of each gust D [s], > 0.
    spacing : float
        Window length per gust [s], >= ``duration``.
    first : float
        Start of the first window [s] after the episode start, >= 0.
    random_sign : bool
        Draw each gust's sign (else all positive).
    direction : {"vertical", "horizontal"}
    """

    count: int = 4
    amplitude_range: tuple = (0.25, 0.5)
    duration: float = 0.152
    spacing: float = 0.3
    first: float = 0.0
    random_sign: bool = True
    direction: str = "vertical"

    def __post_init__(self):
        if not checks.is_integer(self.count):
            raise TypeError(f"gust_schedule count must be an integer in [1, 50], got {type(self.count).__name__}")
        if not 1 <= self.count <= 50:
            raise ValueError(f"gust_schedule count must be in [1, 50], got {self.count}")
        try:
            lo, hi = self.amplitude_range
        except (TypeError, ValueError):
            raise TypeError(f"gust_schedule amplitude_range must be a pair (lo, hi) of speeds [m/s], "
                            f"got {self.amplitude_range!r}") from None
        lo, hi = _num("gust_schedule amplitude_range[0] [m/s]", lo), _num("gust_schedule amplitude_range[1] [m/s]", hi)
        if not 0 <= lo <= hi:
            raise ValueError(f"gust_schedule amplitude_range must satisfy 0 <= lo <= hi [m/s], got {self.amplitude_range}")
        d = _pos("gust_schedule duration [s]", self.duration)
        sp = _pos("gust_schedule spacing [s]", self.spacing)
        if sp < d:
            raise ValueError(f"gust_schedule spacing must be >= duration (gusts must not overlap), got spacing {sp} "
                             f"< duration {d}")
        _pos("gust_schedule first [s]", self.first, allow_zero=True)
        if not isinstance(self.random_sign, (bool, np.bool_)):
            raise TypeError(f"gust_schedule random_sign must be a bool, got {type(self.random_sign).__name__}")
        if self.direction not in GUST_DIRECTIONS:
            raise ValueError(f"gust_schedule direction must be one of {GUST_DIRECTIONS}, got {self.direction!r}")

    @property
    def end(self) -> float:
        """Time [s] by which every gust of the schedule is over."""
        return float(self.first + self.count * self.spacing)

    @property
    def n_uniforms(self) -> int:
        """Uniform draws per reset (onset, speed, sign per gust)."""
        return 3 * int(self.count)

    def draw(self, U):
        """Onsets [s] and signed peak speeds [m/s], each (B, count), from uniforms ``U``
        (B, :attr:`n_uniforms`) — the per-member draws of the core's reset."""
        U = np.asarray(U, float).reshape(-1, 3, int(self.count))
        i = np.arange(self.count)
        start = self.first + i * self.spacing + U[:, 0] * (self.spacing - self.duration)
        lo, hi = (float(v) for v in self.amplitude_range)
        amp = lo + (hi - lo) * U[:, 1]
        if self.random_sign:
            amp = np.where(U[:, 2] < 0.5, -amp, amp)
        return start, amp

    def wind(self, t, starts, amps) -> np.ndarray:
        """Wind ``(N, m, 2)`` at episode times ``t`` (N, m) for onsets ``starts`` and signed
        speeds ``amps`` (N, count)."""
        s = (np.asarray(t, float)[..., None] - np.asarray(starts, float)[:, None, :]) / self.duration
        bump = np.where((s >= 0) & (s <= 1), 0.5 * (1 - np.cos(2 * np.pi * s)), 0.0)
        mag = np.sum(bump * np.asarray(amps, float)[:, None, :], axis=-1)
        out = np.zeros(mag.shape + (2,))
        out[..., 1 if self.direction == "vertical" else 0] = mag
        return out


@dataclass(frozen=True)
class Turbulence:
    """Ornstein–Uhlenbeck turbulence per wind component.

    Parameters
    ----------
    sigma : (float, float)
        Standard deviations of ``(W_x, W_z)`` (m/s).
    correlation_time : float
        τ (s).
    """

    sigma: tuple = (0.1, 0.1)
    correlation_time: float = 0.05

    def __post_init__(self):
        try:
            s = np.asarray(self.sigma, float)
        except (TypeError, ValueError):
            raise TypeError(f"sigma must be two non-negative numbers [m/s], got {self.sigma!r}") from None
        if s.shape != (2,) or not np.all(np.isfinite(s)) or np.any(s < 0):
            raise ValueError(f"sigma must be two non-negative numbers, got {self.sigma}")
        _pos("correlation_time", self.correlation_time)

    def initial(self, rng, n: int = 1) -> np.ndarray:
        """Stationary draw, shape (n, 2)."""
        return rng.normal(size=(n, 2)) * np.asarray(self.sigma)

    def advance(self, w, dt, noise) -> np.ndarray:
        """Exact OU update over ``dt`` given standard-normal ``noise`` of ``w``'s shape."""
        a = np.exp(-dt / self.correlation_time)
        return a * w + np.sqrt(1 - a * a) * np.asarray(self.sigma) * noise
