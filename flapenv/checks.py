"""Argument checks shared by the environments, the models and every command line.

Each check returns the value in its canonical type or raises a ``TypeError`` (wrong kind) or
``ValueError`` (out of range) whose message names the parameter and what is allowed, so that
an env constructor, ``reset(options=...)``, ``--set KEY=VALUE`` and a sweep configuration word
the same mistake the same way. Booleans are never numbers here (``True`` is an ``int`` to
Python, never a perturbation size or a seed to us).
"""

from __future__ import annotations

import math
from typing import Iterable, Optional

import numpy as np

__all__ = ["is_number", "is_integer", "number", "integer", "choice", "finite_array"]


def is_number(v) -> bool:
    """A real number that is not a bool (Python or numpy)."""
    return not isinstance(v, (bool, np.bool_)) and isinstance(v, (int, float, np.integer, np.floating))


def is_integer(v) -> bool:
    """An integer that is not a bool (Python or numpy)."""
    return not isinstance(v, (bool, np.bool_)) and isinstance(v, (int, np.integer))


def _interval(lo, hi, lo_open, hi_open, unit) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    a = "-inf" if lo is None else (f"{lo:d}" if is_integer(lo) else f"{lo:g}")
    b = "inf" if hi is None else (f"{hi:d}" if is_integer(hi) else f"{hi:g}")
    return f"in {left}{a}, {b}{right}" + (f" {unit}" if unit else "")


def number(name: str, v, *, lo: Optional[float] = None, hi: Optional[float] = None, lo_open: bool = False,
           hi_open: bool = False, unit: str = "") -> float:
    """``v`` as a finite float within the bounds (``None``: unbounded on that side)."""
    allowed = _interval(lo, hi, lo_open or lo is None, hi_open or hi is None, unit)
    if not is_number(v):
        raise TypeError(f"{name} must be a number {allowed}, got {type(v).__name__}")
    f = float(v)
    ok = math.isfinite(f)
    if ok and lo is not None:
        ok = f > lo if lo_open else f >= lo
    if ok and hi is not None:
        ok = f < hi if hi_open else f <= hi
    if not ok:
        raise ValueError(f"{name} must be a finite number {allowed}, got {v!r}")
    return f


def integer(name: str, v, *, lo: Optional[int] = None, hi: Optional[int] = None, unit: str = "") -> int:
    """``v`` as an int within ``[lo, hi]`` (``None``: unbounded on that side)."""
    allowed = _interval(lo, hi, lo is None, hi is None, unit)
    if not is_integer(v):
        raise TypeError(f"{name} must be an integer {allowed}, got {type(v).__name__}")
    i = int(v)
    if (lo is not None and i < lo) or (hi is not None and i > hi):
        raise ValueError(f"{name} must be an integer {allowed}, got {v!r}")
    return i


def choice(name: str, v, allowed: Iterable):
    """``v`` if it is one of ``allowed`` (compared with ``==``; strings stay case-sensitive)."""
    allowed = tuple(allowed)
    if isinstance(v, (list, dict, set, np.ndarray)) or v not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {v!r}")
    return v


def finite_array(name: str, v, *, shape: Optional[tuple] = None, ndim: Optional[int] = None) -> np.ndarray:
    """``v`` as a finite float64 array (of ``shape`` or ``ndim`` when given)."""
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a numeric array, got {type(v).__name__}") from None
    if shape is not None and a.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-D array, got {a.ndim}-D")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite (no NaN or inf)")
    return a
