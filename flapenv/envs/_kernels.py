"""Compiled per-step bookkeeping of the flier environments (one loop over members).

After the model's ``advance`` the environment needs, per member: the finite check, the phase
update, the deviation from the trim cycle, the clipped normalised observation, the reward and
the termination flag. As numpy these are ~30 small array operations per step (most of a scalar
step's overhead); here they are one call.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from ..models._jit import ANNOUNCED, njit
from ..models._jit import announce_compile as announce_compile_of


@njit
def post_step(x_new, ok, x_old, k, beat, m, nodes, x_ref, scale, bound, weights, a, effort_w,
              x_out, obs, dev, reward, term, cost, effort):
    """Fill ``x_out, obs, dev, reward, term``, the weighted squared deviation ``cost``
    (Σ wᵢ (δxᵢ/sᵢ)²) and the effort mean(a²), and advance ``k``/``beat`` in place.

    A member whose new state is not finite keeps its old state (``ok`` is set False) and
    terminates; its observation stays finite and inside the observation space.
    """
    N, n = x_new.shape
    na = a.shape[1]
    two_pi = 2.0 * math.pi
    for i in range(N):
        fin = ok[i]
        if fin:
            for j in range(n):
                if not math.isfinite(x_new[i, j]):
                    fin = False
                    break
        ok[i] = fin
        kk = k[i] + m
        if kk >= nodes:
            kk -= nodes
            beat[i] += 1
        k[i] = kk
        q = 0.0
        out = not fin
        for j in range(n):
            xv = x_new[i, j] if fin else x_old[i, j]
            x_out[i, j] = xv
            d = xv - x_ref[kk, j]
            dev[i, j] = d
            if abs(d) > bound[j]:
                out = True
            z = d / scale[j]
            q += weights[j] * z * z
            ob = bound[j] / scale[j]
            obs[i, j] = min(max(z, -ob), ob)
        ph = two_pi * kk / nodes
        obs[i, n] = math.cos(ph)
        obs[i, n + 1] = math.sin(ph)
        e = 0.0
        for j in range(na):
            obs[i, n + 2 + j] = a[i, j]
            e += a[i, j] * a[i, j]
        term[i] = out
        cost[i] = q
        effort[i] = e / na
        reward[i] = 0.0 if out else math.exp(-0.5 * q) - effort_w * e / na


@njit
def observe(x, k, nodes, x_ref, scale, bound, a, obs, dev):
    """Observation and deviation of members in their current state (after a reset)."""
    N, n = x.shape
    na = a.shape[1]
    two_pi = 2.0 * math.pi
    for i in range(N):
        kk = k[i]
        for j in range(n):
            d = x[i, j] - x_ref[kk, j]
            dev[i, j] = d
            ob = bound[j] / scale[j]
            obs[i, j] = min(max(d / scale[j], -ob), ob)
        ph = two_pi * kk / nodes
        obs[i, n] = math.cos(ph)
        obs[i, n + 1] = math.sin(ph)
        for j in range(na):
            obs[i, n + 2 + j] = a[i, j]


def announce_compile(flier: str) -> None:
    """One line on stderr when the compiled kernels of ``flier`` (and the env's own) are about
    to be compiled rather than loaded from numba's on-disk cache (first process after an
    install or an edit: tens of seconds without a word otherwise). Silent on a cache hit; the
    check reads the cache index files of the kernels an env step runs (the model's
    ``advance_batch``, which compiles its callees with it, and this module's), milliseconds.
    A model that compiles at import (the bird) has announced itself there already."""
    if flier in ANNOUNCED:
        return
    from numba.core.registry import CPUDispatcher

    keys = (f".{flier}", f"_{flier}")
    kernels = []
    for name, mod in list(sys.modules.items()):
        # the flier's model modules (not the studies: their kernels are not the env's) and ours
        if mod is None or not (name == __name__ or (name.startswith("flapenv.models.") and any(k in name for k in keys))):
            continue
        for attr, fn in list(vars(mod).items()):
            if not isinstance(fn, CPUDispatcher) or getattr(fn, "__module__", None) != name:
                continue
            if name == __name__ or attr == "advance_batch":  # the model's step kernel (its callees compile with it)
                kernels.append(fn)
    announce_compile_of(flier, kernels)


def warm_up():
    """Compile (or load from the cache) both kernels on tiny inputs."""
    n, na = 2, 1
    x = np.zeros((1, n))
    ref = np.zeros((4, n))
    one = np.ones(n)
    a = np.zeros((1, na))
    post_step(x, np.ones(1, np.bool_), x, np.zeros(1, np.int64), np.zeros(1, np.int64), 1, 4, ref, one, one, one,
              a, 0.0, x.copy(), np.zeros((1, n + 2 + na), np.float32), x.copy(), np.zeros(1), np.zeros(1, np.bool_),
              np.zeros(1), np.zeros(1))
    observe(x, np.zeros(1, np.int64), 4, ref, one, one, a, np.zeros((1, n + 2 + na), np.float32), x.copy())
