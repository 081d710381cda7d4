"""Members split over threads: contiguous blocks of the leading axis, one compiled call each.

The batched kernels are compiled with ``nogil=True`` and every member's arithmetic is its own
(no reduction across members), so a block's results do not depend on where the batch was cut:
any thread count gives bit-identical output. A thread pool per thread count is kept for the
process (creating threads per step would cost more than a small batch's physics).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

from flapenv import checks

__all__ = ["available_cores", "resolve_threads", "n_blocks", "for_blocks", "MIN_BLOCK"]

#: Members per block below which another thread costs more than it saves (a pool hand-off is
#: a few µs; a hawkmoth member's decision is about 1 µs of physics per RK4 step).
MIN_BLOCK = 16

_POOLS: dict[int, ThreadPoolExecutor] = {}
_LOCK = threading.Lock()
# a forked child has none of its parent's threads: its pools would queue work for nobody
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_POOLS.clear)


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def resolve_threads(num_threads) -> int:
    """``num_threads`` as a positive int: an integer >= 1, or ``"auto"`` for :func:`available_cores`."""
    if isinstance(num_threads, str):
        if num_threads == "auto":
            return available_cores()
        raise ValueError(f"num_threads must be an integer >= 1 or 'auto', got {num_threads!r}")
    try:
        return checks.integer("num_threads", num_threads, lo=1)
    except (TypeError, ValueError) as e:
        raise type(e)(f"{e}; or 'auto'") from None


def _pool(workers: int) -> ThreadPoolExecutor:
    with _LOCK:
        pool = _POOLS.get(workers)
        if pool is None:
            pool = _POOLS[workers] = ThreadPoolExecutor(workers, thread_name_prefix="flapenv")
        return pool


def n_blocks(n: int, num_threads: int) -> int:
    """How many blocks :func:`for_blocks` cuts ``n`` members into (1: call the kernel directly,
    without slicing; the scalar env's path)."""
    return max(1, min(num_threads, n // MIN_BLOCK))


def for_blocks(n: int, num_threads: int, fn) -> None:
    """Call ``fn(lo, hi)`` on contiguous blocks covering ``range(n)``, on up to ``num_threads``
    threads (the calling thread takes the first block). Exceptions are re-raised here."""
    k = n_blocks(n, num_threads)
    if k == 1:
        fn(0, n)
        return
    cuts = [n * j // k for j in range(k + 1)]
    futures = [_pool(k - 1).submit(fn, cuts[j], cuts[j + 1]) for j in range(1, k)]
    try:
        fn(cuts[0], cuts[1])
    finally:
        for f in futures:
            f.result()
