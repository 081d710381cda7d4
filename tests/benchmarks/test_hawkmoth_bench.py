"""Benchmarks of the hawkmoth analyses (``pytest -m bench -s tests/benchmarks/test_hawkmoth_bench.py``).

Prints timings measured in one run (shared machines vary: compare ratios, not absolutes): the
hover shooting + Floquet (goal ≤ 2 s), per-call costs of f, dfdx and the flier's f for 1 and 1024
states, the exact averaged field and the exact brackets.
"""

import time

import numpy as np
import pytest

from flapenv.studies import hawkmoth as ha
from flapenv.models import hawkmoth as hm
from flapenv.models.hawkmoth import HawkmothFlier, HawkmothParams
from flapenv.models.protocol import Mods

pytestmark = pytest.mark.bench

P = HawkmothParams()


def per_call(fn, repeat=50):
    fn()  # warm-up (kernel generation, caches)
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat


def test_hover_shooting_floquet():
    ha.hover_orbit(P, U2=0.0)  # warm-up: kernel generation
    t = time.perf_counter()
    res = ha.hover_orbit(P)  # U2 = 0.07 U†, RK4 480 steps, LM with FD STM, Floquet
    dt = time.perf_counter() - t
    print(f"\nhover shooting + Floquet (RK4 480, U2 = 0.07 U†): {dt:.2f} s, {res.nit} LM steps, "
          f"U_R/U† = {res.U_R_over_U_dagger:.5f}")
    assert res.success
    t = time.perf_counter()
    ref = ha.hover_orbit_reference(P, U2=res.U2, x_guess=res.x0, U1_guess=res.U1)
    print(f"DOP853 reference (rtol 1e-12, Newton from the RK4 orbit): {time.perf_counter() - t:.2f} s, "
          f"{ref.nfev} RHS evaluations")


@pytest.mark.parametrize("n", [1, 1024])
def test_vector_field_costs(n):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(n, 6))
    x[:, 4] *= 100
    t = rng.uniform(0, P.period, n)
    U1 = P.U_dagger * np.ones(n)
    U2 = np.zeros(n)
    wg, dm, dI = 0.3 * np.ones(n), 0.1 * np.ones(n), 0.1 * np.ones(n)
    tf = per_call(lambda: hm.f(t, x, P, U=(U1, U2)))
    tj = per_call(lambda: hm.dfdx(t, x, P, U=(U1, U2)), 20)
    fl, u = HawkmothFlier(P), np.stack([U1, U2], -1)
    wind, mods = np.stack([np.zeros(n), wg], -1), Mods(1.0 + dm, 1.0 + dI)
    te0 = per_call(lambda: fl.f(t, x, u))
    te = per_call(lambda: fl.f(t, x, u, wind=wind, mods=mods))
    print(f"\nN = {n}: f {tf * 1e6:.0f} µs, dfdx {tj * 1e6:.0f} µs, flier f (no extras) {te0 * 1e6:.0f} µs, "
          f"flier f (gust + mass + inertia) {te * 1e6:.0f} µs  (ratio flier/f = {te / tf:.2f})")


def test_averaging_costs():
    x = np.zeros((17, 6))  # one trim Jacobian's worth of states
    U = P.U_dagger
    ta = per_call(lambda: ha.averaged_field_exact(x, U, 0.0, P), 10)
    tb = per_call(lambda: ha.brackets(x, P, 3), 10)
    t = time.perf_counter()
    av = ha.averaged_analysis(P)
    tt = time.perf_counter() - t
    print(f"\nexact averaged field, 17 states: {ta * 1e3:.1f} ms; exact brackets ad^0..3, 17 states: "
          f"{tb * 1e3:.1f} ms; exact trim + A, B: {tt:.2f} s (success {av.success})")
