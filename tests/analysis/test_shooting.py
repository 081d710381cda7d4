import numpy as np
import pytest
import scipy.sparse as sps

from analysis import FixedCondition, MeanCondition, ShootingResult, continue_orbits, rk4, shoot
from analysis._shooting.lm import levenberg_marquardt
from analysis._shooting.problem import Iterate, ShootingProblem
from analysis._shooting.result import shooting_result
from tests.analysis.systems import duffing, duffing_jac, vdp, vdp_jac

P_DUFF = (0.3, 1.0, 0.5, 0.8, 1.2)
T_DUFF = 2 * np.pi / 1.2


@pytest.mark.parametrize("n_segments", [1, 5])
@pytest.mark.parametrize("route", ["variational", "fd"])
def test_duffing_from_poor_guess(n_segments, route):
    res = shoot(
        duffing, T_DUFF, [3.0, -2.0], P_DUFF, n_segments=n_segments, n_steps=400,
        dfdx=duffing_jac if route == "variational" else None, jac=route, tol=1e-10,
    )
    assert res.success, res.message
    assert res.residual_history[0] > 1.0 and res.residual_history[-1] < 1e-10
    # independent re-integration from the returned point closes the orbit
    x1 = rk4(duffing, 0.0, res.x0, T_DUFF, 400, P_DUFF).x
    assert np.max(np.abs(x1 - res.x0)) < 1e-9
    # the returned cycle is consistent with the points and the monodromy
    assert res.x.shape == (res.steps_per_period + 1, 2)
    np.testing.assert_allclose(res.x[0], res.x[-1], atol=1e-9)
    assert np.all(np.abs(res.multipliers) < 1)  # damped forced Duffing: stable response
    np.testing.assert_allclose(np.prod(res.multipliers).real, np.exp(-P_DUFF[0] * T_DUFF), rtol=1e-6)


def test_routes_give_same_multipliers():
    a = shoot(vdp, 2 * np.pi / 1.3, [1.0, 0.0], (1.0, 2.0, 1.3), n_segments=3, n_steps=600, dfdx=vdp_jac, tol=1e-11)
    b = shoot(vdp, 2 * np.pi / 1.3, [1.0, 0.0], (1.0, 2.0, 1.3), n_segments=3, n_steps=600, jac="fd", tol=1e-11)
    assert a.success and b.success
    np.testing.assert_allclose(a.x0, b.x0, atol=1e-9)
    rel = np.max(np.abs(np.sort_complex(a.multipliers) - np.sort_complex(b.multipliers))) / np.max(np.abs(a.multipliers))
    assert rel < 1e-6
    assert a.floquet.liouville_error < 1e-6


def test_free_parameter_with_integral_condition():
    # find the forcing amplitude g for which the cycle mean of x² equals 1
    make_p = lambda th: (0.3, 1.0, 0.5, th[0], 1.2)
    cond = MeanCondition(lambda t, x: x[..., 0] ** 2, target=1.0)
    res = shoot(duffing, T_DUFF, [1.0, 0.0], n_segments=3, n_steps=300, dfdx=duffing_jac,
                theta0=[0.3], make_p=make_p, conditions=[cond], tol=1e-10)
    assert res.success, res.message
    # independent check: re-solve at the found amplitude and compute the mean by quadrature
    chk = shoot(duffing, T_DUFF, res.x0, make_p(res.theta), n_segments=1, n_steps=3000, dfdx=duffing_jac, tol=1e-12)
    fl = rk4(duffing, 0.0, chk.x0, T_DUFF, 3000, make_p(res.theta), trajectory=True)
    assert np.mean(fl.xs[:-1, 0] ** 2) == pytest.approx(1.0, abs=1e-7)


def test_fixed_component_and_mean_component_conditions():
    # two free parameters (amplitude and a constant bias force) fixed by x(0) = 0.5 and <x'> = 0,
    # <x> = 0.2: three conditions, two unknown parameters -> least squares that is consistent.
    def f(t, x, p):
        g, bias = p
        return duffing(t, x, (0.3, 1.0, 0.5, g, 1.2)) + np.stack([np.zeros_like(x[..., 0]), np.full_like(x[..., 0], bias)], -1)
    make_p = lambda th: (th[0], th[1])
    res = shoot(f, T_DUFF, [0.5, 0.0], n_segments=2, n_steps=400, theta0=[0.5, 0.0], make_p=make_p,
                conditions=[FixedCondition(0, 0.5), MeanCondition(0, 0.2)], tol=1e-10)
    assert res.success, res.message
    assert res.x0[0] == pytest.approx(0.5, abs=1e-10)
    np.testing.assert_allclose(res.condition_values, [0.5, 0.2], atol=1e-10)


def test_nonconvergence_is_reported_not_raised():
    res = shoot(duffing, T_DUFF, [3.0, -2.0], P_DUFF, n_segments=1, n_steps=400, dfdx=duffing_jac, max_iter=1, tol=1e-14)
    assert not res.success and "iteration limit" in res.message
    # a system with no periodic orbit: x' = 1
    res = shoot(lambda t, x, p: np.ones_like(x), 1.0, [0.0], n_segments=2, n_steps=10, max_iter=20)
    assert not res.success and res.status in (1, 2)


@pytest.mark.parametrize(
    "kw, exc, match",
    [
        (dict(T=0.0), ValueError, "T must be"),
        (dict(T=-1.0), ValueError, "T must be"),
        (dict(n_segments=0), ValueError, "n_segments"),
        (dict(x_guess=[np.nan, 0.0]), ValueError, "x_guess"),
        (dict(x_guess=np.zeros((3, 2)), n_segments=2), ValueError, "x_guess"),
        (dict(jac="variational", dfdx=None), ValueError, "dfdx"),
        (dict(theta0=[1.0], make_p=lambda th: P_DUFF), ValueError, "condition"),
        (dict(conditions=[object()]), TypeError, "conditions"),
        (dict(tol=0.0), ValueError, "tol"),
    ],
)
def test_bad_input(kw, exc, match):
    args = dict(f=duffing, T=T_DUFF, x_guess=[1.0, 0.0], p=P_DUFF, n_segments=2, n_steps=50)
    args.update(kw)
    with pytest.raises(exc, match=match):
        shoot(**args)


@pytest.mark.slow
def test_continuation_follows_branch_and_stops_at_fold():
    # Hardening Duffing response: continuing the large-amplitude branch upward in frequency
    # ends at the fold (jump-down); continuation must stop there with a clear message.
    def mk(w):
        return (0.1, 1.0, 0.3, 0.5, w)

    def f(t, x, p):  # time scaled by the forcing period so that T = 1 for every w
        w = p[4]
        s = 2 * np.pi / w
        return s * duffing(s * t, x, p)

    def fj(t, x, p):
        s = 2 * np.pi / p[4]
        return s * duffing_jac(s * t, x, p)

    ws = np.linspace(1.3, 2.6, 14)
    start = shoot(f, 1.0, [2.0, 0.0], mk(ws[0]), n_segments=2, n_steps=300, dfdx=fj, tol=1e-10)
    assert start.success
    res = continue_orbits(f, 1.0, start.points, ws, mk, n_segments=2, n_steps=300, dfdx=fj, tol=1e-10, max_iter=15, max_halvings=6)
    assert not res.success and "branch lost" in res.message
    assert 1.5 < res.s[-1] < 2.6
    amp = [np.max(np.abs(s.x[:, 0])) for s in res.solutions]
    assert amp[-1] > amp[0] + 0.8  # the upper (resonant) branch grows with w towards the fold
    lead = res.multipliers[:, 0]
    assert abs(lead[0]) < 0.85 and lead[-1].real > 0.9 and lead[-1].imag == 0  # real μ → +1 at the fold


def test_continuation_full_range():
    mk = lambda g: (0.3, 1.0, 0.5, g, 1.2)
    res = continue_orbits(duffing, T_DUFF, [0.5, 0.0], np.linspace(0.2, 1.0, 5), mk, n_segments=2, n_steps=300, dfdx=duffing_jac)
    assert res.success and len(res.solutions) == 5 and res.multipliers.shape == (5, 2)


def test_batched_theta_matches_separate_parameter_columns():
    make_p = lambda th: (0.3, 1.0, 0.5, th[..., 0], 1.2)  # broadcasts against the batch
    cond = MeanCondition(lambda t, x: x[..., 0] ** 2, target=1.0)
    kw = dict(n_segments=3, n_steps=300, jac="fd", theta0=[0.3], make_p=make_p, conditions=[cond], tol=1e-10)
    a = shoot(duffing, T_DUFF, [1.0, 0.0], **kw)
    b = shoot(duffing, T_DUFF, [1.0, 0.0], batched_theta=True, **kw)
    assert a.success and b.success
    np.testing.assert_allclose(b.theta, a.theta, rtol=1e-9)
    np.testing.assert_allclose(b.x0, a.x0, atol=1e-9)
    assert b.nit == a.nit


# --- solvers never raise on non-convergence, and scale with n_segments ----------------------------

def _blow_up(t, x, p):  # ẋ = x³ leaves every bound in finite time (x0 = 2: at t = 1/8)
    return x ** 3


@pytest.mark.parametrize("guess", [[2.0], [[2.0], [3.0]]], ids=["(n,) guess", "(S, n) guess"])
def test_non_finite_field_is_reported_not_raised(guess):
    # the blow-up is met while filling the nodes from an (n,) guess: reported, not raised
    res = shoot(_blow_up, 1.0, guess, n_segments=2, n_steps=20)
    assert not res.success and res.status == 3 and "non-finite" in res.message


@pytest.mark.parametrize("free", [False, True])
def test_sparse_step_matches_dense_step(free):
    kw = dict(n_segments=20, n_steps=400, tol=1e-10)
    if free:  # free amplitude and bias with a fixed component and a mean: dense rows and columns in J
        def f(t, x, p):
            bias = np.stack([np.zeros_like(x[..., 0]), np.full_like(x[..., 0], p[1])], -1)
            return duffing(t, x, (0.3, 1.0, 0.5, p[0], 1.2)) + bias
        kw.update(theta0=[0.5, 0.0], make_p=lambda th: (th[0], th[1]),
                  conditions=[FixedCondition(0, 0.5, node=3), MeanCondition(lambda t, x: x[..., 0] ** 2, target=0.4)])
        args = (f, T_DUFF, [0.5, 0.0])
    else:
        args = (duffing, T_DUFF, [3.0, -2.0], P_DUFF)
    a = shoot(*args, linear_solver="dense", **kw)
    b = shoot(*args, linear_solver="sparse", **kw)
    assert a.linear_solver == "dense" and b.linear_solver == "sparse"
    assert a.success and b.success and a.nit == b.nit and a.njev == b.njev
    np.testing.assert_allclose(b.residual_history[:-1], a.residual_history[:-1], rtol=1e-5)
    np.testing.assert_allclose(b.points, a.points, atol=1e-10)
    np.testing.assert_allclose(b.multipliers, a.multipliers, atol=1e-9)
    if free:
        np.testing.assert_allclose(b.theta, a.theta, rtol=1e-10)


def test_many_segments_use_the_sparse_step():
    # a dense step is O(S³) (≈ 26 s here, minutes for a 6-state field), a sparse one ≈ 0.1 s.
    # No wall-clock assert: the solver choice is checked.
    res = shoot(duffing, T_DUFF, [3.0, -2.0], P_DUFF, n_segments=1000, n_steps=1000, tol=1e-10)
    assert res.linear_solver == "sparse" and res.success, res.message
    ref = shoot(duffing, T_DUFF, res.x0, P_DUFF, n_segments=1, n_steps=1000, tol=1e-12)
    np.testing.assert_allclose(res.x0, ref.x0, atol=1e-9)
    with pytest.raises(ValueError, match="linear_solver"):
        shoot(duffing, T_DUFF, [3.0, -2.0], P_DUFF, linear_solver="qr")


def test_continuation_without_orbit_at_first_value_returns_message():
    # no orbit at the first value: a message, not an exception from the shooting start-up
    res = continue_orbits(_blow_up, 1.0, [2.0], [1.0, 2.0], lambda s: None, n_segments=2, n_steps=20)
    assert not res.success and "first value" in res.message and len(res.solutions) == 0 and res.s.size == 0


@pytest.mark.parametrize("bad", [2000, -1, 2.5, True])
def test_continuation_max_halvings_validated(bad):
    # 2000 halvings would overflow the step size (OverflowError); -1 and 2.5 are not counts
    with pytest.raises(ValueError, match="max_halvings"):
        continue_orbits(lambda t, x, p: p - x ** 2, 1.0, [1.0], [1.0, -1.0], lambda s: s, n_segments=2,
                        n_steps=20, max_halvings=bad)


@pytest.mark.slow
def test_continuation_stops_where_orbits_cease_with_max_halvings_60():
    # ẋ = s − x²: the fixed point √s (a periodic orbit of any period) ceases at s = 0
    res = continue_orbits(lambda t, x, p: p - x ** 2, 1.0, [1.0], [1.0, -1.0], lambda s: s, n_segments=2,
                          n_steps=20, max_halvings=60)
    assert not res.success and "branch lost" in res.message and abs(res.s[-1]) < 1e-6


# --- the problem object, the solver and the result on their own ----------------------------------

def _forced_problem(S, sparse):
    """Duffing with the forcing amplitude and a bias force free, a fixed component and a cycle
    mean of x²: every kind of Jacobian block (Φ_k, −I, condition rows, parameter columns)."""
    def f(t, x, p):
        bias = np.stack([np.zeros_like(x[..., 0]), np.full_like(x[..., 0], p[1])], -1)
        return duffing(t, x, (0.3, 1.0, 0.5, p[0], 1.2)) + bias

    def fj(t, x, p):
        return duffing_jac(t, x, (0.3, 1.0, 0.5, p[0], 1.2))

    conds = (FixedCondition(0, 0.5, node=S - 1, scale=2.0),
             MeanCondition(lambda t, x: x[..., 0] ** 2, target=0.4, scale=0.5))
    return ShootingProblem(f, T_DUFF, 2, n_segments=S, n_steps=240, dfdx=fj, jac="variational",
                           theta0=[0.5, 0.1], make_p=lambda th: (th[0], th[1]), conditions=conds,
                           scale=[1.0, 2.0], theta_scale=[0.5, 0.2], sparse=sparse)


def _some_iterate(problem):
    pts, msg = problem.initial_points([0.4, 0.3])
    assert msg is None
    return Iterate(pts + 0.05 * np.arange(pts.size).reshape(pts.shape), problem.theta0.copy())


@pytest.mark.parametrize("S", [1, 3])
def test_dense_and_sparse_assemblies_hold_the_same_jacobian(S):
    dense, sparse = _forced_problem(S, False), _forced_problem(S, True)
    it = _some_iterate(dense)
    a, b = dense.evaluate(it), sparse.evaluate(it)
    assert isinstance(a.jacobian, np.ndarray) and sps.issparse(b.jacobian)
    assert a.jacobian.shape == (dense.n_residuals, dense.n_unknowns) == (2 * S + 2, 2 * S + 2)
    np.testing.assert_array_equal(a.residual, b.residual)
    np.testing.assert_array_equal(b.jacobian.toarray(), a.jacobian)  # one assembly: same entries
    if S == 1:  # the continuity block is Φ − I (the two overlapping blocks are summed)
        np.testing.assert_array_equal(a.jacobian[:2, :2], a.flow.stm[0] * [[1.0, 2.0], [0.5, 1.0]] - np.eye(2))


@pytest.mark.parametrize("S", [1, 3])
def test_jacobian_matches_finite_differences_of_the_residual(S):
    problem = _forced_problem(S, False)
    it = _some_iterate(problem)
    ev = problem.evaluate(it)
    h = 1e-6
    fd = np.empty_like(ev.jacobian)
    for j in range(problem.n_unknowns):  # central differences in the scaled unknowns z
        dz = np.zeros(problem.n_unknowns)
        dz[j] = h
        rp = problem.evaluate(problem.advance(it, dz), with_jac=False).residual
        rm = problem.evaluate(problem.advance(it, -dz), with_jac=False).residual
        fd[:, j] = (rp - rm) / (2 * h)
    np.testing.assert_allclose(ev.jacobian, fd, atol=1e-6 * np.max(np.abs(fd)))


def test_problem_solver_and_result_compose_to_shoot():
    problem = _forced_problem(3, False)
    pts, _ = problem.initial_points([0.5, 0.0])
    out = levenberg_marquardt(problem, Iterate(pts, problem.theta0.copy()), tol=1e-10, max_iter=50,
                              lam0=1e-3, nu=10.0)
    res = shooting_result(problem, out)
    ref = shoot(problem.f, T_DUFF, [0.5, 0.0], n_segments=3, n_steps=240, dfdx=problem.dfdx,
                theta0=[0.5, 0.1], make_p=problem.make_p, conditions=problem.conditions,
                scale=[1.0, 2.0], theta_scale=[0.5, 0.2], tol=1e-10)
    assert res.success and ref.success
    np.testing.assert_array_equal(res.points, ref.points)
    np.testing.assert_array_equal(res.residual_history, ref.residual_history)
    np.testing.assert_array_equal(res.multipliers, ref.multipliers)


def test_result_of_a_non_converging_problem_says_so():
    # ẋ = 1 has no periodic orbit: the iteration stops without converging, and the result says so
    problem = ShootingProblem(lambda t, x, p: np.ones_like(x), 1.0, 1, n_segments=2, n_steps=10)
    pts, _ = problem.initial_points([0.0])
    res = shooting_result(problem, levenberg_marquardt(problem, Iterate(pts, problem.theta0),
                                                       tol=1e-8, max_iter=20, lam0=1e-3, nu=10.0))
    assert isinstance(res, ShootingResult) and not res.success
    assert res.status in (1, 2) and res.message.startswith(("iteration limit", "no Levenberg"))
    assert res.residual_history[-1] > 0.1  # the continuity gap 1/S cannot close
    assert res.nit == res.lam_history.size and res.njev >= res.nit + 1
    # a guess where the field is not finite ends at once with status 3 and no cycle data
    bad = ShootingProblem(lambda t, x, p: np.log(x - 1.0), 1.0, 1, n_segments=2, n_steps=10)
    res = shooting_result(bad, levenberg_marquardt(bad, Iterate(np.zeros((2, 1)), bad.theta0),
                                                   tol=1e-8, max_iter=20, lam0=1e-3, nu=10.0))
    assert not res.success and res.status == 3 and "non-finite" in res.message
    assert "floquet" not in res and res.nit == 0
