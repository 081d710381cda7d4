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
import sys
import tempfile
import warnings
from pathlib import Path

import numba

__all__ = ["njit", "CACHE_ENABLED", "cache_hit", "announce_compile", "ANNOUNCED"]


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


#: Fliers whose compile notice has been printed in this process.
ANNOUNCED: set = set()


def cache_hit(fn) -> bool:
    """Whether numba's on-disk cache holds ``fn`` (a dispatcher not yet compiled in this process):
    reads the cache index only, milliseconds."""
    index = getattr(getattr(fn, "_cache", None), "_cache_file", None)
    try:
        return index is not None and bool(index._load_index())
    except Exception:  # an unreadable index: numba recompiles too
        return False


def announce_compile(flier: str, dispatchers) -> None:
    """One line on stderr, once per flier and process, if any of ``dispatchers`` is about to be
    compiled rather than loaded from the cache (tens of seconds without a word otherwise)."""
    if flier in ANNOUNCED:
        return
    cold = [fn for fn in dispatchers if not fn.signatures and not cache_hit(fn)]
    if cold:
        ANNOUNCED.add(flier)
        where = "cached on disk for later processes" if CACHE_ENABLED else "kept in memory only (no writable cache)"
        print(f"flapenv: compiling the {flier} kernels once (this can take tens of seconds; {where})",
              file=sys.stderr, flush=True)
