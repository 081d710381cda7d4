"""Compiled hawkmoth kernels vs the lambdified numpy oracle
(``pytest -m bench -s tests/benchmarks/test_hawkmoth_kernel_bench.py``).

Prints one table of per-call times measured in one run (shared machines vary: compare the
ratios): the field (gust + mass + inertia on), the exact Jacobian, and ``advance`` of 30 RK4 steps
(one env decision of the hawkmoth at 120 steps per wingbeat, 4 decisions per wingbeat), for
N = 1, 64 and 1024 members. Compiled = :class:`~flapenv.models.hawkmoth.HawkmothFlier`
(including its Python argument handling); oracle = :mod:`flapenv.models._hawkmoth_oracle`
(the pre-numba implementation) with :func:`analysis.rk4`. The cold compile time (empty numba
cache, field + Jacobian + advance) is measured in a subprocess.
"""

import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from analysis import rk4
from flapenv.models import _hawkmoth_oracle as oracle
from flapenv.models.hawkmoth import HawkmothFlier, HawkmothParams
from flapenv.models.protocol import Mods

pytestmark = pytest.mark.bench

P = HawkmothParams()
N_STEPS = 30


def per_call(fn, budget=0.5, min_repeat=3):
    fn()  # warm-up: compilation / cache load, sympy kernel generation
    n, t0 = 0, time.perf_counter()
    while n < min_repeat or time.perf_counter() - t0 < budget:
        fn()
        n += 1
    return (time.perf_counter() - t0) / n


def _case(n):
    rng = np.random.default_rng(0)
    x = np.zeros((n, 6))
    x[:, 1] = rng.uniform(-1, 1, n)
    x[:, 2] = rng.uniform(-0.3, 0.3, n)
    x[:, 4] = rng.normal(0, 100, n)
    t = rng.uniform(0, P.period, n)
    U1, U2 = P.U_dagger * (1 + 0.05 * rng.normal(size=n)), 0.05 * P.U_dagger * rng.normal(size=n)
    wg, ms, Is = 0.3 * np.ones(n), 1.1 * np.ones(n), 0.9 * np.ones(n)
    return x, t, U1, U2, wg, ms, Is


def _cold_compile_seconds():
    code = ("import time, numpy as np; t = time.perf_counter(); "
            "from flapenv.models.hawkmoth import HawkmothFlier; fl = HawkmothFlier(); "
            "x = np.zeros((2, 6)); fl.f(0.0, x); fl.f_and_dfdx(0.0, x); "
            "fl.advance(0.0, x, None, 1e-4, 2); print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def test_kernel_speed_table():
    fl = HawkmothFlier(P)
    h = P.period / 120
    rows = []
    for n in (1, 64, 1024):
        x, t, U1, U2, wg, ms, Is = _case(n)
        u, wind, mods = np.stack([U1, U2], -1), np.stack([0 * wg, wg], -1), Mods(ms, Is)
        dm, dI = ms - 1.0, Is - 1.0

        def oracle_field(tt, xx, _=None):
            return oracle.field(tt, xx, P, U1, U2, wg, dm, dI)

        cases = {
            "field": (lambda: fl.f(t, x, u, wind=wind, mods=mods), lambda: oracle_field(t, x)),
            "field + Jacobian": (lambda: fl.f_and_dfdx(t, x, u, wind=wind, mods=mods),
                                 lambda: oracle.jacobian(t, x, P, U1, U2, wg, dm, dI)),
            f"advance {N_STEPS} steps": (
                lambda: fl.advance(t, x, u, h, N_STEPS, wind=wind, mods=mods),
                lambda: rk4(oracle_field, t, x, t + N_STEPS * h, N_STEPS)),
        }
        for name, (comp, ref) in cases.items():
            tc, to = per_call(comp), per_call(ref, budget=1.0)
            rows.append((name, n, tc, to))
    lines = ["", f"{'':22s} {'N':>5s} {'compiled':>12s} {'numpy oracle':>14s} {'speed-up':>9s}"]
    for name, n, tc, to in rows:
        lines.append(f"{name:22s} {n:5d} {tc * 1e6:10.1f} µs {to * 1e6:12.1f} µs {to / tc:8.0f}x")
    print("\n".join(lines))
    for name, n, tc, to in rows:
        print(f"  {name}, N = {n}: {tc / n * 1e9 / (4 * N_STEPS if 'advance' in name else 1):.0f} ns per member"
              + (" and field call" if "advance" in name else ""))
    print(f"  cold compile (empty numba cache: field, Jacobian, advance): {_cold_compile_seconds():.1f} s")
