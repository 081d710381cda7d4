"""Benchmarks of the bird model (not run by default: ``pytest -m bench -s``).

Figures are printed (minimum over repeats, microseconds); ratios are from the same run. No
wall-clock assertions.
"""

from __future__ import annotations

import time
import timeit

import numpy as np
import pytest

from flapenv.models.bird import BirdModel, BirdParams
from flapenv.models.bird.aero import build_frame, build_frames

pytestmark = pytest.mark.bench

X_REF = np.array([16.0, 0.5, 0.1, 0.01])


def _us(fn, number, repeat=7):
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def _rk4_segment(model, x, t0, tau, n):
    ts = np.linspace(t0, t0 + tau, n)
    for k in range(n - 1):
        t, h = ts[k], ts[k + 1] - ts[k]
        k1 = model.f(t, x)
        k2 = model.f(t + h / 2, x + h / 2 * k1)
        k3 = model.f(t + h / 2, x + h / 2 * k2)
        k4 = model.f(t + h, x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _ralston_monodromy(model, x, t0, tau, n=30):
    ts = np.linspace(t0, t0 + tau, n)
    J = np.eye(4)
    for k in range(n - 1):
        t, h = ts[k], ts[k + 1] - ts[k]
        f1, A1 = model.f_and_dfdx(t, x)
        x2, J2 = x + 2 / 3 * h * f1, J + 2 / 3 * h * (A1 @ J)
        f2, A2 = model.f_and_dfdx(t + 2 / 3 * h, x2)
        x = x + h * (0.25 * f1 + 0.75 * f2)
        J = J + h * (0.25 * (A1 @ J) + 0.75 * (A2 @ J2))
    return J


def test_bench_bird_model(capsys):
    p = BirdParams()
    pp = BirdParams.authors_code()
    m, mp = BirdModel(p), BirdModel(pp)
    X64 = X_REF + np.random.default_rng(0).normal(0, 0.1, (64, 4))
    t = 0.1
    m.f(t, X_REF)
    mp.f(t, X_REF)
    ts600 = np.linspace(0.0, 0.25, 600)
    rows = {
        "frame build, one instant (2 wing geometries + matrices)":
            _us(lambda: build_frame(0.1, p.wing, p.gait, p.disc, p.aero), 100),
        "frame build, one instant in the smoothing window":
            _us(lambda: build_frame(0.125, p.wing, p.gait, p.disc, p.aero), 100),
        "frame build per instant, 600 instants vectorised":
            _us(lambda: build_frames(ts600, p.wing, p.gait, p.disc, p.aero), 1, 3) / 600,
        "loads, 1 state (cached frame)": _us(lambda: m.loads(t, X_REF), 2000),
        "f, 1 state (cached frame)": _us(lambda: m.f(t, X_REF), 2000),
        "f, 64 states (cached frame)": _us(lambda: m.f(t, X64), 500),
        "f, 4 states at 4 distinct times": _us(
            lambda: m.f(np.array([0.0, 0.0625, 0.125, 0.1875]), X64[:4]), 500),
        "dfdx analytic, 1 state": _us(lambda: m.dfdx(t, X_REF), 2000),
        "dfdx analytic, 64 states": _us(lambda: m.dfdx(t, X64), 300),
        "f_and_dfdx, 1 state": _us(lambda: m.f_and_dfdx(t, X_REF), 2000),
        "dfdx central differences, 1 state": _us(lambda: m.dfdx(t, X_REF, mode="central"), 500),
        "parity: f, 1 state (~39 circulation passes)": _us(lambda: mp.f(t, X_REF), 300),
        "parity: dfdx authors' forward differences, 1 state": _us(lambda: mp.dfdx(t, X_REF),
                                                                  300),
    }

    # limit-cycle workload of spec §11 with M = 5, t_steps = 38 (148 RK4 steps per period):
    # one residual (4 segments) + one set of monodromies (4 x 29 Ralston steps), cold and warm
    M, tau = 5, 0.25 / 4
    m.clear_cache()
    t0 = time.perf_counter()
    for k in range(M - 1):
        _rk4_segment(m, X_REF, k * tau, tau, 38)
        _ralston_monodromy(m, X_REF, k * tau, tau)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    for k in range(M - 1):
        _rk4_segment(m, X_REF, k * tau, tau, 38)
        _ralston_monodromy(m, X_REF, k * tau, tau)
    warm = time.perf_counter() - t0
    n_frames = m.cache_info()["size"]

    with capsys.disabled():
        print("\nbird model benchmarks (min over repeats)")
        for k, v in rows.items():
            print(f"  {k:58s} {v:9.1f} us")
        f1, f64 = rows["f, 1 state (cached frame)"], rows["f, 64 states (cached frame)"]
        one = rows["frame build, one instant (2 wing geometries + matrices)"]
        vec = rows["frame build per instant, 600 instants vectorised"]
        print(f"  {'ratio f(64 states) / (64 x f(1 state))':58s} {f64 / (64 * f1):9.3f}")
        print(f"  {'ratio on-demand / vectorised frame build':58s} {one / vec:9.1f}")
        print(f"  one LM pass workload (592 f + 232 f_and_dfdx, {n_frames} frames): "
              f"cold {cold * 1e3:.0f} ms, warm {warm * 1e3:.0f} ms")
    assert np.isfinite(list(rows.values())).all()
