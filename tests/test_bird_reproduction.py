"""Reproduction of Ducci et al. (2021) with the bird model: reference limit cycle and
its Floquet data (Table 3), level flight, the amplitude and stability-margin sweeps, Jacobian
routes, step refinement, the authors' code settings, the environments' trim cycle.

Tolerances are those of docs/reproduction.md. Sweeps are coarse here (a few points); the full sweeps run in
``python -m flapenv.reproduce bird``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flapenv.studies import bird as B
from flapenv.models.bird import BirdModel, BirdParams
from flapenv.models.protocol import FlierField


@pytest.fixture(scope="module")
def ref():
    return B.reference_cycle()


@pytest.fixture(scope="module")
def level(ref):
    return B.level_flight(x_guess=ref.points)


@pytest.fixture(scope="module")
def sweep_A(ref):
    return B.amplitude_sweep([40.0, 42.0, 44.0, 46.0], x_guess=ref.points, progress=False)


@pytest.fixture(scope="module")
def sweep_SM(ref):
    return B.stability_margin_sweep([-0.325, -0.275, -0.225, -0.20, -0.175], x_guess=ref.points,
                                    progress=False)


# ------------------------------------------------------------------------------ reference cycle
def test_reference_converges_like_the_paper(ref):
    assert ref.success, ref.message
    assert ref.nit <= 12
    assert ref.residual_history[0] > 0.1  # from the paper's guess, not from a converged cycle
    assert ref.residual_history[-1] < 1e-5
    assert ref.n_segments == 4 and ref.steps_per_period >= 150


def test_table3_multipliers(ref):
    mu = ref.multipliers
    assert abs(mu[0].imag) < 1e-12 and abs(mu[3].imag) < 1e-12
    assert abs(mu[0].real - 1.40) <= 0.015
    assert abs(mu[1].real - 0.829) <= 0.01 and abs(abs(mu[1].imag) - 0.260) <= 0.01
    assert mu[2] == pytest.approx(np.conj(mu[1]))
    assert abs(mu[3].real - 0.212) <= 0.02
    assert ref.floquet.n_unstable == 1
    assert ref.floquet.liouville_error < 1e-6


def test_unstable_eigenvector_and_doubling_time(ref):
    e1 = ref.summary["eigvec_unstable"]
    assert np.linalg.norm(e1) == pytest.approx(1.0) and e1[0] < 0
    np.testing.assert_allclose(e1, B.EIGVEC_PAPER, atol=0.02)
    # it is an eigenvector of the monodromy for Λ1
    np.testing.assert_allclose(ref.monodromy @ e1, ref.multipliers[0].real * e1, atol=1e-10)
    assert ref.summary["doubling_time"] == pytest.approx(0.51, abs=0.02)


def test_cycle_mean_loads_vanish(ref):
    s = ref.summary
    # net fixed-frame force (aero + weight) / m g and moment / m g c̄: periodic velocities
    assert np.max(np.abs(s["mean_loads"])) < 1e-3
    # not trivially: the loads themselves are O(0.1-0.5) along the cycle
    assert np.ptp(s["loads_fixed"], axis=0).min() > 0.2
    # the aerodynamic force carries the weight on average
    m, g = ref.params.body.mass, ref.params.body.g
    Lb = s["loads_body"][:-1]
    th = s["x"][:-1, 3]
    lift = np.mean(Lb[:, 0] * np.sin(th) - Lb[:, 1] * np.cos(th))
    assert lift == pytest.approx(m * g, rel=1e-3)


def test_tighter_tolerance_quadratic_convergence(ref):
    r = B.reference_cycle(tol=1e-11, x_guess=ref.points)
    assert r.success and r.residual_history[-1] < 1e-11
    np.testing.assert_allclose(r.multipliers, ref.multipliers, atol=1e-4)


def test_prefetched_grid_covers_every_stage_time():
    p = BirdParams().with_amplitude(41.37)  # a gait no other test uses
    model = B.prepared_model(p, 4, 150)
    before = model.cache_info()["misses"]
    fld = FlierField()
    from analysis import shoot

    shoot(fld.f, model.period, B.PAPER_GUESS, model, n_segments=4, n_steps=150,
          dfdx=fld.dfdx, tol=1e-5, max_iter=2)
    assert model.cache_info()["misses"] == before


# ------------------------------------------------------------------------------ level flight
def test_level_flight_is_one_solve(level):
    assert level.success, level.message
    assert level.theta is not None and level.theta.shape == (1,)
    assert abs(level.mean_W_ff) < 1e-6
    assert abs(level.summary["mean_W_ff"] - level.mean_W_ff) < 1e-9
    assert abs(level.A_sx_deg - 43.47) <= 0.15


def test_amplitude_sweep(sweep_A, level, ref):
    assert sweep_A["success"], sweep_A["message"]
    pts = {round(p["A_sx_deg"]): p for p in sweep_A["points"]}
    assert pts[42]["mean_W_ff"] < 0 < pts[44]["mean_W_ff"]
    U = [p["mean_U_ff"] for p in sweep_A["points"]]
    assert np.all(np.diff(U) > 0)
    beta = [p["path_angle_deg"] for p in sweep_A["points"]]
    assert np.all(np.diff(beta) > 0)
    mus = np.array([p["multipliers"] for p in sweep_A["points"]])
    assert np.max(np.abs(mus - pts[42]["multipliers"])) < 0.02
    np.testing.assert_allclose(pts[42]["multipliers"], ref.multipliers, atol=1e-4)
    # A* lies between the descending and the climbing amplitude, as a root of W̄(A)
    A = np.array([p["A_sx_deg"] for p in sweep_A["points"]])
    W = np.array([p["mean_W_ff"] for p in sweep_A["points"]])
    assert np.interp(0.0, W, A) == pytest.approx(level.A_sx_deg, abs=0.05)


# ------------------------------------------------------------------------------ SM sweep
def test_stability_margin_sweep(sweep_SM):
    assert sweep_SM["success"], sweep_SM["message"]
    pts = sweep_SM["points"]
    assert [round(p["SM"], 4) for p in pts] == [-0.325, -0.275, -0.225, -0.2, -0.175]
    assert not any(np.all(np.abs(p["multipliers"]) < 1) for p in pts)
    L1 = np.array([abs(p["multipliers"][0]) for p in pts])
    # the expanding multiplier falls as the shoulder approaches G on the cruise branch
    # (−32.5…−20 %); it turns near −18.75 % (docs/bird.md), so −17.5 % is not included here
    assert np.all(np.diff(L1[:4]) < 0)
    assert np.all(L1 > 1.1)
    for p in pts:
        assert p["max_abs_mean_loads"] < 2e-3


# ------------------------------------------------------------------------------ numerics
def test_semi_analytical_and_fd_jacobians_agree(ref):
    jr = B.jacobian_routes(x_guess=ref.points, tol=1e-9)
    assert jr["variational"].success and jr["fd"].success
    assert jr["variational"].jac == "variational" and jr["fd"].jac == "fd"
    assert jr["max_multiplier_diff"] < 1e-4


def test_step_refinement(ref):
    sr = B.step_refinement((150, 300, 600), x_guess=ref.points)
    assert sr["success"]
    assert sr["steps"] == [152, 300, 600]
    assert max(sr["changes"]) < 1e-4


def test_authors_code_settings_reproduce_their_run():
    """Parity mode, M = 2, t_steps = 70 (spec §12 table row 'HEAD, A_sx 42°, M 2, t_steps 70':
    1.409, 0.823 ± 0.263j, 0.199, printed to 3 decimals), with the authors' RK2 Jacobian
    integrator for the monodromy."""
    v = B.authors_validation(("M=2, t_steps=70",))["M=2, t_steps=70"]
    r = v["result"]
    assert r.success and r.steps_per_period == 69 and r.n_segments == 1
    assert v["max_diff_rk2_jacobian"] < 6e-4
    # our RK4 variational monodromy differs from the coarse RK2 one by ~1e-3 only
    assert v["max_diff"] < 3e-3


def test_authors_monodromy_converges_to_the_variational_one(ref):
    """The authors' 29-step RK2 Jacobian integrator approaches our RK4 variational monodromy
    as its grid is refined (second order: 30 → 59 points cuts the error ≥ 4×). Grids much finer
    than this can land a stage inside the 25 µs windows after the trailing-edge smoothing
    switches, where the backward-difference kinematic velocity spikes (docs/bird.md)."""
    model = B.prepared_model()
    e30 = np.abs(B.authors_monodromy(ref, model, 30) - ref.monodromy).max()
    e59 = np.abs(B.authors_monodromy(ref, model, 59) - ref.monodromy).max()
    assert e59 < e30 / 4 and e59 < 1e-4


# ------------------------------------------------------------------------------ trim cycle
def test_bird_trim_cycle(level):
    tc = B.bird_trim_cycle()
    assert tc.name == "bird" and tc.n_nodes == 160 and tc.t.shape == (161,)
    assert tc.t[-1] - tc.t[0] == pytest.approx(0.25)
    np.testing.assert_allclose(tc.x[-1], tc.x[0], atol=1e-8)
    assert set(tc.inputs) == {"A_sx", "r_sh_z"}
    assert math.degrees(tc.inputs["A_sx"]) == pytest.approx(level.A_sx_deg, abs=0.02)
    assert tc.inputs["r_sh_z"] == pytest.approx(-0.05)
    assert abs(tc.meta["mean_W_ff"]) < 1e-8
    np.testing.assert_allclose(tc.multipliers, level.multipliers, atol=1e-3)
    # the Floquet basis is periodic: P(T) = P(0)
    P = tc.floquet_basis()
    np.testing.assert_allclose(P[-1], P[0], atol=1e-8)
    # the grid is the RK4 grid of the model: one step from a node lands on the next node
    from analysis import rk4

    model = BirdModel(BirdParams().with_amplitude(math.degrees(tc.inputs["A_sx"])))
    x1 = rk4(model.f, tc.t[7], tc.x[7], tc.t[8], 1).x
    np.testing.assert_allclose(x1, tc.x[8], atol=1e-10)


def test_bird_trim_cycle_rejects_bad_grid():
    with pytest.raises(ValueError, match="multiple of 4"):
        B.bird_trim_cycle(n_steps=150)
