"""Compiled (numba) hawkmoth field, exact Jacobian and fixed-step RK4, on the generated kernels.

Hand-written layer over :mod:`flapenv.models._hawkmoth_kernels` (generated, see
:mod:`flapenv.models._hawkmoth_codegen`): stroke sign, flap torque, vertical gust, body mass /
pitch-inertia changes, the 3×3 solve and the Jacobian chain rule, per member, and batched loops
over members. The arithmetic follows the numpy reference (:mod:`flapenv.models._hawkmoth_oracle`)
operation by operation, so the results agree to rounding of the elementary functions (sin, cos,
atan, pow: libm here, numpy's own loops there).

Calling convention (all arrays float64, C-contiguous; the Python wrappers in
:mod:`flapenv.models.hawkmoth` prepare them):

* ``row``: 0 = "paper", 1 = "consistent" θ-row; ``mode``: 0 = smooth sign h(φ̇), 1 = exact
  sign, 2 = σ frozen at ``IN[i, 6]`` (dσ/dφ̇ = 0).
* ``C``: ``[m_b, m_b g, I_yb, ω, n, β_b]`` (:data:`C_LAYOUT`); ``K``: the generated constants.
* Every function is ``njit`` through :mod:`flapenv.models._jit` (on-disk cache where writable,
  no fastmath, no prange).
* Per member ``i``: state ``X[i]`` (6) and inputs ``IN[i]`` = (t, U1, U2, w_gust, δ_m, δ_I, σ):
  time, torque amplitudes of τ = U1 cos ωt + U2 sin ωt, vertical gust [m/s, down] (the
  aerodynamics sees w − w_gust, everything else the inertial w), additive body-mass and
  pitch-inertia changes δ_m = m_b'/m_b − 1, δ_I = I_yb'/I_yb − 1 (M11 += δ_m m_b,
  weight += δ_m m_b g, M33 += δ_I I_yb) and the frozen σ (mode 2 only). :func:`advance_batch`
  takes U (N, 2), the wind (N, n_steps, 2) and δ_m, δ_I (N,) instead.
"""

from __future__ import annotations

import math

import numpy as np

from . import _hawkmoth_kernels as gen
from ._jit import njit

__all__ = ["C_LAYOUT", "field_batch", "zy_batch", "values_batch", "jac_batch", "advance_batch"]

C_LAYOUT = ("m_b", "m_b_g", "I_yb", "omega", "n", "beta_b")
_TWO_OVER_PI = 2.0 / math.pi


@njit
def _sigma(phid, mode, sig_fixed, n):
    """(σ, dσ/dφ̇) for the sign mode (dσ/dφ̇ = 0 unless smooth)."""
    if mode == 2:
        return sig_fixed, 0.0
    if mode == 1:
        if phid > 0.0:
            return 1.0, 0.0
        if phid < 0.0:
            return -1.0, 0.0
        return (0.0 if phid == 0.0 else phid), 0.0  # sign(±0) = 0, sign(nan) = nan
    return _TWO_OVER_PI * math.atan(n * phid), (2.0 * n / math.pi) / (1.0 + (n * phid) ** 2)


@njit
def _kernel(row, full, x, wg, sig, beta_b, K, buf):
    """Generated M / rhs entries (and derivatives if ``full``) at the air-relative atoms."""
    th = x[2] + beta_b
    sphi, cphi, sth, cth = math.sin(x[1]), math.cos(x[1]), math.sin(th), math.cos(th)
    w = x[3] - wg
    if row == 0:
        if full:
            gen.full_paper(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
        else:
            gen.values_paper(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
    else:
        if full:
            gen.full_consistent(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
        else:
            gen.values_consistent(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)


@njit
def _inv3(a, b, c, d, e, f, g, h, i):
    """Inverse (row-major 9-tuple) of [[a, b, c], [d, e, f], [g, h, i]] by cofactors."""
    A = e * i - f * h
    B = f * g - d * i
    C = d * h - e * g
    inv_det = 1.0 / (a * A + b * B + c * C)
    return (A * inv_det, (c * h - b * i) * inv_det, (b * f - c * e) * inv_det,
            B * inv_det, (a * i - c * g) * inv_det, (c * d - a * f) * inv_det,
            C * inv_det, (b * g - a * h) * inv_det, (a * e - b * d) * inv_det)


@njit
def _minv(buf, dm, dI, C):
    """M⁻¹ with the mass / inertia changes."""
    return _inv3(buf[0] + dm * C[0], buf[1], buf[2], buf[3], buf[4], buf[5],
                 buf[6], buf[7], buf[8] + dI * C[2])


@njit
def _torque(t, u1, u2, omega):
    wt = omega * t
    return u1 * math.cos(wt) + u2 * math.sin(wt)


@njit
def _field_trig(row, mode, x, sphi, cphi, sth, cth, tau, wg, dm, dI, sig_fixed, C, K, buf, out):
    """ẋ for one member given sin/cos of φ and θ' = θ + β_b: q̈ = M⁻¹ (rhs + e_φ τ)."""
    sig = _sigma(x[4], mode, sig_fixed, C[4])[0]
    w = x[3] - wg
    if row == 0:
        gen.values_paper(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
    else:
        gen.values_consistent(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
    m = _minv(buf, dm, dI, C)
    v0 = buf[9] + dm * C[1]
    v1 = buf[10] + tau
    v2 = buf[11]
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = m[0] * v0 + m[1] * v1 + m[2] * v2
    out[4] = m[3] * v0 + m[4] * v1 + m[5] * v2
    out[5] = m[6] * v0 + m[7] * v1 + m[8] * v2


@njit
def _field(row, mode, x, tau, wg, dm, dI, sig_fixed, C, K, buf, out):
    """ẋ for one member and flap torque τ: q̈ = M⁻¹ (rhs + e_φ τ)."""
    th = x[2] + C[5]
    _field_trig(row, mode, x, math.sin(x[1]), math.cos(x[1]), math.sin(th), math.cos(th), tau, wg, dm, dI,
                sig_fixed, C, K, buf, out)


@njit
def _sincos_shift(s0, c0, d):
    """(sin, cos) of a + d from (sin a, cos a): Taylor polynomials of sin d, cos d for the small
    increments of an RK4 stage (|d| <= 0.05: truncation below 1e-21), libm otherwise."""
    if abs(d) <= 0.05:
        d2 = d * d
        sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))))
        cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0 * (1.0 - d2 / 90.0))))
    else:
        sd, cd = math.sin(d), math.cos(d)
    return s0 * cd + c0 * sd, c0 * cd - s0 * sd


@njit
def field_batch(row, mode, X, IN, C, K, out):
    """``out[i]`` = ẋ of member i."""
    buf = np.empty(gen.N_VALUES)
    for i in range(X.shape[0]):
        a = IN[i]
        _field(row, mode, X[i], _torque(a[0], a[1], a[2], C[3]), a[3], a[4], a[5], a[6], C, K,
               buf, out[i])


@njit
def zy_batch(row, mode, X, IN, C, K, Zo, Yo):
    """Drift Z and input field Y per member (no gust / mass changes)."""
    buf = np.empty(gen.N_VALUES)
    for i in range(X.shape[0]):
        x = X[i]
        sig = _sigma(x[4], mode, IN[i, 6], C[4])[0]
        _kernel(row, False, x, 0.0, sig, C[5], K, buf)
        m = _minv(buf, 0.0, 0.0, C)
        b0, b1, b2 = buf[9], buf[10], buf[11]
        Zo[i, 0] = x[3]
        Zo[i, 1] = x[4]
        Zo[i, 2] = x[5]
        Zo[i, 3] = m[0] * b0 + m[1] * b1 + m[2] * b2
        Zo[i, 4] = m[3] * b0 + m[4] * b1 + m[5] * b2
        Zo[i, 5] = m[6] * b0 + m[7] * b1 + m[8] * b2
        Yo[i, 0] = 0.0
        Yo[i, 1] = 0.0
        Yo[i, 2] = 0.0
        Yo[i, 3] = m[1]
        Yo[i, 4] = m[4]
        Yo[i, 5] = m[7]


@njit
def values_batch(row, mode, X, IN, C, K, out):
    """The 12 generated entries (M row-major, rhs) per member (no gust / mass changes)."""
    for i in range(X.shape[0]):
        x = X[i]
        sig = _sigma(x[4], mode, IN[i, 6], C[4])[0]
        _kernel(row, False, x, 0.0, sig, C[5], K, out[i])


@njit
def _jac(row, mode, x, tau, wg, dm, dI, sig_fixed, C, K, buf, G, R, part, froute, J, F, Yv):
    """Exact Jacobian of one member; see :func:`jac_batch`."""
    sig, dsig = _sigma(x[4], mode, sig_fixed, C[4])
    _kernel(row, True, x, wg, sig, C[5], K, buf)
    m = _minv(buf, dm, dI, C)
    b0 = buf[9] + dm * C[1]
    b1 = buf[10]
    b2 = buf[11]
    a0 = m[0] * b0 + m[1] * b1 + m[2] * b2
    a1 = m[3] * b0 + m[4] * b1 + m[5] * b2
    a2 = m[6] * b0 + m[7] * b1 + m[8] * b2
    y0, y1, y2 = m[1], m[4], m[7]
    # Per variable v: d(M⁻¹ b)/dv = M⁻¹ (db − dM a),  d(M⁻¹ e_φ)/dv = M⁻¹ (−dM y).
    # G[:, 0:5] (φ, θ, w, φ̇, θ̇) for the drift, G[:, 5:10] for Y; block 6 (σ) → chain rule.
    for k in range(6):
        o = 12 * (k + 1)
        for r in range(3):
            p0, p1, p2 = buf[o + 3 * r], buf[o + 3 * r + 1], buf[o + 3 * r + 2]
            ga = buf[o + 9 + r] - (p0 * a0 + p1 * a1 + p2 * a2)
            gy = -(p0 * y0 + p1 * y1 + p2 * y2)
            if k < 5:
                G[r, k] = ga
                G[r, 5 + k] = gy
            elif mode == 0:  # through σ(φ̇)
                G[r, 3] = G[r, 3] + ga * dsig
                G[r, 8] = G[r, 8] + gy * dsig
    for r in range(3):
        for c in range(10):
            R[r, c] = m[3 * r] * G[0, c] + m[3 * r + 1] * G[1, c] + m[3 * r + 2] * G[2, c]
    for r in range(6):
        for c in range(6):
            J[r, c] = 0.0
    if part != 2:
        J[0, 3] = 1.0
        J[1, 4] = 1.0
        J[2, 5] = 1.0
    for r in range(3):
        J[3 + r, 0] = 0.0
        for c in range(5):
            if part == 0:
                J[3 + r, 1 + c] = R[r, c] + R[r, 5 + c] * tau
            elif part == 1:
                J[3 + r, 1 + c] = R[r, c]
            else:
                J[3 + r, 1 + c] = R[r, 5 + c]
    F[0] = x[3]
    F[1] = x[4]
    F[2] = x[5]
    if froute == 0:  # Z + Y τ
        F[3] = a0 + y0 * tau
        F[4] = a1 + y1 * tau
        F[5] = a2 + y2 * tau
    else:  # M⁻¹ (rhs + e_φ τ), the order of _field
        v1 = b1 + tau
        F[3] = m[0] * b0 + m[1] * v1 + m[2] * b2
        F[4] = m[3] * b0 + m[4] * v1 + m[5] * b2
        F[5] = m[6] * b0 + m[7] * v1 + m[8] * b2
    Yv[0] = 0.0
    Yv[1] = 0.0
    Yv[2] = 0.0
    Yv[3] = y0
    Yv[4] = y1
    Yv[5] = y2


@njit
def jac_batch(row, mode, X, IN, C, K, part, froute, J, F, Yv):
    """Per member: ``J[i]`` = ∂f/∂x (part 0, f = Z + Y τ), ∂Z/∂x (1) or ∂Y/∂x (2);
    ``F[i]`` = f (``froute`` 0: Z + Y τ; 1: M⁻¹(rhs + e_φ τ) as :func:`field_batch`);
    ``Yv[i]`` = Y. The chain rule through σ(φ̇) is included for the smooth sign (mode 0)."""
    buf = np.empty(gen.N_FULL)
    G = np.empty((3, 10))
    R = np.empty((3, 10))
    for i in range(X.shape[0]):
        a = IN[i]
        _jac(row, mode, X[i], _torque(a[0], a[1], a[2], C[3]), a[3], a[4], a[5], a[6], C, K, buf,
             G, R, part, froute, J[i], F[i], Yv[i])


@njit
def _finite6(x):
    for j in range(6):
        if not math.isfinite(x[j]):
            return False
    return True


@njit
def advance_batch(row, mode, X0, T0, U, h, n_steps, W, DM, DI, C, K, Xo, ok):
    """``n_steps`` classical RK4 steps of size ``h`` per member, inputs held, vertical gust
    ``W[i, s, 1]`` during step s. A member whose state turns non-finite stays at its last finite
    state with ``ok[i] = False``.

    The stage arithmetic is that of :func:`analysis.rk4`; the elementary functions are shared
    between stages: sin/cos of φ and θ' are evaluated once per step and shifted to the stage
    angles by the addition theorem (:func:`_sincos_shift`), cos/sin ωt once per step and
    rotated by ωh/2 to the midpoint and the end. Results agree with a plain per-stage
    evaluation to rounding (a few 1e-16 relative), at a third of the cost.
    """
    buf = np.empty(gen.N_VALUES)
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    xs = np.empty(6)
    xn = np.empty(6)
    hh = 0.5 * h
    h6 = h / 6.0
    omega = C[3]
    beta = C[5]
    cr, sr = math.cos(omega * hh), math.sin(omega * hh)
    for i in range(X0.shape[0]):
        x = Xo[i]
        for j in range(6):
            x[j] = X0[i, j]
        ok[i] = _finite6(x)
        if not ok[i]:
            continue
        u1, u2, dm, dI = U[i, 0], U[i, 1], DM[i], DI[i]
        for s in range(n_steps):
            wt = omega * (T0[i] + s * h)
            c0, s0 = math.cos(wt), math.sin(wt)
            c1, s1 = c0 * cr - s0 * sr, s0 * cr + c0 * sr  # ω(t + h/2)
            c2, s2 = c1 * cr - s1 * sr, s1 * cr + c1 * sr  # ω(t + h)
            tau0 = u1 * c0 + u2 * s0
            tau1 = u1 * c1 + u2 * s1
            tau2 = u1 * c2 + u2 * s2
            wg = W[i, s, 1]
            sp, cp = math.sin(x[1]), math.cos(x[1])
            th = x[2] + beta
            st, ct = math.sin(th), math.cos(th)
            _field_trig(row, mode, x, sp, cp, st, ct, tau0, wg, dm, dI, 0.0, C, K, buf, k1)
            for j in range(6):
                xs[j] = x[j] + hh * k1[j]
            a, b = _sincos_shift(sp, cp, xs[1] - x[1])
            c, d = _sincos_shift(st, ct, xs[2] - x[2])
            _field_trig(row, mode, xs, a, b, c, d, tau1, wg, dm, dI, 0.0, C, K, buf, k2)
            for j in range(6):
                xs[j] = x[j] + hh * k2[j]
            a, b = _sincos_shift(sp, cp, xs[1] - x[1])
            c, d = _sincos_shift(st, ct, xs[2] - x[2])
            _field_trig(row, mode, xs, a, b, c, d, tau1, wg, dm, dI, 0.0, C, K, buf, k3)
            for j in range(6):
                xs[j] = x[j] + h * k3[j]
            a, b = _sincos_shift(sp, cp, xs[1] - x[1])
            c, d = _sincos_shift(st, ct, xs[2] - x[2])
            _field_trig(row, mode, xs, a, b, c, d, tau2, wg, dm, dI, 0.0, C, K, buf, k4)
            for j in range(6):
                xn[j] = x[j] + h6 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
            if not _finite6(xn):
                ok[i] = False
                break
            for j in range(6):
                x[j] = xn[j]
