"""Tests of analysis.averaging (coefficients, brackets, direct/pullback averaging) and
analysis.equilibria (averaged equilibrium, linearisation)."""

import math

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq
from scipy.special import i0

from analysis.averaging import (
    ad_brackets,
    direct_average,
    forcing_flow,
    lambdify_field,
    lie_bracket,
    pullback,
    pullback_average,
    truncated_voc_average,
    two_harmonic_phi,
    voc_average_two_harmonic,
    voc_coefficients,
)
from analysis.equilibria import averaged_equilibrium, linearize
from analysis.integrate import rk4_variational

RNG = np.random.default_rng(20240611)


# ------------------------------------------------------------------ coefficients


def test_voc_coefficients_symbolic():
    c = voc_coefficients(3)
    U1, U2, w = c.symbols
    assert sp.simplify(c.exprs[0] - U2 / w) == 0
    assert sp.simplify(c.exprs[1] - (U1**2 + 3 * U2**2) / (4 * w**2)) == 0
    direct = (3 * U1**2 * U2 + 5 * U2**3) / (12 * w**3)
    printed = (31 * U1**2 * U2 + 5 * U2**3) / (12 * w**3)  # Hassan & Taha eq. 24 as extracted
    assert sp.simplify(c.exprs[2] - direct) == 0
    assert sp.simplify(c.exprs[2] - printed) != 0


def test_voc_coefficients_independent_symbolic_integration():
    # Independent derivation: sympy.integrate of Φ(θ)^k over one period (θ = ωt).
    c = voc_coefficients(3)
    U1, U2, w = c.symbols
    th = sp.Symbol("th", real=True)
    phi = (U1 * sp.sin(th) + U2 * (1 - sp.cos(th))) / w
    for k in (1, 2, 3):
        mean = sp.integrate(sp.expand(phi**k), (th, 0, 2 * sp.pi)) / (2 * sp.pi)
        assert sp.simplify(mean / sp.factorial(k) - c.exprs[k - 1]) == 0


def test_voc_coefficients_numeric_quadrature_decides_3_not_31():
    c = voc_coefficients(4)
    for U1, U2, w in RNG.uniform([0.5, 0.5, 0.5], [3.0, 3.0, 5.0], size=(4, 3)):
        T = 2 * np.pi / w
        num = [
            quad(lambda t: two_harmonic_phi(t, U1, U2, w) ** k, 0, T, epsabs=1e-14, epsrel=1e-13)[0]
            / T
            / float(sp.factorial(k))
            for k in (1, 2, 3, 4)
        ]
        np.testing.assert_allclose(c(U1, U2, w), num, rtol=1e-11)
        three = (3 * U1**2 * U2 + 5 * U2**3) / (12 * w**3)
        thirty_one = (31 * U1**2 * U2 + 5 * U2**3) / (12 * w**3)
        assert abs(num[2] - three) < 1e-11 * abs(three)
        assert abs(num[2] - thirty_one) > 0.5 * abs(three)


def test_iterated_integrals_equal_powers_of_phi():
    # The paper's eq. 22 iterated integrals I_k = ∫_0^t u(s_1) I_{k-1}(s_1) ds_1 (I_0 = 1),
    # averaged over a period, equal ⟨Φ^k⟩/k!  (checked by integrating the chain as an ODE).
    U1, U2, w = 1.7, 0.6, 2.3
    T = 2 * np.pi / w

    def rhs(t, y):
        u = U1 * np.cos(w * t) + U2 * np.sin(w * t)
        I1, I2, I3 = y[:3]
        return [u, u * I1, u * I2, I1 / T, I2 / T, I3 / T]

    sol = solve_ivp(rhs, (0, T), np.zeros(6), method="DOP853", rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sol.y[3:, -1], voc_coefficients(3)(U1, U2, w), rtol=1e-9)


def test_voc_coefficients_batched_and_phi():
    c = voc_coefficients(2)
    U1 = np.array([1.0, 2.0, 3.0])
    out = c(U1, 0.5, 2.0)
    assert out.shape == (2, 3)
    np.testing.assert_allclose(out[0], 0.25)
    np.testing.assert_allclose(out[1], (U1**2 + 0.75) / 16)
    t = np.linspace(0, 3, 7)
    np.testing.assert_allclose(two_harmonic_phi(0.0, 1.0, 2.0, 3.0), 0.0)
    # dΦ/dt = u
    h = 1e-6
    phi = lambda tt: two_harmonic_phi(tt, 1.3, -0.7, 2.0)  # noqa: E731
    dphi = (phi(t + h) - phi(t - h)) / (2 * h)
    np.testing.assert_allclose(dphi, 1.3 * np.cos(2 * t) - 0.7 * np.sin(2 * t), atol=1e-8)


# ------------------------------------------------------------------ brackets


def test_lie_bracket_linear_fields():
    xs = sp.symbols("x0:3")
    X = sp.Matrix(xs)
    A = sp.Matrix(RNG.integers(-3, 4, size=(3, 3)))
    B = sp.Matrix(RNG.integers(-3, 4, size=(3, 3)))
    br = lie_bracket(B * X, A * X, xs)  # [Bx, Ax] = (AB - BA) x with [g, f] = f' g - g' f
    assert sp.simplify(br - (A * B - B * A) * X) == sp.zeros(3, 1)
    # antisymmetry
    assert sp.simplify(br + lie_bracket(A * X, B * X, xs)) == sp.zeros(3, 1)


def test_bracket_convention_is_pullback_derivative():
    # d/ds (Dφ^Y_s)^-1 Z(φ^Y_s) at s = 0 equals [Y, Z] and its k-th derivative ad_Y^k Z.
    x1, x2 = sp.symbols("x1 x2")
    Ze = [x2 - x1**3 / 3, -x1 + sp.Rational(1, 2) * x1 * x2]
    Ye = [x2, -sp.sin(x1)]
    br = ad_brackets(Ze, Ye, [x1, x2], 6)
    assert sp.simplify(br.exprs[1] - lie_bracket(Ye, Ze, [x1, x2])) == sp.zeros(2, 1)
    x = RNG.normal(scale=0.7, size=(5, 2))
    h = 1e-3
    F = pullback(br.Z, br.Y, br.dYdx, x, np.array([h, -h]), max_ds=1e-4)
    np.testing.assert_allclose((F[0] - F[1]) / (2 * h), br[1](x), rtol=1e-5, atol=1e-6)
    # Taylor series in s reproduces the exact pullback up to O(s^7)
    for s in (0.05, -0.08):
        Fs = pullback(br.Z, br.Y, br.dYdx, x, np.array([s]), max_ds=1e-3)[0]
        series = sum(s**k / math.factorial(k) * br[k](x) for k in range(7))
        np.testing.assert_allclose(Fs, series, atol=5e-11)


def test_lambdify_field_batched_params_and_jacobian():
    x, y, a = sp.symbols("x y a")
    g, dg = lambdify_field([a * x * y, sp.Integer(2)], [x, y], [a], jacobian=True)
    pts = RNG.normal(size=(4, 3, 2))
    out = g(pts, {"a": 3.0})
    assert out.shape == (4, 3, 2)
    np.testing.assert_allclose(out[..., 0], 3 * pts[..., 0] * pts[..., 1])
    np.testing.assert_allclose(out[..., 1], 2.0)
    J = dg(pts, [3.0])
    assert J.shape == (4, 3, 2, 2)
    np.testing.assert_allclose(J[..., 0, 0], 3 * pts[..., 1])
    np.testing.assert_allclose(J[..., 0, 1], 3 * pts[..., 0])
    np.testing.assert_allclose(J[..., 1, :], 0.0)

    class P:
        a = 3.0

    np.testing.assert_allclose(g(pts, P()), out)
    with pytest.raises(ValueError, match="p"):
        g(pts)
    with pytest.raises(ValueError, match="x"):
        g(np.zeros((3, 3)), [1.0])


# ------------------------------------------------------------------ direct average


def test_direct_average_analytic():
    w = 3.0
    T = 2 * np.pi / w

    def f(t, x, p):
        t = np.asarray(t)[..., None]  # t broadcasts against x.shape[:-1]
        return x * np.cos(w * t) ** 2 + np.sin(w * t) * x**2 + np.exp(np.cos(w * t)) * p

    x = RNG.normal(size=(6, 3))
    got = direct_average(f, T, x, p=0.5, n_samples=32)
    np.testing.assert_allclose(got, x / 2 + 0.5 * i0(1.0), rtol=1e-14, atol=1e-14)


# ------------------------------------------------------------------ Kapitsa pendulum

G, L = 9.81, 1.0


def _kapitsa(damping=0.0):
    th, w, g, l, c = sp.symbols("theta w g l c")
    Z = [w, -g / l * sp.sin(th) - c * w]
    Y = [0, -sp.sin(th) / l]
    return ad_brackets(Z, Y, [th, w], 3, params=[g, l, c]), {"g": G, "l": L, "c": damping}


def _kapitsa_fbar_exact(x, a2w2):
    th, w = x[..., 0], x[..., 1]
    return np.stack([w, -G / L * np.sin(th) - a2w2 / (2 * L**2) * np.sin(th) * np.cos(th)], -1)


def test_kapitsa_series_terminates_and_equals_exact_pullback():
    br, p = _kapitsa()
    # Y's flow is a shear (θ fixed, θ̇ += -s sinθ / l): the pullback is quadratic in s.
    assert sp.simplify(br.exprs[3]) == sp.zeros(2, 1)
    x = np.column_stack([RNG.uniform(-np.pi, np.pi, 20), RNG.normal(size=20)])
    omega = 40.0
    coeffs = voc_coefficients(3)
    for U1, U2 in ((2.0 * omega**2 * 0.05, 0.0), (300.0, 120.0)):
        exact = voc_average_two_harmonic(br.Z, br.Y, br.dYdx, x, U1, U2, omega, p, n_samples=64)
        trunc = truncated_voc_average(br, coeffs(U1, U2, omega))(x, p)
        np.testing.assert_allclose(exact, trunc, rtol=1e-10, atol=1e-12)
        if U2 == 0.0:
            a = U1 / omega**2
            np.testing.assert_allclose(
                exact, _kapitsa_fbar_exact(x, (a * omega) ** 2), rtol=1e-10, atol=1e-12
            )


@pytest.mark.parametrize("factor, stable", [(0.9, False), (1.1, True), (2.0, True)])
def test_kapitsa_inverted_stability_boundary(factor, stable):
    br, p = _kapitsa(damping=0.2)
    omega = 50.0
    a2w2 = factor * 2 * G * L
    U1 = np.sqrt(a2w2) * omega  # u = a ω² cos ωt

    def fbar(x, u):
        return voc_average_two_harmonic(br.Z, br.Y, br.dYdx, x, u[..., 0], 0.0, omega, p, 64)

    A, B = linearize(fbar, np.array([np.pi, 0.0]), np.array([U1]))
    # analytic: δ̈ = (g/l - a²ω²/(2l²)) δ - c δ̇ ;  ∂/∂U1 of the θ̈-row is -U1 sinθ cosθ/(ω² l²) = 0
    np.testing.assert_allclose(A, [[0, 1], [G / L - a2w2 / (2 * L**2), -0.2]], atol=1e-7)
    np.testing.assert_allclose(B, 0.0, atol=1e-7)
    ev = np.linalg.eigvals(A)
    assert (np.max(ev.real) < 0) == stable
    # B off the equilibrium, against the analytic derivative
    x1 = np.array([2.0, 0.3])
    _, B1 = linearize(fbar, x1, np.array([U1]))
    np.testing.assert_allclose(
        B1[1, 0], -U1 * np.sin(2.0) * np.cos(2.0) / (omega**2 * L**2), rtol=1e-6
    )


def test_kapitsa_floquet_converges_to_averaged_exponents():
    br, p = _kapitsa()
    a2w2 = 4 * G * L  # twice the stability threshold
    x_eq = np.array([np.pi, 0.0])
    errs = []
    for omega in (50.0, 100.0, 200.0, 400.0):
        U1 = np.sqrt(a2w2) * omega

        def fbar(x, u):
            return voc_average_two_harmonic(br.Z, br.Y, br.dYdx, x, U1, 0.0, omega, p, 64)

        A, _ = linearize(fbar, x_eq, None)
        lam_avg = np.sort_complex(np.linalg.eigvals(A).astype(complex))

        def f(t, x, _p):
            u = U1 * np.cos(omega * t)
            return br.Z(x, p) + br.Y(x, p) * np.asarray(u)[..., None]

        def dfdx(t, x, _p):
            u = U1 * np.cos(omega * t)
            J = np.zeros(x.shape + (2,))
            J[..., 0, 1] = 1.0
            J[..., 1, 0] = -(G + u) * np.cos(x[..., 0]) / L
            return J

        T = 2 * np.pi / omega
        fl = rk4_variational(f, dfdx, 0.0, x_eq, T, 400)
        lam_fl = np.sort_complex(np.log(np.linalg.eigvals(fl.stm).astype(complex)) / T)
        errs.append(np.max(np.abs(lam_fl - lam_avg)))
    errs = np.array(errs)
    print("\nKapitsa: max exponent error at omega = 50, 100, 200, 400:", np.array2string(errs, formatter={"float_kind": "{:.2e}".format}))
    assert np.all(np.diff(errs) < 0)
    ratios = errs[:-1] / errs[1:]
    # averaging error of the exponents is O(ω⁻²) at fixed a²ω²: ratio ≈ 4 per doubling
    assert np.all((ratios > 3.5) & (ratios < 4.6)), ratios
    assert errs[-1] < 1e-3


# ------------------------------------------------------------------ exact pullback, nonlinear flow


def _brute_force_pullback_average(Zf, Yf, dYf, x, s):
    """Independent reference: DOP853 for the Y-flow at every sample, then mean of J⁻¹ Z."""
    n = x.size

    def rhs(_s, y):
        v, J = y[:n], y[n:].reshape(n, n)
        return np.concatenate([Yf(v), (dYf(v) @ J).ravel()])

    y0 = np.concatenate([x, np.eye(n).ravel()])
    vals = []
    for sj in s:
        if sj == 0:
            y = y0
        else:
            y = solve_ivp(rhs, (0, sj), y0, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
        v, J = y[:n], y[n:].reshape(n, n)
        vals.append(np.linalg.solve(J, Zf(v)))
    return np.mean(vals, axis=0)


def test_pullback_average_nonlinear_flow_matches_brute_force():
    x1, x2 = sp.symbols("x1 x2")
    Ze = [x2 - x1**3 / 3, -x1 + sp.Rational(1, 2) * x1 * x2]
    Ye = [x2, -sp.sin(x1)]  # pendulum flow: nonlinear, no closed form used
    br = ad_brackets(Ze, Ye, [x1, x2], 1)
    U1, U2, omega, N = 1.3, 0.4, 1.0, 48
    t = 2 * np.pi / omega * np.arange(N) / N
    s = two_harmonic_phi(t, U1, U2, omega)
    x = RNG.normal(scale=0.8, size=(3, 2))
    got = pullback_average(br.Z, br.Y, br.dYdx, x, s, max_ds=2e-3)
    got2 = voc_average_two_harmonic(br.Z, br.Y, br.dYdx, x, U1, U2, omega, n_samples=N, max_ds=2e-3)
    np.testing.assert_allclose(got2, got, rtol=0, atol=1e-14)
    for i in range(x.shape[0]):
        ref = _brute_force_pullback_average(
            lambda v: br.Z(v), lambda v: br.Y(v), lambda v: br.dYdx(v), x[i], s
        )
        np.testing.assert_allclose(got[i], ref, rtol=0, atol=1e-8)
    # the averaged field is not just Z: the Y-flow matters
    assert np.max(np.abs(got - br.Z(x))) > 0.1


def test_forcing_flow_per_member_samples_and_jacobian():
    x1, x2 = sp.symbols("x1 x2")
    Ye = [x2, -sp.sin(x1)]
    Y, dY = lambdify_field(Ye, [x1, x2], jacobian=True)
    x = RNG.normal(scale=0.5, size=(4, 2))
    s = RNG.uniform(-1.5, 1.5, size=(7, 4))
    s[2, 1] = 0.0
    phi, J = forcing_flow(Y, dY, x, s, max_ds=5e-3)
    assert phi.shape == (7, 4, 2) and J.shape == (7, 4, 2, 2)
    np.testing.assert_allclose(phi[2, 1], x[1])
    np.testing.assert_allclose(J[2, 1], np.eye(2))
    for b in range(4):  # same as one member at a time
        ph_b, J_b = forcing_flow(Y, dY, x[b], s[:, b], max_ds=5e-3)
        np.testing.assert_allclose(phi[:, b], ph_b, atol=1e-12)
        np.testing.assert_allclose(J[:, b], J_b, atol=1e-12)
    # Liouville: Y is divergence-free, so det Dφ = 1; and the flow conserves the pendulum energy
    np.testing.assert_allclose(np.linalg.det(J), 1.0, atol=1e-9)
    energy = lambda v: 0.5 * v[..., 1] ** 2 - np.cos(v[..., 0])  # noqa: E731
    np.testing.assert_allclose(energy(phi), np.broadcast_to(energy(x), (7, 4)), atol=1e-9)


def test_voc_average_batched_inputs_match_scalar_calls():
    br, p = _kapitsa()
    x = np.column_stack([RNG.uniform(-3, 3, 3), RNG.normal(size=3)])
    U1 = np.array([100.0, 200.0, 300.0])
    U2 = np.array([0.0, 50.0, -80.0])
    batched = voc_average_two_harmonic(br.Z, br.Y, br.dYdx, x, U1, U2, 30.0, p, 32)
    for i in range(3):
        single = voc_average_two_harmonic(br.Z, br.Y, br.dYdx, x[i], U1[i], U2[i], 30.0, p, 32)
        np.testing.assert_allclose(batched[i], single, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ equilibrium and linearisation

K_STIFF, D_W, C_Q = 2.0, 0.7, 0.4


def _hover_fbar(x, u):
    """Analytic averaged 'hover' field; z (index 0) is ignorable. x = (z, θ, w, q), u = (U, δ)."""
    th, w, q = x[..., 1], x[..., 2], x[..., 3]
    U, d = u[..., 0], u[..., 1]
    return np.stack(
        [w, q, U**2 * np.cos(th) - G - D_W * w, -K_STIFF * th + U * d - C_Q * q], axis=-1
    )


def _hover_jac(x, u):
    th, U, d = x[..., 1], u[..., 0], u[..., 1]
    A = np.zeros(x.shape[:-1] + (4, 4))
    A[..., 0, 2] = A[..., 1, 3] = 1.0
    A[..., 2, 1] = -(U**2) * np.sin(th)
    A[..., 2, 2] = -D_W
    A[..., 3, 1] = -K_STIFF
    A[..., 3, 3] = -C_Q
    B = np.zeros(x.shape[:-1] + (4, 2))
    B[..., 2, 0] = 2 * U * np.cos(th)
    B[..., 3, 0] = d
    B[..., 3, 1] = U
    return A, B


def test_equilibrium_with_fixed_state_and_gauge():
    delta = 0.2
    res = averaged_equilibrium(
        _hover_fbar, np.array([0.0, 0.1, 0.1, 0.0]), np.array([3.0, delta]),
        fixed={0: 0.0}, free_inputs=[0],
    )
    assert res.success, res.message
    assert res.residual_norm < 1e-10
    # independent solution: θ = Uδ/k with U² cos(Uδ/k) = g
    U = brentq(lambda U: U**2 * np.cos(U * delta / K_STIFF) - G, 2.0, 4.0, xtol=1e-14)
    np.testing.assert_allclose(res.u, [U, delta], rtol=1e-10)
    np.testing.assert_allclose(res.x, [0.0, U * delta / K_STIFF, 0.0, 0.0], atol=1e-10)
    # linearise there: central differences vs analytic, single and batched, and the exact path
    A, B = linearize(_hover_fbar, res.x, res.u)
    A0, B0 = _hover_jac(res.x, res.u)
    np.testing.assert_allclose(A, A0, atol=1e-8)
    np.testing.assert_allclose(B, B0, atol=1e-8)
    xb = res.x + RNG.normal(scale=0.1, size=(3, 5, 4))
    Ab, Bb = linearize(_hover_fbar, xb, res.u)
    Ab0, Bb0 = _hover_jac(xb, np.broadcast_to(res.u, (3, 5, 2)))
    np.testing.assert_allclose(Ab, Ab0, atol=1e-8)
    np.testing.assert_allclose(Bb, Bb0, atol=1e-8)
    Ae, Be = linearize(
        _hover_fbar, res.x, res.u,
        dfdx=lambda x, u: _hover_jac(x, u)[0], dfdu=lambda x, u: _hover_jac(x, u)[1],
    )
    np.testing.assert_array_equal(Ae, A0)
    np.testing.assert_array_equal(Be, B0)
    Am, Bm = linearize(_hover_fbar, res.x, res.u, dfdx=lambda x, u: _hover_jac(x, u)[0])
    np.testing.assert_array_equal(Am, A0)
    np.testing.assert_allclose(Bm, B0, atol=1e-8)
    A1, B1 = linearize(lambda x, u: _hover_fbar(x, np.broadcast_to(res.u, x.shape[:-1] + (2,))),
                       res.x, None, dfdx=lambda x, u: _hover_jac(x, res.u)[0])
    np.testing.assert_array_equal(A1, A0)
    assert B1.shape == (4, 0)


def test_equilibrium_never_raises_on_failure():
    def no_root(x, u):
        return np.stack([x[..., 0] ** 2 + 1.0 + 0 * u[..., 0], x[..., 1] - u[..., 0]], axis=-1)

    res = averaged_equilibrium(no_root, np.array([0.5, 0.0]), np.array([0.0]))
    assert not res.success and "residual" in res.message
    assert np.isfinite(res.residual_norm)
    res = averaged_equilibrium(_hover_fbar, np.array([0.0, 0.1, 0.1, 0.0]), np.array([3.0, 0.2]),
                               fixed={0: 0.0}, free_inputs=[0], max_nfev=1)
    assert not res.success
    res = averaged_equilibrium(lambda x, u: np.full(x.shape, np.nan), np.zeros(2), None)
    assert not res.success and "finite" in res.message


# ------------------------------------------------------------------ bad inputs


def test_bad_inputs_raise():
    f = lambda t, x, p: x  # noqa: E731
    with pytest.raises(ValueError, match="T"):
        direct_average(f, -1.0, np.zeros(2))
    with pytest.raises(ValueError, match="n_samples"):
        direct_average(f, 1.0, np.zeros(2), n_samples=0)
    with pytest.raises(TypeError, match="f"):
        direct_average(None, 1.0, np.zeros(2))
    with pytest.raises(ValueError, match="order"):
        voc_coefficients(0)
    with pytest.raises(ValueError, match="omega"):
        voc_coefficients(2)(1.0, 1.0, 0.0)
    x, y = sp.symbols("x y")
    with pytest.raises(ValueError, match="Y_expr"):
        ad_brackets([x, y], [x], [x, y], 2)
    with pytest.raises(TypeError, match="x_syms"):
        ad_brackets([x, y], [x, y], ["x", "y"], 2)
    with pytest.raises(ValueError, match="order"):
        ad_brackets([x, y], [x, y], [x, y], -1)
    br = ad_brackets([y, -x], [0, 1], [x, y], 2)
    with pytest.raises(ValueError, match="coeffs"):
        truncated_voc_average(br, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="max_ds"):
        pullback_average(br.Z, br.Y, br.dYdx, np.zeros(2), np.array([0.1, -0.1]), max_ds=-1.0)
    with pytest.raises(ValueError, match="s"):
        pullback_average(br.Z, br.Y, br.dYdx, np.zeros((3, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="eps"):
        linearize(_hover_fbar, np.zeros(4), np.ones(2), eps=np.ones(3))
    with pytest.raises(ValueError, match="overlap"):
        averaged_equilibrium(_hover_fbar, np.zeros(4), np.ones(2), free_states=[0, 1], fixed={0: 0.0})
    with pytest.raises(ValueError, match="free_inputs"):
        averaged_equilibrium(_hover_fbar, np.zeros(4), np.ones(2), free_inputs=[5])
    with pytest.raises(ValueError, match="x_guess"):
        averaged_equilibrium(_hover_fbar, np.full(4, np.nan), np.ones(2))


def test_old_names_warn_and_are_the_new_functions():
    import analysis
    import analysis.averaging as averaging

    for module, old, new in [(analysis, "trim", averaged_equilibrium),
                             (averaging, "trim", averaged_equilibrium),
                             (averaging, "linearize", linearize)]:
        with pytest.warns(DeprecationWarning, match="deprecated"):
            assert getattr(module, old) is new
    with pytest.warns(DeprecationWarning):
        from analysis import trim  # noqa: F401
    assert analysis.linearize is linearize  # not renamed at the top level: no warning
    with pytest.raises(AttributeError):
        averaging.no_such_name


def test_ad3_exact_for_six_state_mechanical_field():
    # A 6-state mechanical-type field (configuration-dependent inertia, smoothed sign via atan):
    # the series does not terminate. The symbolic brackets must reproduce the exact pullback's
    # Taylor expansion: the remainder after ad³ scales like s⁴ (it would scale like s³ if ad³
    # were wrong).
    z, ph, th, w, phd, thd = sp.symbols("z phi theta w phid thetad")
    nn, kk = sp.symbols("n k")
    M = sp.Matrix(
        [
            [1.1, 0.05 * sp.cos(ph), 0.02 * sp.sin(th)],
            [0.05 * sp.cos(ph), 1.0, 0.01 * sp.cos(ph - th)],
            [0.02 * sp.sin(th), 0.01 * sp.cos(ph - th), 2.0],
        ]
    )
    Minv = M.inv(method="ADJ")
    h = 2 / sp.pi * sp.atan(nn * phd)
    Q = sp.Matrix(
        [
            kk * phd**2 * h * sp.cos(th) - 9.81,
            -0.1 * phd**2 * h,
            -kk * phd * h * sp.sin(ph) - 0.3 * thd * w,
        ]
    )
    Z = sp.Matrix([w, phd, thd] + list(Minv * Q))
    Y = sp.Matrix([0, 0, 0] + list(Minv[:, 1]))
    br = ad_brackets(Z, Y, [z, ph, th, w, phd, thd], 3, params=[nn, kk])
    p = (2.0, 0.5)
    x = RNG.normal(scale=0.5, size=(4, 6))
    rem = []
    for s in (0.04, 0.02, 0.01):
        F = pullback(br.Z, br.Y, br.dYdx, x, np.array([s]), p, max_ds=s / 40)[0]
        series = sum(s**k / math.factorial(k) * br[k](x, p) for k in range(4))
        rem.append(np.max(np.abs(F - series)))
    ratios = np.array(rem[:-1]) / np.array(rem[1:])
    assert np.all((ratios > 13) & (ratios < 19)), ratios
