"""Argument checks shared by the environments, the models and every command line.

Each check returns the value in its canonical type or raises a ``TypeError`` (wrong kind) or
``ValueError`` (out of range) whose message names the parameter and what is allowed, so that
an env constructor, ``reset(options=...)``, ``--set KEY=VALUE`` and a sweep configuration word
the same mistake the same way. Booleans are never numbers here (``True`` is an ``int`` to
Python, never a perturbation size or a seed to us).
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Iterable, Optional, Sequence

import numpy as np

__all__ = ["is_number", "is_integer", "number", "integer", "choice", "finite_array", "writable_path"]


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


def writable_path(path, *, directory: bool = False, suffixes: Optional[Sequence[str]] = None) -> Path:
    """``path`` as a Path, once it is known that the tool can write it there: a file (or, with
    ``directory``, a directory) that exists and may be replaced, or a new one whose missing parent
    directories can be made. ``suffixes`` (e.g. ``(".gif", ".mp4")``, compared in lower case):
    the extensions the tool can write. Checked by making and removing a temporary file in the
    nearest existing directory (so that a read-only filesystem or a file in the way is found even
    as root, who ignores permissions). Raises ValueError saying why not."""
    text = os.fspath(path)
    if not str(text).strip():
        raise ValueError("an empty path")
    if "\0" in str(text):
        raise ValueError(f"{text!r} contains a NUL character")
    p = Path(text)
    if suffixes is not None and p.suffix.lower() not in tuple(s.lower() for s in suffixes):
        raise ValueError(f"{p}: unknown extension {p.suffix or '(none)'!r}; one of {', '.join(suffixes)}")
    try:
        if p.exists():
            if directory and not p.is_dir():
                raise ValueError(f"{p} is a file, not a directory")
            if not directory and p.is_dir():
                raise ValueError(f"{p} is a directory, not a file")
            where = p if directory else p.parent
        else:
            where = p.parent
            while not where.exists() and where != where.parent:
                where = where.parent
            if not where.is_dir():
                raise ValueError(f"cannot write {p}: {where} is a file, not a directory")
            most = os.pathconf(where, "PC_NAME_MAX") if hasattr(os, "pathconf") else 255
            long = [part for part in p.relative_to(where).parts if len(os.fsencode(part)) > most] \
                if p.is_relative_to(where) else []
            if long:
                raise ValueError(f"cannot write {p}: the name {long[0][:40]!r}... is longer than {most} bytes")
        fd, probe = tempfile.mkstemp(prefix=".write-test.", dir=where)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"cannot write {p}: {exc.strerror or exc}") from None
    return p
