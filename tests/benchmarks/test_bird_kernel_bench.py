"""Benchmarks of the compiled bird kernel vs the numpy implementations it replaced (not run by
default: ``pytest -m bench -s tests/benchmarks/test_bird_kernel_bench.py``).

"before" is ``tests/models/_bird_oracle.py``: the former per-member numpy field ``ActuatedBird`` (with
its geometry memo and dedupe; the environments integrated it with :func:`analysis.rk4` at float
times) and the former full-system ``BirdModel`` (``FullModel``, loads per distinct time).
"compiled" is :class:`BirdFlier` (field; ``advance`` = the RK4 loop in compiled code on the grid
tables) and :class:`BirdModel`. Members have distinct amplitudes, offsets, winds and grid phases
(the environments' case: no geometry is shared between members). Minimum over repeats; the
ratios are from the same run. The cold compile time is measured in a subprocess with an empty
numba cache. No wall-clock assertions.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import tempfile
import timeit

import numpy as np
import pytest

from analysis import rk4
from flapenv.models.bird import BirdFlier, BirdModel, BirdParams
from flapenv.models.protocol import Mods

from ..models import _bird_oracle as oracle

pytestmark = pytest.mark.bench

T = 0.25
N_GRID = 160
H = T / N_GRID
GRID = np.arange(2 * N_GRID) * (H / 2)  # every stage time of one period
X_REF = np.array([16.0, 0.5, 0.1, 0.01])


def _s(fn, number, repeat=5):
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def _case(N, seed=0):
    rng = np.random.default_rng(seed)
    X = X_REF + rng.normal(0.0, 0.3, (N, 4))
    A = 43.5 + rng.uniform(-3.0, 3.0, N)
    rz = -0.05 + rng.uniform(-0.01, 0.01, N)
    wind = rng.normal(0.0, 1.0, (N, 2))
    ms = 1.0 + rng.uniform(-0.1, 0.1, N)
    k0 = rng.integers(0, N_GRID, N)
    return X, A, rz, wind, ms, k0


def _cold_compile_seconds():
    code = ("import time; t = time.perf_counter(); import flapenv.models.bird.kernel; "
            "print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _warm_import_seconds():
    code = ("import time; t = time.perf_counter(); import flapenv.models.bird.kernel; "
            "print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def test_bench_bird_kernel(capsys):
    old = oracle.ActuatedBird(BirdParams())
    old.prefetch(GRID)
    new = BirdFlier(BirdParams())
    new.set_grid(0.0, N_GRID)
    rows = []
    for N in (1, 1024):
        X, A, rz, wind, ms, k0 = _case(N)
        u = np.stack((np.radians(A), rz), axis=-1)
        mods = Mods(ms, ms)
        t_cycle = itertools.cycle(GRID.tolist())
        num = 200 if N == 1 else 10
        # field: one call at one stage time, per-member inputs (geometry not memoised)
        f_old = _s(lambda: old.f(next(t_cycle), X, A, rz, wind, ms, ms), num)
        f_new = _s(lambda: new.f(next(t_cycle), X, u, wind=wind, mods=mods), num * 5)
        rows.append((f"field, N={N}", f_old, f_new))
        # 80-step advance from each member's own grid phase (as an environment decision)
        t0 = new.grid_times[k0]

        def adv_old():
            rk4(lambda tt, xx, _: old.f(tt, xx, A, rz, wind, ms, ms), t0, X, t0 + 80 * H, 80)

        a_old = _s(adv_old, 1, 2 if N > 1 else 3)
        a_new = _s(lambda: new.advance(t0, X, u, H, 80, wind=wind, mods=mods), 1 if N > 1
                   else 20, 3)
        rows.append((f"advance 80 steps, N={N}", a_old, a_new))
    # the analyses' call: field + analytic Jacobian of 4 shooting segments at 4 times
    fm, bm = oracle.FullModel(BirdParams()), BirdModel(BirdParams())
    ts4 = np.array([0.0, 0.0625, 0.125, 0.1875]) + 0.001
    X4 = np.broadcast_to(X_REF, (4, 4)).copy()
    fm.prefetch(ts4)
    bm.prefetch(ts4)
    rows.append(("BirdModel.f_and_dfdx, 4 states at 4 times",
                 _s(lambda: fm.f_and_dfdx(ts4, X4), 200), _s(lambda: bm.f_and_dfdx(ts4, X4),
                                                              2000)))
    rows.append(("BirdModel.f, 1 state", _s(lambda: fm.f(0.001, X_REF), 200),
                 _s(lambda: bm.f(0.001, X_REF), 2000)))
    cold = _cold_compile_seconds()
    warm = _warm_import_seconds()

    with capsys.disabled():
        print("\nbird physics: numpy before vs compiled kernel (seconds per call, min of repeats)")
        print(f"{'':44s}{'before':>12s}{'compiled':>12s}{'ratio':>9s}")
        for name, a, b in rows:
            print(f"{name:44s}{a:12.3e}{b:12.3e}{a / b:9.1f}")
        n1024 = [b for name, _, b in rows if name == "advance 80 steps, N=1024"][0]
        print(f"\nN=1024 advance: {n1024 / (1024 * 80) * 1e6:.2f} us per member-step "
              f"(4 field evaluations, 2 geometries)")
        print(f"import of flapenv.models.bird.kernel: cold (empty numba cache, compiles every "
              f"entry point) {cold:.1f} s, warm (cache) {warm:.2f} s")
