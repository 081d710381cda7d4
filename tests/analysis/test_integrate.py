import numpy as np
import pytest

from analysis import fd_param_sensitivity, fd_stm, rk4, rk4_variational
from tests.analysis.systems import duffing, duffing_jac, vdp, vdp_jac

P_DUFF = (0.3, 1.0, 0.5, 0.8, 1.2)


def test_rk4_exact_on_cubic_polynomial_in_time():
    # RK4 integrates x' = t^3 exactly (quadrature of a cubic is Simpson-exact).
    f = lambda t, x, p: np.broadcast_to(np.asarray(t, float)[..., None] ** 3, x.shape)
    x = rk4(f, 0.0, np.zeros(1), 2.0, 3).x
    assert x[0] == pytest.approx(2.0**4 / 4, rel=1e-14)


def test_rk4_fourth_order_on_exponential():
    f = lambda t, x, p: -x
    errs = [abs(rk4(f, 0.0, np.ones(1), 1.0, n).x[0] - np.exp(-1.0)) for n in (10, 20, 40)]
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - 4.0) < 0.15)


def test_batched_equals_loop_with_per_member_times():
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(5, 2))
    t0 = rng.uniform(0, 3, size=5)
    batched = rk4(duffing, t0, x0, t0 + 0.7, 50, P_DUFF).x
    loop = np.array([rk4(duffing, t0[i], x0[i], t0[i] + 0.7, 50, P_DUFF).x for i in range(5)])
    np.testing.assert_allclose(batched, loop, rtol=0, atol=1e-14)


def test_trajectory_nodes():
    fl = rk4(duffing, 0.5, np.array([1.0, 0.0]), 1.5, 10, P_DUFF, trajectory=True)
    assert fl.xs.shape == (11, 2) and fl.t.shape == (11,)
    np.testing.assert_allclose(fl.t[[0, -1]], [0.5, 1.5])
    np.testing.assert_array_equal(fl.xs[-1], fl.x)


def test_variational_equals_finite_differences():
    x0 = np.array([[1.0, -0.5], [0.3, 0.8]])
    v = rk4_variational(vdp, vdp_jac, 0.0, x0, 4.0, 400, (1.5, 0.7, 1.1))
    d = fd_stm(vdp, 0.0, x0, 4.0, 400, (1.5, 0.7, 1.1))
    np.testing.assert_allclose(v.x, d.x, atol=1e-14)
    rel = np.abs(v.stm - d.stm).max() / np.abs(v.stm).max()
    assert rel < 1e-7


def test_liouville_identity_duffing_exact_trace():
    # tr ∂f/∂x = −d for the Duffing oscillator: det Φ(t) = exp(−d t) exactly.
    d = P_DUFF[0]
    errs = []
    for n in (100, 200, 400):
        v = rk4_variational(duffing, duffing_jac, 0.0, np.array([2.0, 0.0]), 5.0, n, P_DUFF)
        assert v.trace_integral == pytest.approx(-d * 5.0, rel=1e-13)
        errs.append(abs(np.linalg.det(v.stm) - np.exp(-d * 5.0)))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 1e-8 and np.all(rates > 3.5), (errs, rates)  # 4th-order convergence


def test_liouville_identity_van_der_pol():
    v = rk4_variational(vdp, vdp_jac, 0.0, np.array([1.5, 0.2]), 6.0, 2000, (1.0, 0.5, 1.3))
    assert np.linalg.det(v.stm) == pytest.approx(np.exp(v.trace_integral), rel=1e-9)


def test_parameter_sensitivity_routes_agree():
    # ∂f/∂g = (0, cos wt) for the Duffing forcing amplitude.
    x0 = np.array([0.5, 0.1])
    dfdp = lambda t, x, p: np.stack(
        [np.zeros(x.shape[:-1]), np.broadcast_to(np.cos(p[4] * t), x.shape[:-1])], -1
    )[..., None]
    v = rk4_variational(duffing, duffing_jac, 0.0, x0, 3.0, 300, P_DUFF, dfdp=dfdp)
    mk = lambda th: (0.3, 1.0, 0.5, th[0], 1.2)
    d = fd_param_sensitivity(duffing, 0.0, x0, 3.0, 300, [0.8], mk)
    np.testing.assert_allclose(v.dxdp, d.dxdp, rtol=1e-7, atol=1e-10)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(x0=np.array([np.nan, 0.0])), "finite"),
        (dict(x0=np.float64(1.0)), "shape"),
        (dict(n_steps=0), "n_steps"),
        (dict(n_steps=2.5), "n_steps"),
    ],
)
def test_bad_input(kwargs, match):
    args = dict(f=duffing, t0=0.0, x0=np.array([1.0, 0.0]), t1=1.0, n_steps=10, p=P_DUFF)
    args.update(kwargs)
    with pytest.raises((ValueError, TypeError), match=match):
        rk4(**args)


def test_wrong_vector_field_shape():
    with pytest.raises(ValueError, match="vector field returned shape"):
        rk4(lambda t, x, p: x[..., :1], 0.0, np.ones(2), 1.0, 2)
