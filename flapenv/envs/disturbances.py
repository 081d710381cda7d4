"""Atmospheric disturbances for the flier environments (all off by default, all seeded).

Wind is an inertial air velocity ``(W_x, W_z)`` in m/s: ``W_x`` forward, ``W_z`` **downward**
(the same axes as the models' inertial frames). Each model turns it into the air velocity its
aerodynamics sees.

* :class:`DiscreteGust` — the classical "1 − cosine" discrete gust (as in certification gust
  loads): ``W(t) = ½ A (1 − cos(2π (t − t_s)/D))`` for ``t_s ≤ t ≤ t_s + D``, zero otherwise.
* :class:`Turbulence` — continuous turbulence as first-order (Dryden-like) coloured noise per
  component, an Ornstein–Uhlenbeck process with standard deviation ``σ`` and correlation time
  ``τ`` (for hover there is no mean airspeed to turn a length scale into a time scale, so the
  time scale is the parameter). Sampled exactly at the control decisions and held in between.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = ["DiscreteGust", "Turbulence", "GUST_DIRECTIONS"]

GUST_DIRECTIONS = ("vertical", "horizontal")


def _num(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(v).__name__}")
    v = float(v)
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _pos(name, v, allow_zero=False):
    v = _num(name, v)
    if v < 0 or (v == 0 and not allow_zero):
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'} and finite, got {v}")
    return v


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
