"""Argument checks shared by the averaging and equilibrium routines.

``analysis`` imports nothing from the project, so these are its own; the messages name the
parameter and the allowed range, as everywhere in the project.
"""

from __future__ import annotations

import numbers

import numpy as np


def check_callable(f, name):
    """``f`` itself if callable, else TypeError naming ``name``."""
    if not callable(f):
        raise TypeError(f"{name} must be callable, got {type(f).__name__}")
    return f


def check_positive(v, name):
    """A finite real number > 0 as a float."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise TypeError(f"{name} must be a positive real number, got {v!r}")
    v = float(v)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be finite and > 0, got {v}")
    return v


def check_output(val, expected_shape, name):
    """The array a user callable returned, if it has the shape the caller needs."""
    val = np.asarray(val, dtype=float)
    if val.shape != tuple(expected_shape):
        raise ValueError(f"{name} returned shape {val.shape}, expected {tuple(expected_shape)}")
    return val
