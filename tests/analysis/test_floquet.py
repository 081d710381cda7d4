import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import brentq
from scipy.special import mathieu_a, mathieu_b

from analysis import floquet, monodromy, shoot, transport
from tests.analysis.systems import mathieu, mathieu_jac


def test_constant_coefficient_multipliers():
    A = np.array([[0.1, 1.0, 0.0], [-2.0, -0.3, 0.5], [0.0, 0.2, -1.0]])
    T = 1.7
    f = lambda t, x, p: x @ A.T + np.cos(2 * np.pi * t / T)  # forcing does not change Φ
    fj = lambda t, x, p: np.broadcast_to(A, x.shape + (3,))
    expected = np.exp(np.linalg.eigvals(A) * T)
    for dfdx in (fj, None):
        fr = monodromy(f, T, np.zeros(3), n_steps=400, dfdx=dfdx)
        np.testing.assert_allclose(np.sort_complex(fr.multipliers), np.sort_complex(expected), rtol=1e-8)
        np.testing.assert_allclose(fr.monodromy, scipy.linalg.expm(A * T), atol=1e-8)


def test_commuting_periodic_linear_system():
    # A(t) = (1 + 0.6 cos ωt) B commutes with itself: Φ(T) = exp(B T).
    B = np.array([[-0.2, 1.0], [-1.0, -0.2]])
    T = 2.0
    c = lambda t: 1 + 0.6 * np.cos(2 * np.pi * t / T)
    f = lambda t, x, p: np.asarray(c(t))[..., None] * (x @ B.T)
    fj = lambda t, x, p: np.asarray(c(t))[..., None, None] * np.broadcast_to(B, x.shape + (2,))
    fr = monodromy(f, T, np.zeros(2), n_steps=400, dfdx=fj)
    np.testing.assert_allclose(fr.monodromy, scipy.linalg.expm(B * T), atol=1e-9)
    expo = np.sort_complex(fr.exponents)
    np.testing.assert_allclose(expo, np.sort_complex(np.linalg.eigvals(B)), atol=1e-9)
    assert fr.liouville_error < 1e-9


def _mathieu_trace(delta, eps, n=600):
    return np.trace(monodromy(mathieu, 2 * np.pi, np.zeros(2), (delta, eps), n_steps=n, dfdx=mathieu_jac).monodromy)


@pytest.mark.parametrize("eps", [0.2, 0.5])
def test_mathieu_first_tongue_boundaries(eps):
    # x'' + (δ + ε cos t) x = 0 ↔ Mathieu y'' + (a − 2q cos 2z) y = 0 with δ = a/4, q = 2ε.
    # The first tongue (multipliers −1) lies between b_1(q)/4 and a_1(q)/4.
    q = 2 * eps
    lo, hi = mathieu_b(1, q) / 4, mathieu_a(1, q) / 4
    g = lambda d: abs(_mathieu_trace(d, eps)) - 2.0
    inside, below, above = 0.5 * (lo + hi), lo - 0.05, hi + 0.05
    assert g(inside) > 0 and g(below) < 0 and g(above) < 0  # unstable inside, stable outside
    d_lo = brentq(g, below, inside, xtol=1e-12)
    d_hi = brentq(g, inside, above, xtol=1e-12)
    assert d_lo == pytest.approx(lo, abs=1e-6)
    assert d_hi == pytest.approx(hi, abs=1e-6)
    # Hamiltonian: multipliers come in pairs μ, 1/μ
    fr = monodromy(mathieu, 2 * np.pi, np.zeros(2), (inside, eps), n_steps=600, dfdx=mathieu_jac)
    assert np.prod(fr.multipliers).real == pytest.approx(1.0, abs=1e-9)
    assert fr.multipliers[0].real < -1.0 and fr.n_unstable == 1


def test_multipliers_converge_at_fourth_order():
    ref = monodromy(mathieu, 2 * np.pi, np.zeros(2), (0.4, 0.3), n_steps=6400, dfdx=mathieu_jac).multipliers
    errs = []
    for n in (50, 100, 200):
        mu = monodromy(mathieu, 2 * np.pi, np.zeros(2), (0.4, 0.3), n_steps=n, dfdx=mathieu_jac).multipliers
        errs.append(np.max(np.abs(np.sort_complex(mu) - np.sort_complex(ref))))
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((rates > 3.7) & (rates < 4.3)), rates


def test_exponents_principal_branch_and_doubling_time():
    T = 0.5
    fr = floquet(np.diag([2.0, -0.5, 0.25]), T)
    np.testing.assert_allclose(fr.multipliers, [2.0, -0.5, 0.25])
    assert fr.exponents[0] == pytest.approx(np.log(2.0) / T)
    assert fr.exponents[1] == pytest.approx((np.log(0.5) + 1j * np.pi) / T)
    assert fr.doubling_times[0] == pytest.approx(T)
    assert np.isinf(fr.doubling_times[1:]).all() and not fr.stable and fr.n_unstable == 1


def test_transport_gives_floquet_vectors_along_orbit():
    # transported eigenvector after one period is the eigenvector again (up to scale)
    B = np.array([[0.3, 1.0], [-1.0, -0.6]])
    T = 1.0
    f = lambda t, x, p: (1 + 0.5 * np.sin(2 * np.pi * t))[..., None] * (x @ B.T)
    fj = lambda t, x, p: (1 + 0.5 * np.sin(2 * np.pi * np.asarray(t)))[..., None, None] * np.broadcast_to(B, x.shape + (2,))
    res = shoot(f, T, np.array([0.1, 0.1]), n_segments=2, n_steps=200, dfdx=fj, tol=1e-12)
    assert res.success
    v = transport(res.stm, res.floquet.eigenvectors)
    for k in range(2):
        a, b = v[0, :, k], v[-1, :, k]
        assert abs(abs(np.vdot(a, b)) - 1.0) < 1e-10


@pytest.mark.parametrize("bad, match", [(np.ones((2, 3)), "square"), (np.full((2, 2), np.nan), "finite")])
def test_floquet_bad_monodromy(bad, match):
    with pytest.raises(ValueError, match=match):
        floquet(bad, 1.0)


@pytest.mark.parametrize("T", [0.0, -1.0, np.inf])
def test_nonpositive_period(T):
    with pytest.raises(ValueError, match="T must be"):
        floquet(np.eye(2), T)


@pytest.mark.parametrize("P", [np.diag([2.0, 0.0]), np.array([[0.0, 1.0], [0.0, 0.0]]),
                               np.array([[0.5, -1.0], [1.0, 0.5]]) @ np.diag([1.0, 0.0])])
def test_singular_monodromy_is_marked_not_nan(P):
    # a zero multiplier has exponent −∞ (not −∞+nan·j), and the Liouville check says why it is absent
    fr = floquet(P, 0.5, trace_integral=-np.inf)
    zero = fr.multipliers == 0
    assert zero.any() and fr.singular and "singular" in fr.message
    assert not np.isnan(fr.exponents.real).any() and not np.isnan(fr.exponents.imag).any()
    assert np.all(fr.exponents[zero] == complex(-np.inf, 0.0))
    assert np.all(np.isfinite(fr.exponents[~zero]))
    # det Φ = 0 and exp(∫ tr) = 0: not computable, said so instead of nan
    assert fr.liouville_error is None and "Liouville" in fr.message
    # with a finite trace integral the relative error of det Φ = 0 is exactly 1
    assert floquet(P, 0.5, trace_integral=0.3).liouville_error == 1.0


def test_liouville_diagnostic_survives_underflow():
    # det Φ = 1e-600 underflows, as does exp(∫ tr A): the log form stays exact
    P = np.diag([1e-200] * 3)
    fr = floquet(P, 1.0, trace_integral=3 * np.log(1e-200))
    assert not fr.singular and fr.message == ""
    assert fr.liouville_error < 1e-12
    fr = floquet(np.eye(2), 1.0, trace_integral=np.nan)
    assert fr.liouville_error is None and "not computable" in fr.message
