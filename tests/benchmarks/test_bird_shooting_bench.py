"""Benchmarks of the bird limit-cycle analyses (not run by default: ``pytest -m bench -s``).

Prints the full reference solve (paper settings: M = 5, 152 RK4 steps per period, semi-analytical
Jacobians, from the paper's guess, max|E| < 1e-5), the time per Levenberg–Marquardt pass and per
load evaluation, a cProfile summary, and the speed-up over the authors' code measured on this
machine (before the compiled kernels: ≈ 1,140 s for M = 2 / 70 steps, ≈ 4,600 s for M = 5). Ratios are from one run;
no wall-clock assertions.
"""

from __future__ import annotations

import cProfile
import io
import pstats
import time
import timeit

import numpy as np
import pytest

from analysis import rk4, rk4_variational
from flapenv.studies import bird as B
from flapenv.models.bird import BirdParams
from flapenv.models.protocol import FlierField

pytestmark = pytest.mark.bench

AUTHORS_M5_S = 4600.0
AUTHORS_M2_S = 1140.0
AUTHORS_M2_PASS_S = 144.0


def _best(fn, repeat=3):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = fn()
        out.append(time.perf_counter() - t0)
    return min(out), r


def test_bench_bird_shooting(capsys):
    model = B.prepared_model()
    # cold: frames built inside the timed region (what a fresh process pays)
    def cold():
        model.clear_cache()
        return B.reference_cycle()

    t_cold, r = _best(cold)
    t_warm, r = _best(B.reference_cycle)
    assert r.success
    n_pass = r.njev
    # one Jacobian evaluation = variational RK4 over the 4 segments (+ the continuity residual)
    fld = FlierField()
    tn = r.t_nodes
    tau = r.T / 4
    m = -(-150 // 4)
    t_var = min(timeit.repeat(lambda: rk4_variational(fld.f, fld.dfdx, tn, r.points, tn + tau, m,
                                                      model, trajectory=True),
                              number=3, repeat=3)) / 3
    t_rk4 = min(timeit.repeat(lambda: rk4(model.f, tn, r.points, tn + tau, m), number=3,
                              repeat=3)) / 3
    # load evaluations (cached frames)
    x1 = r.points[0]
    t4 = np.asarray(tn)
    us = lambda fn, n: min(timeit.repeat(fn, number=n, repeat=5)) / n * 1e6  # noqa: E731
    loads_1 = us(lambda: model.loads(0.01, x1), 2000)
    loads_4 = us(lambda: model.loads(t4, r.points), 1000)
    fj_4 = us(lambda: model.f_and_dfdx(t4, r.points), 1000)
    evals_per_pass = 4 * m * 4  # stages x steps x segments (state evaluations with Jacobian)

    # parity mode, the authors' default single shooting (M = 2, 70 points)
    t_par, rp = _best(lambda: B.solve_cycle(BirdParams.authors_code(), n_segments=1, n_steps=69),
                      repeat=1)

    # profile of a warm reference solve
    pr = cProfile.Profile()
    pr.enable()
    B.reference_cycle()
    pr.disable()
    buf = io.StringIO()
    pstats.Stats(pr, stream=buf).sort_stats("tottime").print_stats(14)

    lines = [
        "",
        "bird shooting benchmarks (2 shared cores)",
        f"reference solve, cold frames   : {t_cold:8.3f} s  ({r.nit} LM iterations, {n_pass} "
        f"Jacobian evaluations)",
        f"reference solve, warm frames   : {t_warm:8.3f} s",
        f"  per LM pass (solve / njev)   : {t_warm / n_pass * 1e3:8.1f} ms",
        f"  variational RK4, 4 segments  : {t_var * 1e3:8.1f} ms  ({evals_per_pass} state "
        f"evaluations with Jacobian = {t_var / evals_per_pass * 1e6:.0f} us each)",
        f"  plain RK4, 4 segments        : {t_rk4 * 1e3:8.1f} ms",
        f"loads, 1 state, cached frame   : {loads_1:8.1f} us",
        f"loads, 4 states at 4 times     : {loads_4:8.1f} us",
        f"f_and_dfdx, 4 states, 4 times  : {fj_4:8.1f} us",
        f"parity M=2, 69 steps (authors' settings): {t_par:6.2f} s, {rp.nit} LM iterations, "
        f"{t_par / rp.njev:.3f} s per pass",
        "speed-up over the authors' code on this machine:",
        f"  M = 5 reference: {AUTHORS_M5_S:.0f} s / {t_cold:.2f} s = {AUTHORS_M5_S / t_cold:.0f}x "
        f"(goal >= 300x, <= 4 s)",
        f"  M = 2 parity   : {AUTHORS_M2_S:.0f} s / {t_par:.2f} s = {AUTHORS_M2_S / t_par:.0f}x",
        f"  per LM pass    : {AUTHORS_M2_PASS_S:.0f} s / {t_warm / n_pass * 1e3:.1f} ms = "
        f"{AUTHORS_M2_PASS_S / (t_warm / n_pass):.0f}x (authors' M = 2 pass vs our M = 5 pass)",
        "profile of a warm reference solve (top by own time):",
        buf.getvalue(),
    ]
    with capsys.disabled():
        print("\n".join(lines))
