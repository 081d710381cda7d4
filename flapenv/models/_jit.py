"""numba ``njit`` with an on-disk cache where possible.

``cache=True`` makes a warm process start in well under a second, but numba writes the cache
beside the source (``__pycache__``) or into ``NUMBA_CACHE_DIR``. Where neither is writable (a
read-only site-packages, a locked-down container) caching is switched off and the kernels are
compiled in memory, with one warning, instead of failing at import.
Fastmath stays off (bitwise-reproducible kernels) and there is no ``parallel``: on contended
cores ``prange`` lost to the serial loop.
"""

from __future__ import annotations

import functools
import os
import tempfile
import warnings
from pathlib import Path

import numba

__all__ = ["njit", "CACHE_ENABLED"]


def _cache_writable() -> bool:
    """Whether one of numba's cache locations is writable: NUMBA_CACHE_DIR if set, else the
    in-tree ``__pycache__`` or the user-wide cache (the order numba itself tries)."""
    from numba.misc.appdirs import AppDirs

    target = os.environ.get("NUMBA_CACHE_DIR")
    if target:
        candidates = [Path(target)]
    else:
        candidates = [Path(__file__).parent / "__pycache__",
                      Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)]
    for path in candidates:
        try:
            path.mkdir(parents=True, exist_ok=True)
            tempfile.TemporaryFile(dir=path).close()
            return True
        except OSError:
            continue
    return False


CACHE_ENABLED = _cache_writable()
if not CACHE_ENABLED:
    warnings.warn(
        "flapenv: the numba cache directory is not writable; compiled kernels are kept in memory "
        "only (each new process compiles them again, a few seconds). Set NUMBA_CACHE_DIR to a "
        "writable directory to cache them.",
        RuntimeWarning,
        stacklevel=2,
    )


def njit(*args, **kwargs):
    """``numba.njit`` with ``cache`` on when the cache is writable, fastmath off."""
    kwargs.setdefault("cache", CACHE_ENABLED)
    kwargs.setdefault("fastmath", False)
    if args and callable(args[0]) and len(args) == 1:
        return numba.njit(**kwargs)(args[0])
    return functools.partial(_njit_decorate, args, kwargs)


def _njit_decorate(args, kwargs, fn):
    return numba.njit(*args, **kwargs)(fn)
