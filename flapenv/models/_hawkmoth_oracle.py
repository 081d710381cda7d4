"""Numpy reference of the hawkmoth field and Jacobian on the lambdified sympy kernel.

**Test oracle only** (the runtime physics is the compiled kernels of
:mod:`flapenv.models._hawkmoth_numba`): the pre-numba implementation, evaluating
:func:`flapenv.models.hawkmoth.eom_terms` (the sympy derivation lambdified to numpy, the same
expressions the kernel generator prints) with small-matrix arithmetic on lists of batch arrays.
Entries that are identically zero come out of the kernel as the int 0 and are skipped. Needs
sympy (builds the kernels on first use).
"""

from __future__ import annotations

import numpy as np

from . import hawkmoth as hm

__all__ = ["atoms", "field", "zy", "jacobian", "eom"]

_JAC_VARS = ("phi", "theta", "w", "phi_dot", "theta_dot", "sigma")


def atoms(x, p, sigma=None):
    """Kernel atoms from a state batch and dσ/dφ̇ (None when σ is frozen or the sign exact)."""
    phi, th = x[..., 1], x[..., 2] + p.beta_b
    phid = x[..., 4]
    if sigma is None:
        sig, dsig = hm.sign_function(phid, p)
        if p.sign_mode == "exact":
            dsig = None
    else:
        sig = np.broadcast_to(np.asarray(sigma, dtype=float), phid.shape)
        dsig = None
    return [np.sin(phi), np.cos(phi), np.sin(th), np.cos(th), x[..., 3], phid, x[..., 5], sig], dsig


def _is0(v):
    return isinstance(v, int) and v == 0


def _add(a, b):
    return b if _is0(a) else a if _is0(b) else a + b


def _sub(a, b):
    return -b if _is0(a) and not _is0(b) else a if _is0(b) else a - b


def _mul(a, b):
    return 0 if _is0(a) or _is0(b) else a * b


def _dot(cs, vs):
    out = 0
    for c_, v in zip(cs, vs):
        out = _add(out, _mul(c_, v))
    return out


def _inv3(m):
    a, b, c, d, e, f_, g, h, i = m

    def det2(p, q, r, s):  # p s - q r
        return _sub(_mul(p, s), _mul(q, r))

    A, B, C = det2(e, f_, h, i), det2(f_, d, i, g), det2(d, e, g, h)
    inv_det = 1.0 / _dot((a, b, c), (A, B, C))
    return [
        _mul(A, inv_det), _mul(det2(c, b, i, h), inv_det), _mul(det2(b, c, e, f_), inv_det),
        _mul(B, inv_det), _mul(det2(a, c, g, i), inv_det), _mul(det2(c, a, f_, d), inv_det),
        _mul(C, inv_det), _mul(det2(b, a, h, g), inv_det), _mul(det2(a, b, d, e), inv_det),
    ]


def _matvec(Mi, v):
    return [_dot(Mi[3 * r: 3 * r + 3], v) for r in range(3)]


def _stack(parts, shape):
    out = np.empty(shape + (len(parts),))
    for j, v in enumerate(parts):
        out[..., j] = v
    return out


def _entries(x, p, sigma, w_gust, dm, dI, derivatives):
    at, dsig = atoms(x, p, sigma)
    if w_gust is not None:
        at[4] = x[..., 3] - w_gust  # air-relative heave velocity, aerodynamics only
    out = list(hm.eom_terms(p, *at, derivatives=derivatives))
    if dm is not None:
        out[0] = out[0] + dm * p.m_b
        out[9] = out[9] + dm * (p.m_b * p.g)
    if dI is not None:
        out[8] = out[8] + dI * p.I_yb
    return out, dsig


def field(t, x, p, U1, U2=0.0, w_gust=None, dm=None, dI=None, sigma=None):
    """ẋ with τ = U1 cos ωt + U2 sin ωt, vertical gust, additive mass / inertia changes δ."""
    x = np.asarray(x, dtype=float)
    out, _ = _entries(x, p, sigma, w_gust, dm, dI, False)
    tau = hm.torque(t, np.asarray(U1, dtype=float), np.asarray(U2, dtype=float), p.omega)
    acc = _matvec(_inv3(out[:9]), [out[9], out[10] + tau, out[11]])
    shape = np.broadcast_shapes(x.shape[:-1], np.shape(tau), *(np.shape(v) for v in (dm, dI) if v is not None))
    return _stack([x[..., 3], x[..., 4], x[..., 5]] + acc, shape)


def zy(x, p, sigma=None):
    """(Z, Y), each (..., 6)."""
    x = np.asarray(x, dtype=float)
    out, _ = _entries(x, p, sigma, None, None, None, False)
    Mi = _inv3(out[:9])
    acc = _matvec(Mi, out[9:12])
    shape = x.shape[:-1]
    return _stack([x[..., 3], x[..., 4], x[..., 5]] + acc, shape), _stack([0.0, 0.0, 0.0, Mi[1], Mi[4], Mi[7]], shape)


def eom(x, p, sigma=None):
    """(M (..., 3, 3), rhs (..., 3))."""
    x = np.asarray(x, dtype=float)
    out, _ = _entries(x, p, sigma, None, None, None, False)
    shape = x.shape[:-1]
    return _stack(out[:9], shape).reshape(shape + (3, 3)), _stack(out[9:12], shape)


def jacobian(t, x, p, U1, U2=0.0, w_gust=None, dm=None, dI=None, sigma=None, part="f"):
    """Exact Jacobian (..., 6, 6) of the field (``part='f'``), of Z (``'Z'``) or of Y (``'Y'``),
    with the chain rule through σ(φ̇); also (Z + Y τ (..., 6), Y (..., 6))."""
    x = np.asarray(x, dtype=float)
    out, dsig = _entries(x, p, sigma, w_gust, dm, dI, True)
    Mi = _inv3(out[:9])
    acc = _matvec(Mi, out[9:12])
    yv = [Mi[1], Mi[4], Mi[7]]
    g_a, g_y = {}, {}
    for k, var in enumerate(_JAC_VARS):
        blk = out[12 * (k + 1): 12 * (k + 2)]
        dmat, db = blk[:9], blk[9:]
        g_a[var] = [_sub(db[r], _dot(dmat[3 * r: 3 * r + 3], acc)) for r in range(3)]
        g_y[var] = [_sub(0, _dot(dmat[3 * r: 3 * r + 3], yv)) for r in range(3)]
    if dsig is not None:
        for g in (g_a, g_y):
            g["phi_dot"] = [_add(a, _mul(s_, dsig)) for a, s_ in zip(g["phi_dot"], g["sigma"])]
    shape = x.shape[:-1]
    G = np.zeros((3, 10) + shape)
    for c_, var in enumerate(_JAC_VARS[:5]):
        for r in range(3):
            for off, g in ((0, g_a), (5, g_y)):
                if not _is0(g[var][r]):
                    G[r, c_ + off] = g[var][r]
    Mi_arr = np.empty((3, 3) + shape)
    for i, v in enumerate(Mi):
        Mi_arr[i // 3, i % 3] = v
    R = np.einsum("ik...,kc...->ic...", Mi_arr, G)
    tau = hm.torque(t, np.asarray(U1, dtype=float), np.asarray(U2, dtype=float), p.omega)
    bshape = np.broadcast_shapes(shape, np.shape(tau))
    R = np.broadcast_to(R, (3, 10) + bshape)
    tau = np.broadcast_to(tau, bshape)
    J = np.zeros(bshape + (6, 6))
    if part != "Y":
        J[..., 0, 3] = J[..., 1, 4] = J[..., 2, 5] = 1.0
    low = {"Z": R[:, :5], "Y": R[:, 5:]}.get(part)
    if low is None:
        low = R[:, :5] + R[:, 5:] * tau
    J[..., 3:, 1:] = np.moveaxis(low, (0, 1), (-2, -1))
    fx = _stack([x[..., 3], x[..., 4], x[..., 5]] + [_add(a, _mul(y_, tau)) for a, y_ in zip(acc, yv)], bshape)
    Yx = _stack([0.0, 0.0, 0.0] + list(yv), bshape)
    return J, fx, Yx
