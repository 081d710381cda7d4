"""Compiled (numba) hawkmoth field, exact Jacobian and fixed-step RK4, on the generated kernels.

Hand-written layer over :mod:`flapenv.models._hawkmoth_kernels` (generated, see
:mod:`flapenv.models._hawkmoth_codegen`): stroke sign, flap torque, vertical gust, body mass /
pitch-inertia changes, the 3×3 solve and the Jacobian chain rule, per member, and batched loops
over members. The arithmetic follows the numpy reference (:mod:`flapenv.models._hawkmoth_oracle`)
operation by operation, so the results agree to rounding of the elementary functions (sin, cos,
atan, pow: libm here, numpy's own loops there).

Calling convention (all arrays float64, C-contiguous; the Python wrappers in
:mod:`flapenv.models.hawkmoth` prepare them):

* ``row``: the kernel variant (index in :data:`flapenv.models.hawkmoth.KERNEL_VARIANTS`): 0 =
  "paper", 1 = "consistent" θ-row (κ_θ = κ_D = 1), 2, 3 the same with κ_θ, κ_D; ``mode``: 0 = smooth sign h(φ̇), 1 = exact
  sign, 2 = σ frozen at ``IN[i, 6]`` (dσ/dφ̇ = 0).
* ``C``: ``[m_b, m_b g, I_yb, ω, n, β_b]`` (:data:`C_LAYOUT`); ``K``: the generated constants.
* Every function is ``njit`` through :mod:`flapenv.models._jit` (on-disk cache where writable,
  no fastmath, no prange; the batched step kernel releases the GIL so that
  :func:`flapenv.models._threads.for_blocks` can run member blocks on threads). Per-member
  helpers that take arrays never allocate and are compiled with ``_nrt=False``: no atomic
  reference counting of their array arguments on every call.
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
from ._jit import announce_compile, njit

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


@njit(_nrt=False)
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
    elif row == 1:
        if full:
            gen.full_consistent(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
        else:
            gen.values_consistent(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
    elif row == 2:
        if full:
            gen.full_paper_kappa(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
        else:
            gen.values_paper_kappa(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
    else:
        if full:
            gen.full_consistent_kappa(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
        else:
            gen.values_consistent_kappa(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)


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


@njit(_nrt=False)
def _minv(buf, dm, dI, C):
    """M⁻¹ with the mass / inertia changes."""
    return _inv3(buf[0] + dm * C[0], buf[1], buf[2], buf[3], buf[4], buf[5],
                 buf[6], buf[7], buf[8] + dI * C[2])


@njit
def _torque(t, u1, u2, omega):
    wt = omega * t
    return u1 * math.cos(wt) + u2 * math.sin(wt)


@njit(_nrt=False)
def _field_trig(row, mode, x, sphi, cphi, sth, cth, tau, wg, dm, dI, sig_fixed, C, K, buf, out):
    """ẋ for one member given sin/cos of φ and θ' = θ + β_b: q̈ = M⁻¹ (rhs + e_φ τ)."""
    sig = _sigma(x[4], mode, sig_fixed, C[4])[0]
    w = x[3] - wg
    if row == 0:
        gen.values_paper(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
    elif row == 1:
        gen.values_consistent(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
    elif row == 2:
        gen.values_paper_kappa(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
    else:
        gen.values_consistent_kappa(sphi, cphi, sth, cth, w, x[4], x[5], sig, K, buf)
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


@njit(_nrt=False)
def _field(row, mode, x, tau, wg, dm, dI, sig_fixed, C, K, buf, out):
    """ẋ for one member and flap torque τ: q̈ = M⁻¹ (rhs + e_φ τ)."""
    th = x[2] + C[5]
    _field_trig(row, mode, x, math.sin(x[1]), math.cos(x[1]), math.sin(th), math.cos(th), tau, wg, dm, dI,
                sig_fixed, C, K, buf, out)


# reciprocals of the Taylor denominators of _sincos_shift: a product instead of a division per
# term (divisions are not pipelined; 9 per shift, 6 shifts per RK4 step)
_R6, _R20, _R42, _R72 = 1.0 / 6.0, 1.0 / 20.0, 1.0 / 42.0, 1.0 / 72.0
_R2, _R12, _R30, _R56, _R90 = 0.5, 1.0 / 12.0, 1.0 / 30.0, 1.0 / 56.0, 1.0 / 90.0


@njit
def _sincos_shift(s0, c0, d):
    """(sin, cos) of a + d from (sin a, cos a): Taylor polynomials of sin d, cos d for the small
    increments of an RK4 stage (|d| <= 0.05: truncation below 1e-21), libm otherwise."""
    if abs(d) <= 0.05:
        d2 = d * d
        sd = d * (1.0 - d2 * _R6 * (1.0 - d2 * _R20 * (1.0 - d2 * _R42 * (1.0 - d2 * _R72))))
        cd = 1.0 - d2 * _R2 * (1.0 - d2 * _R12 * (1.0 - d2 * _R30 * (1.0 - d2 * _R56 * (1.0 - d2 * _R90))))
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


@njit(_nrt=False)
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


@njit(inline="always")
def _acc(row, mode, x1, x2, x3, x4, x5, sphi, cphi, sth, cth, tau, wg, dmc0, dic2, dmc1, n, K):
    """(φ̈, θ̈, ẅ)... the accelerations q̈ = M⁻¹ (rhs + e_φ τ) of one RK4 stage, on scalars (the
    arithmetic of :func:`_field_trig`; ``dmc0`` = δ_m m_b, ``dic2`` = δ_I I_yb, ``dmc1`` = δ_m m_b g;
    σ frozen at 0 in mode 2, as ``advance_batch`` always did)."""
    sig = _sigma(x4, mode, 0.0, n)[0]
    w = x3 - wg
    if row == 0:
        M = gen.mrhs_paper(sphi, cphi, sth, cth, w, x4, x5, sig, K)
    elif row == 1:
        M = gen.mrhs_consistent(sphi, cphi, sth, cth, w, x4, x5, sig, K)
    elif row == 2:
        M = gen.mrhs_paper_kappa(sphi, cphi, sth, cth, w, x4, x5, sig, K)
    else:
        M = gen.mrhs_consistent_kappa(sphi, cphi, sth, cth, w, x4, x5, sig, K)
    m = _inv3(M[0] + dmc0, M[1], M[2], M[3], M[4], M[5], M[6], M[7], M[8] + dic2)
    v0 = M[9] + dmc1
    v1 = M[10] + tau
    v2 = M[11]
    return (m[0] * v0 + m[1] * v1 + m[2] * v2,
            m[3] * v0 + m[4] * v1 + m[5] * v2,
            m[6] * v0 + m[7] * v1 + m[8] * v2)


@njit
def _fin6(a, b, c, d, e, f):
    return (math.isfinite(a) and math.isfinite(b) and math.isfinite(c) and math.isfinite(d)
            and math.isfinite(e) and math.isfinite(f))


@njit(error_model="numpy", nogil=True)
def advance_batch(row, mode, X0, T0, U, h, n_steps, W, DM, DI, C, K, Xo, ok):
    """``n_steps`` classical RK4 steps of size ``h`` per member, inputs held, vertical gust
    ``W[i, s, 1]`` during step s. A member whose state turns non-finite stays at its last finite
    state with ``ok[i] = False``.

    The stage arithmetic is that of :func:`analysis.rk4`; the elementary functions are shared
    between stages and steps: sin/cos of φ and θ' are evaluated once per step and shifted to the
    stage angles by the addition theorem (:func:`_sincos_shift`);
    cos/sin ωt come from one libm call per member and a table of cos/sin ω s h shared by the
    members, rotated by ωh/2 to the midpoint and the end. Results agree with a plain per-stage
    evaluation to rounding (a few 1e-16 relative). State and stage derivatives are scalars, the
    kernel constants a tuple (:func:`~flapenv.models._hawkmoth_kernels.k_tuple`) and the stage
    function :func:`_acc` is inlined: no work arrays to reload and no array arguments, whose
    reference counting (an atomic increment/decrement per call) cost a quarter of the time.
    """
    hh = 0.5 * h
    h6 = h / 6.0
    omega = C[3]
    beta = C[5]
    nsig = C[4]
    cr, sr = math.cos(omega * hh), math.sin(omega * hh)
    Kt = gen.k_tuple(K)
    # cos/sin of ω s h, shared by all members: cos/sin ω(t0 + s h) by the addition theorem from
    # one libm sincos per member instead of one per step
    cs = np.empty(n_steps)
    ss = np.empty(n_steps)
    for s in range(n_steps):
        cs[s] = math.cos(omega * (s * h))
        ss[s] = math.sin(omega * (s * h))
    for i in range(X0.shape[0]):
        x0, x1, x2, x3, x4, x5 = X0[i, 0], X0[i, 1], X0[i, 2], X0[i, 3], X0[i, 4], X0[i, 5]
        good = _fin6(x0, x1, x2, x3, x4, x5)
        if good:
            u1, u2, dm, dI = U[i, 0], U[i, 1], DM[i], DI[i]
            dmc0 = dm * C[0]
            dic2 = dI * C[2]
            dmc1 = dm * C[1]
            wt = omega * T0[i]
            cT, sT = math.cos(wt), math.sin(wt)
            for s in range(n_steps):
                c0 = cT * cs[s] - sT * ss[s]
                s0 = sT * cs[s] + cT * ss[s]
                c1, s1 = c0 * cr - s0 * sr, s0 * cr + c0 * sr  # ω(t + h/2)
                c2, s2 = c1 * cr - s1 * sr, s1 * cr + c1 * sr  # ω(t + h)
                tau0 = u1 * c0 + u2 * s0
                tau1 = u1 * c1 + u2 * s1
                tau2 = u1 * c2 + u2 * s2
                wg = W[i, s, 1]
                sp, cp = math.sin(x1), math.cos(x1)
                th = x2 + beta
                st, ct = math.sin(th), math.cos(th)
                # k1
                a3, a4, a5 = _acc(row, mode, x1, x2, x3, x4, x5, sp, cp, st, ct, tau0, wg, dmc0,
                                  dic2, dmc1, nsig, Kt)
                k10, k11, k12, k13, k14, k15 = x3, x4, x5, a3, a4, a5
                y0, y1, y2 = x0 + hh * k10, x1 + hh * k11, x2 + hh * k12
                y3, y4, y5 = x3 + hh * k13, x4 + hh * k14, x5 + hh * k15
                a, b = _sincos_shift(sp, cp, y1 - x1)
                c, d = _sincos_shift(st, ct, y2 - x2)
                # k2
                a3, a4, a5 = _acc(row, mode, y1, y2, y3, y4, y5, a, b, c, d, tau1, wg, dmc0,
                                  dic2, dmc1, nsig, Kt)
                k20, k21, k22, k23, k24, k25 = y3, y4, y5, a3, a4, a5
                y0, y1, y2 = x0 + hh * k20, x1 + hh * k21, x2 + hh * k22
                y3, y4, y5 = x3 + hh * k23, x4 + hh * k24, x5 + hh * k25
                a, b = _sincos_shift(sp, cp, y1 - x1)
                c, d = _sincos_shift(st, ct, y2 - x2)
                # k3
                a3, a4, a5 = _acc(row, mode, y1, y2, y3, y4, y5, a, b, c, d, tau1, wg, dmc0,
                                  dic2, dmc1, nsig, Kt)
                k30, k31, k32, k33, k34, k35 = y3, y4, y5, a3, a4, a5
                y0, y1, y2 = x0 + h * k30, x1 + h * k31, x2 + h * k32
                y3, y4, y5 = x3 + h * k33, x4 + h * k34, x5 + h * k35
                a, b = _sincos_shift(sp, cp, y1 - x1)
                c, d = _sincos_shift(st, ct, y2 - x2)
                # k4
                a3, a4, a5 = _acc(row, mode, y1, y2, y3, y4, y5, a, b, c, d, tau2, wg, dmc0,
                                  dic2, dmc1, nsig, Kt)
                k40, k41, k42, k43, k44, k45 = y3, y4, y5, a3, a4, a5
                n0 = x0 + h6 * (k10 + 2.0 * (k20 + k30) + k40)
                n1 = x1 + h6 * (k11 + 2.0 * (k21 + k31) + k41)
                n2 = x2 + h6 * (k12 + 2.0 * (k22 + k32) + k42)
                n3 = x3 + h6 * (k13 + 2.0 * (k23 + k33) + k43)
                n4 = x4 + h6 * (k14 + 2.0 * (k24 + k34) + k44)
                n5 = x5 + h6 * (k15 + 2.0 * (k25 + k35) + k45)
                if not _fin6(n0, n1, n2, n3, n4, n5):
                    good = False
                    break
                x0, x1, x2, x3, x4, x5 = n0, n1, n2, n3, n4, n5
        ok[i] = good
        Xo[i, 0] = x0
        Xo[i, 1] = x1
        Xo[i, 2] = x2
        Xo[i, 3] = x3
        Xo[i, 4] = x4
        Xo[i, 5] = x5


# imported on the first batched call (flapenv.models.hawkmoth._nb): say so if the step kernel compiles now
announce_compile("hawkmoth", [advance_batch])
