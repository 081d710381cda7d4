"""Benchmarks of the actuated bird vector field (not run by default: ``pytest -m bench -s``).

Figures are printed (minimum over repeats, microseconds per batched call); ratios come from one
run. No wall-clock assertions. "cold" = the geometry of the call's (t, A_sx) is not memoised
(times cycle through a prefetched grid), "memo hit" = the same (t, A_sx) as the previous call,
"RK4 step / 4" = the call pattern t, t+h/2, t+h/2, t+h of one RK4 step (two cold geometries),
which is what an integrator sees.
"""

from __future__ import annotations

import itertools
import timeit

import numpy as np
import pytest

from flapenv.models.bird import ActuatedBird, BirdModel, BirdParams

pytestmark = pytest.mark.bench

T = 0.25
STEPS = 160  # RK4 steps per wingbeat
GRID = np.arange(2 * STEPS) * T / (2 * STEPS)  # every stage time of one period
X_REF = np.array([16.0, 0.5, 0.1, 0.01])


def _us(fn, number, repeat=5):
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _case(N, seed=0):
    rng = np.random.default_rng(seed)
    X = X_REF + rng.normal(0.0, 0.3, (N, 4))
    A = 43.5 + rng.uniform(-4.0, 4.0, N)
    rz = -0.05 + rng.uniform(-0.01, 0.01, N)
    wind = rng.normal(0.0, 1.0, (N, 2))
    ms = 1.0 + rng.uniform(-0.1, 0.1, N)
    t_pm = [GRID[rng.integers(0, len(GRID), N)] for _ in range(8)]
    return X, A, rz, wind, ms, t_pm


def _timings(bird, N, number):
    X, A, rz, wind, ms, t_pm = _case(N)
    grid = itertools.cycle(GRID.tolist())
    pm = itertools.cycle(t_pm)
    kw = dict(wind=wind, mass_scale=ms, inertia_scale=ms)
    rk = itertools.cycle(range(STEPS))

    def rk4_step():
        k = next(rk)
        t0, t1, t2 = GRID[2 * k], GRID[2 * k + 1], GRID[(2 * k + 2) % len(GRID)]
        for t in (t0, t1, t1, t2):
            bird.f(t, X, A, rz, **kw)

    bird.f(0.1, X, A, rz, **kw)
    return {
        "shared t and A_sx (one geometry)": _us(lambda: bird.f(0.1, X, **kw), number),
        "same t, per-member actions, cold": _us(lambda: bird.f(next(grid), X, A, rz, **kw),
                                                number),
        "same t, per-member actions, memo hit": _us(lambda: bird.f(0.1, X, A, rz, **kw),
                                                    number),
        "same t, RK4 step / 4": _us(rk4_step, max(1, number // 4)) / 4,
        "per-member t and actions, cold": _us(lambda: bird.f(next(pm), X, A, rz, **kw),
                                              number),
    }


def _profile(bird, N, per_member_t, calls=30):
    X, A, rz, wind, ms, t_pm = _case(N, seed=1)
    kern = bird._kernels[0]
    kern.prof = {}
    try:
        for i in range(calls):
            t = t_pm[i % len(t_pm)] if per_member_t else GRID[i % len(GRID)]
            bird.f(t, X, A, rz, wind=wind)
        return {k: float(np.median(v)) * 1e6 for k, v in kern.prof.items()}
    finally:
        kern.prof = None


def test_bench_actuated_bird(capsys):
    bird = ActuatedBird(BirdParams())
    n_built = bird.prefetch(GRID)
    t_pref = _us(lambda: ActuatedBird(BirdParams()).prefetch(GRID), 1, 3) / len(GRID)
    assert n_built == len(GRID)
    ref = BirdModel(BirdParams().with_amplitude(43.5))
    ref.prefetch(GRID)
    sizes = (1, 64, 256, 1024)
    table = {}
    for N in sizes:
        number = {1: 200, 64: 100, 256: 40, 1024: 20}[N]
        X = _case(N)[0]
        row = {"BirdModel.f, N states at one cached frame (reference)":
               _us(lambda: ref.f(0.1, X), number)}
        row.update(_timings(bird, N, number))
        table[N] = row
    threaded = ActuatedBird(BirdParams(), n_threads=2)
    threaded.prefetch(GRID)
    thr = _timings(threaded, 1024, 20)
    prof_same = _profile(bird, 1024, False)
    prof_pm = _profile(bird, 1024, True)

    with capsys.disabled():
        print("\nActuatedBird.f, microseconds per batched call (min of repeats)")
        names = list(table[1])
        print(f"{'':56s}" + "".join(f"{'N=' + str(N):>10s}" for N in sizes))
        for name in names:
            print(f"{name:56s}" + "".join(f"{table[N][name]:10.0f}" for N in sizes))
        print(f"\nN=1024 with n_threads=2 (on this machine's 2 shared cores):")
        for name, v in thr.items():
            print(f"  {name:54s}{v:10.0f}   (x{table[1024][name] / v:.2f} vs 1 thread)")
        per_eval = min(table[1024]["same t, RK4 step / 4"], thr["same t, RK4 step / 4"])
        print(f"\nshape-table build (prefetch), per instant: {t_pref:.0f} us")
        print(f"N=1024, RK4 ({STEPS} steps/wingbeat, {4 * STEPS} evaluations): "
              f"{per_eval:.0f} us/evaluation -> {1024 / (4 * STEPS * per_eval * 1e-6):.0f} "
              "simulated bird-wingbeats per second (goal 2000)")
        for title, prof in (("same t, cold", prof_same), ("per-member t, cold", prof_pm)):
            tot = sum(prof.values())
            print(f"\nprofile N=1024, {title} (median per stage, us; total {tot:.0f}):")
            for k, v in prof.items():
                print(f"  {k:44s}{v:8.0f}  {100 * v / tot:5.1f} %")
