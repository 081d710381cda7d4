"""Analyses of the three-DOF hawkmoth (Hassan & Taha 2019 §4; spec ``hawkmoth-model.md`` §8–§10).

The model is used through :class:`~flapenv.models.hawkmoth.HawkmothFlier` only: its
:class:`~flapenv.models.protocol.AveragingFlier` split (drift Z, input field Y, their exact
Jacobians) for the averaging, its ``f`` / ``f_and_dfdx`` for the orbits, and
:class:`~flapenv.models.protocol.FlierField` where :mod:`analysis` wants ``f(t, x, p)``.

Averaging (spec §8)
-------------------
The system is ``ẋ = Z(x) + Y(x) τ(t)``, ``τ = U1 cos ωt + U2 sin ωt``. With ``Φ(t) = ∫_0^t τ`` the
VOC pullback is ``F(x, s) = (Dφ^Y_s)⁻¹ Z(φ^Y_s(x))`` at ``s = Φ(t)`` and the averaged field is
``F̄(x) = ⟨F(x, Φ(t))⟩_t``.

* **Exact average** (:func:`averaged_field_exact`). The Y-flow of this model leaves q fixed and
  moves the velocities by ``dv/ds = y(q, σ(φ̇))``, ``y = M⁻¹ e_φ``; y depends on v only through
  σ(φ̇). Parametrising the flow by ``u = φ̇`` (``ds = du / y_φ̇``, y_φ̇ > 0) turns the flow and its
  Jacobian into 1-D integrals in u of functions of (q, σ(u)) (derivation in
  :func:`_assemble_pullback`); they are computed by Gauss–Legendre on panels graded
  geometrically around the stroke reversal u = 0 (widths 1/n, 2/n, 4/n, … — the scale of the
  smoothed sign), with Legendre antiderivatives for arbitrary end points. The cycle average is
  ``F̄ = (1/π) ∫_{−π/2}^{π/2} F(x, c + a sin ϑ) dϑ`` (``a = U_R/ω``, ``c = U2/ω``; both half
  periods give the same s values), done by Gauss–Legendre on ϑ-panels that are the images of
  the u-panels, so the sharp feature at the reversal is resolved instead of sampled (uniform
  2048-point sampling, :func:`analysis.voc_average_two_harmonic`, has an O(1/N) error there:
  0.03 s⁻² of 0.9 in the consistent θ̇ row). Accuracy ~1e-10 relative; insensitive to n.
* **Truncated series** (:func:`averaged_field_truncated`): ``Z + c1 [Y,Z] + c2 ad²_Y Z +
  c3 ad³_Y Z`` (paper eq. 24) with ``c3 = (k3 U1² U2 + 5 U2³)/(12 ω³)``, k3 = 3 (derived; the paper
  prints 31; kept as the parameter ``k3``). The brackets are the s-derivatives of the pullback at
  s = 0, ``ad^k_Y Z = ∂^k_s F(x, 0)``, computed **exactly** by Taylor-mode automatic
  differentiation (:class:`Jet`, truncated power series in s): the flow is a Picard iteration on
  series, the model's polynomial kernel (:meth:`HawkmothFlier.eom_terms`) is evaluated
  on series, σ = (2/π) atan(n φ̇) by the series recurrence of atan. No finite differences; checked
  against ``[Y,Z] = Z'Y − Y'Z`` with the exact Jacobians and against sympy's symbolic brackets.

Trim and linearisation (spec §8.4): :func:`averaged_analysis` — gauge ``"U2=0"`` (pure cosine,
unknowns φ̄, θ̄, w̄, φ̇̄, θ̇̄, U1, all six rows; z̄ = 0), ``"U2"`` (U2 fixed at a given value) or
``"paper"`` (θ̄ = 0 and all averaged velocities 0 fixed, unknowns φ̄, U1, U2, rows 4–6 — the
paper's eq. 25 convention). ``A = ∂F̄/∂x``, ``B = ∂F̄/∂(U1, U2)`` by central differences of the
(exact or exactly-bracketed) averaged field, ``A_d = ∂Z/∂x`` exactly, ``A_c = A − A_d``.

Shooting (spec §9): :func:`hover_orbit` (RK4 single/multiple shooting, U1 free, U2 fixed — the
gauge), :func:`hover_orbit_reference` (adaptive DOP853 + variational equations, Newton),
:func:`hover_trim_cycle` (the environments' trim cycle on their RK4 grid, U2 = 0).

Single body (spec §8.5): :func:`single_body_jacobian`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import OptimizeResult

from analysis import FixedCondition, averaged_equilibrium as _trim, linearize as _linearize, shoot
from flapenv.models.hawkmoth import HawkmothFlier, HawkmothParams
from flapenv.models.protocol import FlierField

__all__ = [
    "Jet",
    "brackets",
    "pullback_exact",
    "averaged_field_exact",
    "averaged_field_truncated",
    "truncated_coefficients",
    "AveragedAnalysis",
    "averaged_analysis",
    "mode_structure",
    "unstable_pair",
    "heave_mode",
    "A63_at",
    "hover_orbit",
    "hover_orbit_reference",
    "orbit_time_shift",
    "hover_trim_cycle",
    "rk4_convergence",
    "single_body_jacobian",
    "high_frequency_params",
    "choice_alternatives",
    "sensitivity",
    "PAPER_POINT",
    "PAPER_AS_PRINTED_ITEMS",
    "paper_point",
    "averaged_at",
    "paper_printed_analysis",
    "paper_as_printed_study",
    "SCALE",
]

#: Typical sizes of the state components (residual scaling, spec §9.1).
SCALE = np.array([1e-2, 1.0, 1.0, 0.1, 100.0, 10.0])
#: Central-difference steps for averaged Jacobians: angles 1e-6 rad, w 1e-5 m/s, φ̇ 1e-4 rad/s
#: (well inside the 1/n ≈ 0.03 rad/s scale of the smoothed sign), θ̇ 1e-3 rad/s (spec §8.4).
FD_STEPS = np.array([1e-6, 1e-6, 1e-6, 1e-5, 1e-4, 1e-3])


def _p(p) -> HawkmothParams:
    if p is None:
        return HawkmothParams()
    if not isinstance(p, HawkmothParams):
        raise TypeError(f"p must be a HawkmothParams or None, got {type(p).__name__}")
    return p


# =============================================================================================
# Taylor jets (truncated power series in one variable)
# =============================================================================================


class Jet:
    """Truncated Taylor series ``Σ_{k=0}^{K} c_k s^k`` with batched coefficients.

    ``c`` has shape ``(K + 1, *batch)``. Supports ``+ − * /``, integer powers, and mixes with
    floats and numpy arrays (broadcast against the batch). Arithmetic is exact for the
    coefficients up to order K (Cauchy products; division by the recurrence).
    """

    __array_ufunc__ = None  # make ndarray ⊕ Jet defer to Jet's reflected operators

    def __init__(self, c):
        self.c = np.asarray(c, dtype=float)

    @property
    def order(self) -> int:
        return self.c.shape[0] - 1

    @classmethod
    def const(cls, value, order):
        v = np.asarray(value, dtype=float)
        c = np.zeros((order + 1,) + v.shape)
        c[0] = v
        return cls(c)

    def _other(self, o):
        if isinstance(o, Jet):
            return o.c
        v = np.asarray(o, dtype=float)
        c = np.zeros((self.c.shape[0],) + np.broadcast_shapes(v.shape, self.c.shape[1:]))
        c[0] = v
        return c

    def __add__(self, o):
        if not isinstance(o, Jet):
            c = np.array(np.broadcast_to(self.c, (self.c.shape[0],) + np.broadcast_shapes(np.shape(o), self.c.shape[1:])))
            c[0] = c[0] + o
            return Jet(c)
        return Jet(self.c + o.c)

    __radd__ = __add__

    def __neg__(self):
        return Jet(-self.c)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if not isinstance(o, Jet):
            return Jet(self.c * np.asarray(o, dtype=float))
        a, b = self.c, o.c
        K = a.shape[0]
        shape = np.broadcast_shapes(a.shape[1:], b.shape[1:])
        out = np.zeros((K,) + shape)
        for k in range(K):
            for i in range(k + 1):
                out[k] += a[i] * b[k - i]
        return Jet(out)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if not isinstance(o, Jet):
            return Jet(self.c / np.asarray(o, dtype=float))
        a, b = self.c, o.c
        K = a.shape[0]
        shape = np.broadcast_shapes(a.shape[1:], b.shape[1:])
        out = np.zeros((K,) + shape)
        for k in range(K):
            acc = a[k] - sum((b[i] * out[k - i] for i in range(1, k + 1)), np.zeros(shape))
            out[k] = acc / b[0]
        return Jet(out)

    def __rtruediv__(self, o):
        return Jet(self._other(o)) / self

    def __pow__(self, n):
        if isinstance(n, (int, np.integer)) and n >= 0:
            out = Jet.const(np.ones(self.c.shape[1:]), self.order)
            for _ in range(int(n)):
                out = out * self
            return out
        return NotImplemented

    def derivative(self):
        """d/ds, same order (top coefficient 0)."""
        c = np.zeros_like(self.c)
        k = np.arange(1, self.c.shape[0]).reshape((-1,) + (1,) * (self.c.ndim - 1))
        c[:-1] = self.c[1:] * k
        return Jet(c)

    def integral(self):
        """∫_0^s, same order (the top input coefficient drops out)."""
        c = np.zeros_like(self.c)
        k = np.arange(1, self.c.shape[0]).reshape((-1,) + (1,) * (self.c.ndim - 1))
        c[1:] = self.c[:-1] / k
        return Jet(c)

    def atan(self):
        """arctan of the series: atan(v)' = v' / (1 + v²)."""
        d = self.derivative() / (1.0 + self * self)
        out = d.integral()
        out.c[0] = np.arctan(self.c[0])
        return out

    def derivatives(self):
        """``∂^k/∂s^k`` at s = 0, k = 0..K: ``k! c_k``."""
        f = np.array([math.factorial(k) for k in range(self.c.shape[0])], dtype=float)
        return self.c * f.reshape((-1,) + (1,) * (self.c.ndim - 1))


def _as_jet(v, order, shape):
    if isinstance(v, Jet):
        if v.c.shape[1:] != shape:
            return Jet(np.broadcast_to(v.c, (order + 1,) + shape).copy())
        return v
    return Jet.const(np.broadcast_to(np.asarray(v, dtype=float), shape), order)


def _inv3(m):
    """Inverse (row-major entries) of a 3x3 matrix of jets or arrays, by cofactors."""
    a, b, c, d, e, f, g, h, i = m
    A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
    det = a * A + b * B + c * C
    inv = 1.0 / det
    return [A * inv, (c * h - b * i) * inv, (b * f - c * e) * inv,
            B * inv, (a * i - c * g) * inv, (c * d - a * f) * inv,
            C * inv, (b * g - a * h) * inv, (a * e - b * d) * inv]


def _mv(Mi, v):
    return [Mi[3 * r] * v[0] + Mi[3 * r + 1] * v[1] + Mi[3 * r + 2] * v[2] for r in range(3)]


# =============================================================================================
# Exact brackets ad_Y^k Z via jets
# =============================================================================================


def _sigma_jet(u: Jet, p: HawkmothParams) -> Jet:
    if p.sign_mode == "exact":
        return Jet.const(np.sign(u.c[0]), u.order)
    return (2.0 / math.pi) * (p.n * u).atan()


def _pullback_jets(x, p, order):
    """Taylor series in s of the pullback F(x, s) (list of 6 Jets), exact to ``order``."""
    K = order
    shape = x.shape[:-1]
    th = x[..., 2] + p.beta_b
    atoms = (np.sin(x[..., 1]), np.cos(x[..., 1]), np.sin(th), np.cos(th))
    v0 = [Jet.const(x[..., i], K) for i in (3, 4, 5)]
    flier = HawkmothFlier(p)

    def kernel(v, derivatives):
        sig = _sigma_jet(v[1], p)
        ent = flier.eom_terms(*atoms, v[0], v[1], v[2], sig, derivatives=derivatives)
        return [_as_jet(e, K, shape) for e in ent]

    def y_of(ent):
        Mi = _inv3(ent[:9])
        return Mi, [Mi[1], Mi[4], Mi[7]]

    v = list(v0)
    for _ in range(K):  # Picard: each pass fixes one more coefficient of v(s)
        _, y = y_of(kernel(v, False))
        v = [v0[i] + y[i].integral() for i in range(3)]
    ent = kernel(v, True)
    Mi, y = y_of(ent)
    a = _mv(Mi, ent[9:12])
    # ∂y/∂q at fixed σ: −M⁻¹ (∂M/∂q) y, q ∈ (φ, θ); blocks of 12 per variable (φ first).
    dy = []
    for blk in (1, 2):
        dM = ent[12 * blk: 12 * blk + 9]
        dy.append([-e for e in _mv(Mi, _mv(dM, y))])
    g = y[1]
    g0, y1_0, y3_0 = g.c[0], y[0].c[0], y[2].c[0]
    # ∂v(s)/∂q (derivation in _assemble_pullback): P = ∫ g_q / g, ∂φ̇/∂q = g P,
    # ∂v_k/∂q = ∫ (∂_q y_k − y_k g_q / g) + y_k P.
    Jq = [[None, None], [None, None], [None, None]]
    for j in range(2):
        gq_over_g = dy[j][1] / g
        P = gq_over_g.integral()
        Jq[1][j] = g * P
        Jq[0][j] = (dy[j][0] - y[0] * gq_over_g).integral() + y[0] * P
        Jq[2][j] = (dy[j][2] - y[2] * gq_over_g).integral() + y[2] * P
    qd = (v[1], v[2])  # q̇ components along φ and θ (the z column of J_q is zero)
    r = [a[k] - (Jq[k][0] * qd[0] + Jq[k][1] * qd[1]) for k in range(3)]
    b_p = r[1] * (g0 / g)
    b_w = r[0] - (y[0] - y1_0) * (b_p / g0)
    b_t = r[2] - (y[2] - y3_0) * (b_p / g0)
    return [v[0], v[1], v[2], b_w, b_p, b_t]


def brackets(x, p=None, order: int = 3):
    """Exact iterated brackets ``ad^k_Y Z(x)``, k = 0..order, shape ``(order + 1, ..., 6)``.

    ``ad_Y Z = [Y, Z] = (∂Z/∂x) Y − (∂Y/∂x) Z`` (paper convention) and ``ad^k_Y Z`` is the k-th
    s-derivative at s = 0 of the pullback ``F(x, s) = (Dφ^Y_s)⁻¹ Z(φ^Y_s(x))``; computed by
    Taylor-mode differentiation (:class:`Jet`), exact up to rounding.
    """
    p = _p(p)
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != 6:
        raise ValueError(f"x must have shape (..., 6), got {x.shape}")
    if not (isinstance(order, (int, np.integer)) and order >= 0):
        raise ValueError(f"order must be an integer >= 0, got {order!r}")
    if order == 0:
        return HawkmothFlier(p).drift(x)[None]
    F = _pullback_jets(x, p, int(order))
    return np.stack([f.derivatives() for f in F], axis=-1)


def truncated_coefficients(U1, U2, omega, k3: float = 3.0):
    """Cycle means ``c_k = ⟨Φ^k⟩/k!`` of the two-harmonic input (spec §8.1), with the third one's
    U1²U2 coefficient as a parameter: ``c3 = (k3 U1² U2 + 5 U2³)/(12 ω³)``; k3 = 3 is the exact
    value (:func:`analysis.voc_coefficients`), the paper prints 31. Returns (3, ...)."""
    U1, U2, w = (np.asarray(v, dtype=float) for v in (U1, U2, omega))
    c1 = U2 / w
    c2 = (U1**2 + 3.0 * U2**2) / (4.0 * w**2)
    c3 = (k3 * U1**2 * U2 + 5.0 * U2**3) / (12.0 * w**3)
    return np.stack(np.broadcast_arrays(c1, c2, c3))


def averaged_field_truncated(x, U1, U2, p=None, k3: float = 3.0, order: int = 3):
    """The paper's truncated averaged field (eq. 24), brackets exact (:func:`brackets`)."""
    p = _p(p)
    b = brackets(x, p, order)
    c = truncated_coefficients(U1, U2, p.omega, k3)
    out = b[0].copy()
    for k in range(1, order + 1):
        out = out + c[k - 1][..., None] * b[k]
    return out


# =============================================================================================
# Exact pullback and its average (u-parametrised Y-flow)
# =============================================================================================

_N_INTEGRANDS = 9  # 1/g, y_w/g, y_θ̇/g, g_q/g² (φ, θ), ∂_q(y_w/g) (φ, θ), ∂_q(y_θ̇/g) (φ, θ)


def _legendre(t, m):
    """P_0..P_m at t, shape (m + 1, *t.shape)."""
    P = np.empty((m + 1,) + t.shape)
    P[0] = 1.0
    if m >= 1:
        P[1] = t
    for l in range(1, m):
        P[l + 1] = ((2 * l + 1) * t * P[l] - l * P[l - 1]) / (l + 1)
    return P


class _FlowTables:
    """Per-state tables of the u-parametrised Y-flow integrals on graded Gauss–Legendre panels.

    For a batch of states (B,) with positions q: panels in u = φ̇ with breakpoints
    0, ±1/n, ±2/n, ±4/n, …, ±2^L/n; on each panel the nine integrands are represented by their
    degree-(m−1) Legendre interpolant at the m Gauss nodes, integrated analytically.
    """

    def __init__(self, x, p, u_max, order):
        self.p, self.m = p, order
        self.flier = HawkmothFlier(p)
        B = x.shape[0]
        n = p.n
        L = max(1, int(math.ceil(math.log2(max(u_max * n, 2.0)))))
        pos = 2.0 ** np.arange(L + 1) / n
        self.bps = np.concatenate([-pos[::-1], [0.0], pos])  # (2L+3,)
        self.i0 = L + 1  # index of the breakpoint u = 0
        P = self.bps.size - 1
        self.mid = 0.5 * (self.bps[1:] + self.bps[:-1])
        self.hw = 0.5 * (self.bps[1:] - self.bps[:-1])
        tk, wk = np.polynomial.legendre.leggauss(order)
        U = self.mid[:, None] + self.hw[:, None] * tk  # (P, m)
        sig = self.flier.stroke_sign(U)[0]
        xq = np.zeros((B, P, order, 6))
        xq[..., 1] = x[:, 1, None, None]
        xq[..., 2] = x[:, 2, None, None]
        xq[..., 4] = U
        G = self._integrands(xq, np.broadcast_to(sig, (B, P, order)))
        Pl = _legendre(tk, order - 1)  # (m, m): P_l(t_k)
        Wm = (wk[None, :] * Pl) * ((2 * np.arange(order) + 1) / 2.0)[:, None]  # (l, k)
        self.coef = np.einsum("lk,bpkg->bplg", Wm, G)  # (B, P, m, 9)
        full = 2.0 * self.hw[None, :, None] * self.coef[:, :, 0, :]  # ∫ over each panel
        cum = np.concatenate([np.zeros((B, 1, _N_INTEGRANDS)), np.cumsum(full, axis=1)], axis=1)
        self.C = cum - cum[:, self.i0: self.i0 + 1, :]  # ∫_0^{b_j}, (B, P+1, 9)

    def _integrands(self, xq, sig):
        y = self.flier.input_field(xq, sigma=sig)[..., 3:]
        dy = self.flier.input_field_jacobian(xq, sigma=sig)[..., 3:, 1:3]  # ∂y/∂(φ, θ) at fixed σ
        g = y[..., 1]
        gq = dy[..., 1, :]
        G = np.empty(xq.shape[:-1] + (_N_INTEGRANDS,))
        G[..., 0] = 1.0 / g
        G[..., 1] = y[..., 0] / g
        G[..., 2] = y[..., 2] / g
        G[..., 3:5] = gq / g[..., None] ** 2
        G[..., 5:7] = (dy[..., 0, :] * g[..., None] - y[..., 0, None] * gq) / g[..., None] ** 2
        G[..., 7:9] = (dy[..., 2, :] * g[..., None] - y[..., 2, None] * gq) / g[..., None] ** 2
        return G

    def panel_of(self, u):
        idx = np.searchsorted(self.bps, u, side="right") - 1
        return np.clip(idx, 0, self.bps.size - 2)

    def integrals(self, u, idx, which=slice(None)):
        """∫_0^u of the integrands, u and idx shaped (B, N); returns (B, N, k)."""
        B = u.shape[0]
        t = (u - self.mid[idx]) / self.hw[idx]
        m = self.m
        Pl = _legendre(t, m)  # (m+1, B, N)
        Q = np.empty((m,) + t.shape)
        Q[0] = t + 1.0
        for l in range(1, m):
            Q[l] = (Pl[l + 1] - Pl[l - 1]) / (2 * l + 1)
        cf = self.coef[np.arange(B)[:, None], idx][..., which]  # (B, N, m, k)
        part = np.einsum("lbn,bnlk->bnk", Q, cf) * self.hw[idx][..., None]
        return self.C[np.arange(B)[:, None], idx][..., which] + part

    def density(self, u, idx):
        """Interpolant of 1/g = ds/du at u (B, N)."""
        B = u.shape[0]
        t = (u - self.mid[idx]) / self.hw[idx]
        Pl = _legendre(t, self.m - 1)
        cf = self.coef[np.arange(B)[:, None], idx][..., 0]  # (B, N, m)
        return np.einsum("lbn,bnl->bn", Pl, cf)

    def solve_u(self, s, u0, idx, S0, n_iter=8):
        """u on panel ``idx`` with ∫_{u0}^u ds/du = s (Newton on the panel coordinate)."""
        lo, hi = self.bps[idx], self.bps[idx + 1]
        B = s.shape[0]
        Sb = self.C[np.arange(B)[:, None], idx, 0] - S0[:, None]
        Sb1 = self.C[np.arange(B)[:, None], idx + 1, 0] - S0[:, None]
        frac = np.clip((s - Sb) / np.where(Sb1 > Sb, Sb1 - Sb, 1.0), 0.0, 1.0)
        u = lo + frac * (hi - lo)
        for _ in range(n_iter):
            res = self.integrals(u, idx, slice(0, 1))[..., 0] - S0[:, None] - s
            u = np.clip(u - res / self.density(u, idx), lo, hi)
        return u


def _flow_extent(x, p, s_abs_max):
    """Bound on |u| reached by the Y-flow over |s| <= s_abs_max (g at σ = −1, 0, 1)."""
    xs = np.repeat(x[:, None, :], 3, axis=1)
    sig = np.broadcast_to(np.array([-1.0, 0.0, 1.0]), xs.shape[:-1])
    g = HawkmothFlier(p).input_field(xs, sigma=sig)[..., 4]
    return float(np.max(np.abs(x[:, 4]) + 1.25 * s_abs_max * np.max(np.abs(g), axis=1)) + 2.0 / p.n)


def _assemble_pullback(x, p, tab, u, idx):
    """F(x, s) at the flow points u (B, N) (each the φ̇ reached at the desired s).

    Derivation. Along the Y-flow q is constant and dv/ds = y(q, σ(φ̇)), g := y_φ̇ > 0, so with
    u = φ̇ as parameter: s(u) = ∫_{u0}^u du'/g, v_k(u) = v_k0 + ∫ y_k/g du' (k = w, θ̇). At fixed s:
    ∂u/∂u0 = g(u)/g(u0); ∂v_k/∂u0 = (y_k(u) − y_k(u0))/g(u0); ∂v_k/∂v_k0 = 1 (w, θ̇ do not enter
    y); ∂u/∂q = g(u) P, P = ∫ g_q/g² du'; ∂v_k/∂q = y_k(u) P + ∫ ∂_q(y_k/g) du'. With
    Dφ = [[I, 0], [J_q, J_v]]: F = (q̇(s), J_v⁻¹ (a(s) − J_q q̇(s))), a = acceleration part of Z.
    """
    B = x.shape[0]
    u0 = x[:, 4]
    idx0 = tab.panel_of(u0)[:, None]
    I0 = tab.integrals(u0[:, None], idx0)  # (B, 1, 9)
    D = tab.integrals(u, idx) - I0  # ∫_{u0}^{u}
    xs = np.empty(u.shape + (6,))
    xs[..., 0] = x[:, None, 0]
    xs[..., 1] = x[:, None, 1]
    xs[..., 2] = x[:, None, 2]
    xs[..., 3] = x[:, None, 3] + D[..., 1]
    xs[..., 4] = u
    xs[..., 5] = x[:, None, 5] + D[..., 2]
    flier = HawkmothFlier(p)
    Zs, Ys = flier.drift_and_input_field(xs)
    a, y = Zs[..., 3:], Ys[..., 3:]
    y0 = flier.input_field(x)[:, None, 3:]
    g, g0 = y[..., 1], y0[..., 1]
    Pq, R1, R3 = D[..., 3:5], D[..., 5:7], D[..., 7:9]
    Jq_w = y[..., 0, None] * Pq + R1
    Jq_p = g[..., None] * Pq
    Jq_t = y[..., 2, None] * Pq + R3
    qd = np.stack([xs[..., 4], xs[..., 5]], axis=-1)
    r_w = a[..., 0] - np.sum(Jq_w * qd, axis=-1)
    r_p = a[..., 1] - np.sum(Jq_p * qd, axis=-1)
    r_t = a[..., 2] - np.sum(Jq_t * qd, axis=-1)
    b_p = r_p * g0 / g
    b_w = r_w - (y[..., 0] - y0[..., 0]) / g0 * b_p
    b_t = r_t - (y[..., 2] - y0[..., 2]) / g0 * b_p
    return np.stack([xs[..., 3], xs[..., 4], xs[..., 5], b_w, b_p, b_t], axis=-1)


def _flatten(x, *args):
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != 6:
        raise ValueError(f"x must have shape (..., 6), got {x.shape}")
    shape = np.broadcast_shapes(x.shape[:-1], *(np.shape(a) for a in args))
    xb = np.broadcast_to(x, shape + (6,)).reshape(-1, 6)
    rest = [np.broadcast_to(np.asarray(a, dtype=float), shape).reshape(-1) for a in args]
    return shape, xb, rest


def pullback_exact(x, s, p=None, order: int = 16):
    """Exact pullback ``F(x, s) = (Dφ^Y_s)⁻¹ Z(φ^Y_s(x))``; ``x (..., 6)``, ``s`` broadcastable
    to ``x.shape[:-1]``; returns (..., 6)."""
    p = _p(p)
    shape, xb, (sb,) = _flatten(x, s)
    u_max = _flow_extent(xb, p, float(np.max(np.abs(sb))) if sb.size else 0.0)
    tab = _FlowTables(xb, p, u_max, order)
    S0 = tab.integrals(xb[:, 4:5], tab.panel_of(xb[:, 4])[:, None], slice(0, 1))[:, 0, 0]
    Sb = tab.C[..., 0] - S0[:, None]  # s at the breakpoints, increasing
    idx = np.clip(np.array([np.searchsorted(Sb[b], sb[b], side="right") - 1 for b in range(xb.shape[0])]),
                  0, tab.bps.size - 2)
    u = tab.solve_u(sb[:, None], xb[:, 4], idx[:, None], S0)
    F = _assemble_pullback(xb, p, tab, u, idx[:, None])[:, 0]
    return F.reshape(shape + (6,))


def averaged_field_exact(x, U1, U2, p=None, order_u: int = 16, order_theta: int = 12):
    """Exact VOC-averaged field ``F̄(x; U1, U2)`` (spec §8.3), batched.

    ``x (..., 6)``; ``U1, U2`` [N m] broadcastable to ``x.shape[:-1]``. See the module
    docstring for the method (u-parametrised Y-flow, graded Gauss–Legendre in the cycle phase).
    """
    p = _p(p)
    shape, xb, (U1b, U2b) = _flatten(x, U1, U2)
    w = p.omega
    a = np.hypot(U1b, U2b) / w
    c = U2b / w
    if np.any(a <= 0):
        raise ValueError("averaged_field_exact needs a non-zero torque amplitude")
    u_max = _flow_extent(xb, p, float(np.max(np.abs(c) + a)))
    for _ in range(3):
        tab = _FlowTables(xb, p, u_max, order_u)
        S0 = tab.integrals(xb[:, 4:5], tab.panel_of(xb[:, 4])[:, None], slice(0, 1))[:, 0, 0]
        xi = (tab.C[..., 0] - S0[:, None] - c[:, None]) / a[:, None]  # (B, P+1)
        if np.all(xi[:, 0] <= -1.0) and np.all(xi[:, -1] >= 1.0):
            break
        u_max *= 2.0
    else:  # pragma: no cover - the flow extent bound is generous
        raise RuntimeError("Y-flow tables do not cover the stroke")
    th_b = np.arcsin(np.clip(xi, -1.0, 1.0))  # ϑ-panel j is the image of u-panel j
    tk, wk = np.polynomial.legendre.leggauss(order_theta)
    mid = 0.5 * (th_b[:, 1:] + th_b[:, :-1])
    hw = 0.5 * (th_b[:, 1:] - th_b[:, :-1])
    th = (mid[..., None] + hw[..., None] * tk).reshape(xb.shape[0], -1)  # (B, N)
    wt = (hw[..., None] * wk).reshape(xb.shape[0], -1)
    P = th_b.shape[1] - 1
    idx = np.broadcast_to(np.repeat(np.arange(P), order_theta)[None, :], th.shape)
    s = c[:, None] + a[:, None] * np.sin(th)
    u = tab.solve_u(s, xb[:, 4], idx, S0)
    F = _assemble_pullback(xb, p, tab, u, idx)
    Fbar = np.einsum("bn,bnk->bk", wt, F) / math.pi
    return Fbar.reshape(shape + (6,))


# =============================================================================================
# Averaged trim, Jacobians, eigenvalues
# =============================================================================================


def mode_structure(values, discrete: bool = False, tol: float = 1e-6) -> dict:
    """Classify eigenvalues (``discrete=False``) or Floquet multipliers (``True``).

    Returns counts ``unstable_oscillatory_pairs``, ``stable_oscillatory_pairs``, ``stable_real``,
    ``unstable_real`` and ``structural`` (eigenvalue 0 / multiplier 1 within ``tol``).
    """
    v = np.asarray(values, dtype=complex)
    out = dict(unstable_oscillatory_pairs=0, stable_oscillatory_pairs=0, stable_real=0,
               unstable_real=0, structural=0)
    for z in v:
        if (abs(z - 1) if discrete else abs(z)) < tol:
            out["structural"] += 1
            continue
        unstable = abs(z) > 1 if discrete else z.real > 0
        if abs(z.imag) > tol:
            if z.imag > 0:
                out["unstable_oscillatory_pairs" if unstable else "stable_oscillatory_pairs"] += 1
        else:
            out["unstable_real" if unstable else "stable_real"] += 1
    return out


def unstable_pair(values, discrete: bool = False):
    """The member with Im > 0 of the most unstable complex pair (None if none)."""
    v = np.asarray(values, dtype=complex)
    c = v[v.imag > 1e-9]
    if c.size == 0:
        return None
    key = np.abs(c) if discrete else c.real
    return complex(c[np.argmax(key)])


def heave_mode(values, discrete: bool = False, tol: float = 1e-6):
    """The real, non-structural mode (heave subsidence); None if there is not exactly one."""
    v = np.asarray(values, dtype=complex)
    struct = np.abs(v - 1) < tol if discrete else np.abs(v) < tol
    real = (np.abs(v.imag) <= tol) & ~struct
    return float(v[real][0].real) if np.sum(real) == 1 else None


@dataclass
class AveragedAnalysis:
    """Averaged trim and linearisation (spec §8.4).

    Attributes
    ----------
    method : {"exact", "truncated"}
    gauge : {"U2=0", "U2", "paper", "point"}
        ``"point"``: no trim, the linearisation at a given point (:func:`averaged_at`).
    success : bool
    message : str
    x : ndarray (6,)
        Trim state x̄.
    U1, U2 : float
        Trim torque amplitudes [N m]; ``U_R_over_U_dagger`` their resultant over U†.
    A, B : ndarray (6, 6), (6, 2)
        ∂F̄/∂x and ∂F̄/∂(U1, U2) at the trim.
    Ad, Ac : ndarray (6, 6)
        ∂Z/∂x at the trim (paper eq. 28) and A − A_d.
    eigenvalues : ndarray (6,), complex
        Sorted by decreasing real part.
    residual : ndarray
        F̄ at the trim (all six rows).
    """

    method: str
    gauge: str
    success: bool
    message: str
    x: np.ndarray
    U1: float
    U2: float
    U_R_over_U_dagger: float
    A: np.ndarray
    B: np.ndarray
    Ad: np.ndarray
    Ac: np.ndarray
    eigenvalues: np.ndarray
    residual: np.ndarray
    k3: float = 3.0

    @property
    def A63(self) -> float:
        return float(self.A[5, 2])

    @property
    def Ad63(self) -> float:
        return float(self.Ad[5, 2])

    @property
    def Ac63(self) -> float:
        return float(self.Ac[5, 2])

    @property
    def modes(self) -> dict:
        return mode_structure(self.eigenvalues)

    def as_dict(self) -> dict:
        return dict(
            method=self.method, gauge=self.gauge, success=self.success, message=self.message,
            trim=dict(state=self.x, phi_bar_deg=math.degrees(self.x[1]), U1=self.U1, U2=self.U2,
                      U_R_over_U_dagger=self.U_R_over_U_dagger),
            A=self.A, B=self.B, Ad=self.Ad, Ac=self.Ac, eigenvalues=self.eigenvalues,
            A63=self.A63, Ad63=self.Ad63, Ac63=self.Ac63, residual=self.residual, k3=self.k3,
            modes=self.modes,
        )


def _fbar(p, method, k3):
    if method == "exact":
        return lambda x, u: averaged_field_exact(x, u[..., 0], u[..., 1], p)
    if method == "truncated":
        return lambda x, u: averaged_field_truncated(x, u[..., 0], u[..., 1], p, k3=k3)
    raise ValueError(f"method must be 'exact' or 'truncated', got {method!r}")


def averaged_analysis(p=None, method: str = "exact", gauge: str = "U2=0", U2=None,
                      k3: float = 3.0, x_guess=None, U_guess=None) -> AveragedAnalysis:
    """Trim of the averaged field and its linearisation (spec §8.4).

    Parameters
    ----------
    p : HawkmothParams or None
    method : {"exact", "truncated"}
        :func:`averaged_field_exact` or the paper's truncated series.
    gauge : {"U2=0", "U2", "paper"}
        ``"U2=0"``: pure cosine; unknowns φ̄, θ̄, w̄, φ̇̄, θ̇̄, U1, all six rows, z̄ = 0.
        ``"U2"``: the same with U2 fixed at ``U2`` [N m]. ``"paper"``: θ̄ = 0 and all averaged
        velocities 0, unknowns φ̄, U1, U2, rows 4–6 (the paper's eq. 25).
    k3 : float
        U1²U2 coefficient of the third VOC coefficient (truncated method only).
    """
    p = _p(p)
    Ud = p.U_dagger
    fbar = _fbar(p, method, k3)
    x0 = np.zeros(6) if x_guess is None else np.asarray(x_guess, float).copy()
    rs = np.array([0.01, 1.0, 1.0, 1.0, 100.0, 100.0])  # residual scales (m/s, rad/s, ·/s²)
    if gauge in ("U2=0", "U2"):
        u2 = 0.0 if gauge == "U2=0" else float(U2)
        u0 = np.array([Ud, u2]) if U_guess is None else np.array([U_guess[0], u2], float)
        sol = _trim(fbar, x0, u0, fixed={0: 0.0}, free_inputs=[0],
                    x_scale=[0.1, 0.1, 0.01, 1.0, 1.0, Ud], residual_scale=rs, eps=None,
                    residual_tol=1e-8, tol=1e-13)
    elif gauge == "paper":
        u0 = np.array([Ud, 0.0]) if U_guess is None else np.asarray(U_guess, float)
        sol = _trim(fbar, x0, u0, fixed={0: 0.0, 2: 0.0, 3: 0.0, 4: 0.0, 5: 0.0}, free_states=[1],
                    free_inputs=[0, 1], rows=[3, 4, 5], x_scale=[0.1, Ud, Ud],
                    residual_scale=rs[3:], residual_tol=1e-8, tol=1e-13)
    else:
        raise ValueError(f"gauge must be 'U2=0', 'U2' or 'paper', got {gauge!r}")
    xt, ut = np.asarray(sol.x, float), np.asarray(sol.u, float)
    eps = np.concatenate([FD_STEPS, [1e-6 * Ud, 1e-6 * Ud]])
    A, B = _linearize(fbar, xt, ut, eps=eps)
    Ad = HawkmothFlier(p).drift_jacobian(xt)
    res = fbar(xt, ut)
    ev = np.linalg.eigvals(A).astype(complex)
    ev = ev[np.lexsort((-ev.imag, -ev.real))]
    return AveragedAnalysis(
        method=method, gauge=gauge, success=bool(sol.success), message=str(sol.message), x=xt,
        U1=float(ut[0]), U2=float(ut[1]), U_R_over_U_dagger=float(np.hypot(*ut) / Ud), A=A, B=B,
        Ad=Ad, Ac=A - Ad, eigenvalues=ev, residual=res, k3=k3,
    )


def A63_at(p, x, U1, U2, method="exact", k3=3.0) -> float:
    """Pitch stiffness ∂F̄_θ̇/∂θ at a given (x, U1, U2) (no re-trim), by central differences."""
    p = _p(p)
    h = FD_STEPS[2]
    xs = np.array([x, x], float)
    xs[0, 2] += h
    xs[1, 2] -= h
    F = _fbar(p, method, k3)(xs, np.array([U1, U2], float))
    return float((F[0, 5] - F[1, 5]) / (2 * h))


# =============================================================================================
# Hover periodic orbit: shooting + Floquet
# =============================================================================================


def high_frequency_params(p=None, factor: float = 10.0) -> HawkmothParams:
    """``p`` at ``factor`` × the flapping frequency, with n held at its 1× value.

    n (spec §7.3) is defined from the flap-velocity range, which at fixed U/U† does not change
    with ω (U† ∝ ω); the default formula uses Φω with the documented Φ, which would shrink n by
    the factor. Holding n makes the averaged field exactly frequency-invariant (spec §8.4).
    """
    p = _p(p)
    return dataclasses.replace(p, f_hz=p.f_hz * factor, n_smooth=p.n)


def _flap_guess(p, U2, lift_margin=1.06):
    """Orbit guess from the flap equation alone (body at rest, spec §9.1), solved by harmonic
    balance instead of a 30-cycle spin-up: I_F φ̈ + k_d φ̇|φ̇| = τ with the describing-function
    damping c = (8/3π) k_d A, the flap-rate amplitude A set by the lift balance times a margin
    (the orbit needs ~6 % more than √(2g/k_L): negative lifting). k_d is read off the model.

    Returns (x0, U1) for τ = U1 cos ωt + U2 sin ωt.
    """
    w = p.omega
    A = lift_margin * p.flap_rate_balance
    acc = HawkmothFlier(p).f(0.0, np.array([0.0, 0.0, 0.0, 0.0, A, 0.0]), (0.0, 0.0))[4]
    c = (8.0 / (3.0 * math.pi)) * max(-acc * p.I_F / A**2, 0.0) * A
    Z = complex(c, p.I_F * w)  # flap impedance: τ̂ = Z φ̇̂
    UR = A * abs(Z)
    U2 = float(np.clip(U2, -0.99 * UR, 0.99 * UR))
    U1 = math.sqrt(UR**2 - U2**2)
    V = complex(U1, -U2) / Z  # τ = Re((U1 − i U2) e^{iωt})
    return np.array([0.0, (V / (1j * w)).real, 0.0, 0.0, V.real, 0.0]), U1


def _torques(U1, U2):
    """Flier inputs u = (U1, U2) [N m], shape ``U1.shape + (2,)``."""
    U1 = np.asarray(U1, dtype=float)
    u = np.empty(U1.shape + (2,))
    u[..., 0] = U1
    u[..., 1] = U2
    return u


def hover_orbit(p=None, U2=None, n_steps: int = 480, x_guess=None, U1_guess=None,
                n_segments: int = 1, tol: float = 1e-10, max_iter: int = 30, mods=None):
    """Hover periodic orbit of the full time-periodic model, U1 free, U2 fixed (the gauge).

    Single (or multiple) shooting with RK4 (``n_steps`` per period), Levenberg–Marquardt,
    finite-difference state-transition matrices with U1 riding along in the same batched
    integration, z(0) = 0 fixed (z is ignorable). Floquet data are in the result.

    Parameters
    ----------
    p : HawkmothParams or None
    U2 : float or None
        Fixed sine amplitude [N m]; None → 0.07 U† (the paper's eq. 29 gauge). Only
        U_R = √(U1² + U2²) and the multipliers are physical (time-shift invariance).
    n_steps : int
        RK4 steps per period.
    x_guess, U1_guess : optional
        Initial guess (default: harmonic balance of the flap equation, :func:`_flap_guess`).
    mods : Mods or None
        Body mass / pitch-inertia scales (:class:`~flapenv.models.protocol.Mods`) of a
        randomised animal, as the environments apply them.

    Returns
    -------
    analysis.ShootingResult
        ``theta[0]`` = U1 [N m]; extra attributes ``U1``, ``U2``, ``U_R_over_U_dagger``.
    """
    p = _p(p)
    Ud = p.U_dagger
    U2 = 0.07 * Ud if U2 is None else float(U2)
    if x_guess is None or U1_guess is None:
        xg, U1g = _flap_guess(p, U2)
        x_guess = xg if x_guess is None else x_guess
        U1_guess = U1g if U1_guess is None else U1_guess

    # the shooting's parameter is the input array u = (U1 per member, U2), built once per theta
    res = shoot(
        FlierField(HawkmothFlier(p), mods=mods).f, p.period, x_guess, n_segments=n_segments, n_steps=n_steps, jac="fd",
        theta0=[U1_guess], make_p=lambda th: _torques(th[..., 0], U2), conditions=[FixedCondition(0, 0.0)],
        scale=SCALE, theta_scale=[Ud], batched_theta=True, tol=tol, max_iter=max_iter,
    )
    res.U1 = float(res.theta[0])
    res.U2 = U2
    res.U_R_over_U_dagger = float(math.hypot(res.U1, U2) / Ud)
    return res


def orbit_time_shift(res, p, U2_new):
    """Guess for the orbit in another gauge: the same orbit shifted in time (U_R kept)."""
    U1, U2 = res.U1, res.U2
    UR = math.hypot(U1, U2)
    if abs(U2_new) > UR:
        raise ValueError("|U2_new| must not exceed U_R")
    psi, psi_new = math.atan2(U2, U1), math.asin(U2_new / UR)
    dt = ((psi - psi_new) / p.omega) % p.period  # x_new(t) = x(t + dt)
    x = np.array([np.interp(dt, res.t - res.t[0], res.x[:, i]) for i in range(6)])
    x[0] = 0.0
    return x, UR * math.cos(psi_new)


def hover_orbit_reference(p=None, U2=None, x_guess=None, U1_guess=None, rtol: float = 1e-12,
                          tol: float = 1e-11, max_iter: int = 8):
    """Adaptive reference for :func:`hover_orbit`: Newton shooting with DOP853 (scipy) on the
    state, the variational equations and ∂x/∂U1 (exact Jacobians of the model).

    Returns an :class:`scipy.optimize.OptimizeResult` with ``success``, ``message``, ``x0``,
    ``U1``, ``U2``, ``U_R_over_U_dagger``, ``monodromy``, ``multipliers`` (sorted by decreasing
    modulus), ``exponents``, ``nit``, ``nfev``. Start it from a converged RK4 orbit.
    """
    p = _p(p)
    Ud, T, w = p.U_dagger, p.period, p.omega
    U2 = 0.07 * Ud if U2 is None else float(U2)
    if x_guess is None or U1_guess is None:
        r = hover_orbit(p, U2)
        x_guess, U1_guess = r.x0, r.U1
    x0 = np.asarray(x_guess, float).copy()
    x0[0] = 0.0
    U1 = float(U1_guess)
    atol = np.concatenate([1e-13 * SCALE, np.full(36, 1e-13), np.full(6, 1e-13 / Ud)])
    flier = HawkmothFlier(p)

    def flow(x0, U1):
        u = np.array([U1, U2])

        def rhs(t, y):
            fx, J, Yx = flier.f_dfdx_and_input_field(t, y[:6], u)
            out = np.empty(48)
            out[:6] = fx
            out[6:42] = (J @ y[6:42].reshape(6, 6)).ravel()
            out[42:] = J @ y[42:] + Yx * math.cos(w * t)
            return out

        y0 = np.concatenate([x0, np.eye(6).ravel(), np.zeros(6)])
        sol = solve_ivp(rhs, (0.0, T), y0, method="DOP853", rtol=rtol, atol=atol)
        yT = sol.y[:, -1]
        return yT[:6], yT[6:42].reshape(6, 6), yT[42:], sol.nfev, sol.success and np.all(np.isfinite(yT))

    nfev, status, msg = 0, 1, f"iteration limit ({max_iter})"
    Phi = np.full((6, 6), np.nan)
    for it in range(max_iter + 1):
        xT, Phi_new, dU, nf, ok = flow(x0, U1)
        nfev += nf
        if not ok:
            status, msg = 3, "DOP853 integration failed or produced non-finite values"
            break
        Phi = Phi_new
        R = xT - x0
        err = float(np.max(np.abs(R / SCALE)))
        if err < tol:
            status, msg = 0, f"converged: max|E| = {err:.2e} < tol = {tol:.0e}"
            break
        if it == max_iter:
            break
        J = np.column_stack([(Phi - np.eye(6))[:, 1:], dU])
        try:
            dz = np.linalg.solve(J, -R)
        except np.linalg.LinAlgError:
            status, msg = 2, "singular Newton matrix"
            break
        x0[1:] += dz[:5]
        U1 += dz[5]
    if not np.all(np.isfinite(Phi)):
        return OptimizeResult(success=False, status=status, message=msg, x0=x0, U1=U1, U2=U2,
                              U_R_over_U_dagger=math.hypot(U1, U2) / Ud, nit=it, nfev=nfev, rtol=rtol)
    mu = np.linalg.eigvals(Phi)
    mu = mu[np.lexsort((-mu.imag, -np.abs(mu)))]
    expo = (np.log(np.abs(mu)) + 1j * np.angle(mu)) / T
    return OptimizeResult(
        success=status == 0, status=status, message=msg, x0=x0, U1=U1, U2=U2,
        U_R_over_U_dagger=math.hypot(U1, U2) / Ud, monodromy=Phi, multipliers=mu, exponents=expo,
        nit=it, nfev=nfev, rtol=rtol,
    )


def rk4_convergence(p=None, steps=(240, 480, 960, 1920), U2: float = 0.0, base=None):
    """RK4 hover orbits at several step counts (each continued from ``base``, default the
    480-step orbit): list of dicts with n_steps, success, U_R_over_U_dagger, multipliers."""
    p = _p(p)
    base = base if base is not None else hover_orbit(p, U2=U2)
    out = []
    for n in steps:
        r = hover_orbit(p, U2=U2, n_steps=int(n), x_guess=base.x0, U1_guess=base.U1)
        out.append(dict(n_steps=int(n), success=bool(r.success), nit=int(r.nit),
                        U_R_over_U_dagger=r.U_R_over_U_dagger, multipliers=r.multipliers))
    return out


def hover_trim_cycle(p=None, n_steps: int = 480):
    """The hover trim cycle for the environments (:class:`flapenv.cycles.TrimCycle`).

    Gauge **U2 = 0**: the torque is the pure cosine τ = U1 cos ωt (U1 = U_R), so the env's trim
    input is ``{"U1": U_R, "U2": 0.0}`` [N m]. The orbit is solved by single shooting on the
    RK4 grid of ``n_steps`` steps per period (default 480; pass the grid the environment steps
    on, ``flapenv.trimming.GRID_STEPS["hawkmoth"]``), so a flier started on the cycle with zero action
    stays on it to the shooting residual (~1e-10). The multipliers are those of the discrete RK4
    map on that grid (what the environment experiences); they differ from the adaptive
    reference by ~1e-3 (docs/hawkmoth.md, "RK4 convergence").
    """
    from flapenv.cycles import TrimCycle, params_record

    p = _p(p)
    res = hover_orbit(p, U2=0.0, n_steps=n_steps, n_segments=1)
    if not res.success:
        raise RuntimeError(f"hawkmoth hover trim did not converge: {res.message}")
    meta = dict(
        model="flapenv.models.hawkmoth", params=params_record(p), U_dagger=p.U_dagger,
        U_R_over_U_dagger=res.U_R_over_U_dagger, gauge="U2 = 0 (pure cosine torque)",
        integrator="RK4 fixed step", solver="analysis.shoot (LM, FD STM, U1 free, z(0) = 0)",
        tol=1e-10,
    )
    return TrimCycle.from_shooting("hawkmoth", res, {"U1": res.U1, "U2": 0.0}, meta)


# =============================================================================================
# Single body (spec §8.5)
# =============================================================================================


def single_body_jacobian(p=None, phi_mean: float = 0.0, n_samples: int = 4096):
    """Direct-averaged Jacobian of the servo-driven single-body model at θ = w = θ̇ = 0.

    x_sb = [θ, w, θ̇]; the exact Jacobian :meth:`HawkmothFlier.single_body_dfdx` is
    averaged over one cycle by the periodic rectangle rule (its integrand is continuous: the
    stroke-sign factors appear as σφ̇ = |φ̇|). The pitch-stiffness entry (3, 1) is identically
    zero pointwise in time (at w = θ̇ = 0 the aerodynamic pitch moment does not depend on θ),
    hence exactly 0.0.
    """
    p = _p(p)
    t = p.period * np.arange(n_samples) / n_samples
    J = HawkmothFlier(p).single_body_dfdx(t, np.zeros((n_samples, 3)), phi_mean=phi_mean)
    return J.mean(axis=0)


# =============================================================================================
# Sensitivity to the spec's [CHOICE]s
# =============================================================================================


def choice_alternatives(p=None):
    """Alternatives to each [CHOICE] of the spec: list of (label, {field: value})."""
    p = _p(p)
    return [
        ("default", {}),
        ("k = 0.75 c̄ (hinge at x̂0 = 0.25)", {"k": 0.75 * p.c_bar}),
        ("d̂ = 0.25", {"d_hat": 0.25}),
        ("n = 18.24 s (1 % of full span)", {"n_smooth": p.n / 2}),
        ("n = 73 s", {"n_smooth": 2 * p.n}),
        ("ρ = 1.20 kg/m³", {"rho": 1.20}),
        ("m_w = 0.057 m_b (pair)", {"wing_mass_fraction": 0.057}),
        ("C_Lα: AR = 2R²/S (4.45)", {"ar_convention": "full"}),
        ("sign_My = +1 (paper App. B)", {"sign_My": 1}),
    ]


def sensitivity(p=None, progress=None, base_orbit=None, n_steps: int = 240, rtol: float = 1e-9):
    """Unstable pair (exact averaged eigenvalue, Floquet multiplier and exponent) for each
    [CHOICE] alternative (:func:`choice_alternatives`), θ-row variant of ``p``.

    Floquet data come from the adaptive DOP853 Newton (:func:`hover_orbit_reference`, ``rtol``),
    started from a coarse RK4 orbit (``n_steps`` per period, U2 = 0 gauge, continued from the
    default orbit ``base_orbit``). RK4 multipliers are not used here: at 480 steps they can be off
    by up to ~0.2 when a stroke reversal falls unluckily on the grid (docs/hawkmoth.md).
    Returns a list of dicts.
    """
    p = _p(p)
    base = base_orbit if base_orbit is not None else hover_orbit(p, U2=0.0, n_steps=n_steps, tol=1e-7)
    rows = []
    items = choice_alternatives(p)
    it = progress(items) if progress is not None else items
    for label, change in it:
        q = dataclasses.replace(p, **change)
        row = dict(choice=label, change=change, U_dagger=q.U_dagger, C_L_alpha=q.C_La)
        av = averaged_analysis(q, "exact", "U2=0")
        row.update(avg_success=av.success, avg_unstable=unstable_pair(av.eigenvalues),
                   avg_modes=av.modes, A63=av.A63, avg_U_R=av.U_R_over_U_dagger,
                   avg_heave=heave_mode(av.eigenvalues))
        scale = q.U_dagger / p.U_dagger
        orb = hover_orbit(q, U2=0.0, n_steps=n_steps, x_guess=base.x0, U1_guess=base.U1 * scale, tol=1e-7)
        if not orb.success:
            orb = hover_orbit(q, U2=0.0, n_steps=n_steps, tol=1e-7)
        ref = hover_orbit_reference(q, U2=0.0, x_guess=orb.x0, U1_guess=orb.U1, rtol=rtol, tol=1e-8)
        mult = ref.multipliers
        mu = unstable_pair(mult, discrete=True)
        row.update(floq_success=bool(ref.success), U_R=ref.U_R_over_U_dagger, floq_unstable=mu,
                   floq_heave=heave_mode(mult, discrete=True),
                   floq_modes=mode_structure(mult, discrete=True),
                   floq_exponent=None if mu is None else complex(np.log(abs(mu)) + 1j * np.angle(mu)) / q.period)
        rows.append(row)
    return rows


# =============================================================================================
# The paper's printed numbers (docs/reproduction.md, "The paper's printed numbers")
# =============================================================================================

#: Where the paper's eq. 26 is printed: its averaged trim (eq. 25: U1 = 0.97 U†, U2 = 0.24 U†,
#: φ̄ = 7.12°) with θ̄ = w̄ = θ̇̄ = 0 and the averaged flap rate φ̇̄ = −U2 / (ω I_F) that makes
#: the cycle-mean flap velocity zero (the VOC flow adds ⟨Φ(t)⟩ / I_F = U2 / (ω I_F)).
PAPER_POINT = dict(U1_over_U_dagger=0.97, U2_over_U_dagger=0.24, phi_bar_deg=7.12)

#: The six settings of :meth:`HawkmothParams.paper_as_printed`: (label, field).
PAPER_AS_PRINTED_ITEMS = (
    ("sign_My = +1", "sign_My"),
    ("k = 0.44 c̄", "k"),
    ("d̂ = 0", "d_hat"),
    ("m_w = 0.057 m_b (pair)", "wing_mass_fraction"),
    ("κ_θ = 2", "kappa_theta"),
    ("κ_D = 1/8", "kappa_D"),
)


def paper_point(p=None):
    """The paper's printed point for ``p``: ``(x̄ (6,), (U1, U2))`` (:data:`PAPER_POINT`)."""
    p = _p(p)
    Ud = p.U_dagger
    U1, U2 = PAPER_POINT["U1_over_U_dagger"] * Ud, PAPER_POINT["U2_over_U_dagger"] * Ud
    x = np.array([0.0, math.radians(PAPER_POINT["phi_bar_deg"]), 0.0, 0.0, -U2 / (p.omega * p.I_F), 0.0])
    return x, (U1, U2)


def averaged_at(p, x, U1, U2, method: str = "exact", k3: float = 3.0) -> AveragedAnalysis:
    """The averaged field's linearisation at a given point (x̄, U1, U2), no trim (``gauge =
    "point"``; ``residual`` is F̄ there, not zero in general). Same differences as
    :func:`averaged_analysis`."""
    p = _p(p)
    Ud = p.U_dagger
    fbar = _fbar(p, method, k3)
    xt, ut = np.asarray(x, float), np.array([U1, U2], float)
    eps = np.concatenate([FD_STEPS, [1e-6 * Ud, 1e-6 * Ud]])
    A, B = _linearize(fbar, xt, ut, eps=eps)
    Ad = HawkmothFlier(p).drift_jacobian(xt)
    ev = np.linalg.eigvals(A).astype(complex)
    ev = ev[np.lexsort((-ev.imag, -ev.real))]
    return AveragedAnalysis(
        method=method, gauge="point", success=True, message="linearised at the given point (no trim)",
        x=xt, U1=float(U1), U2=float(U2), U_R_over_U_dagger=float(np.hypot(U1, U2) / Ud), A=A, B=B,
        Ad=Ad, Ac=A - Ad, eigenvalues=ev, residual=fbar(xt, ut), k3=k3,
    )


def paper_printed_analysis(p=None, method: str = "exact", k3: float = 3.0) -> AveragedAnalysis:
    """:func:`averaged_at` the paper's printed point (:func:`paper_point`)."""
    x, (U1, U2) = paper_point(p)
    return averaged_at(p, x, U1, U2, method=method, k3=k3)


def _printed_summary(q, reference: bool):
    """Averaged (printed point) and shooting (1×, U2 = 0.07 U†; 10×, U2 = 0) numbers of ``q``."""
    av = paper_printed_analysis(q)
    orb = hover_orbit(q, U2=0.07 * q.U_dagger)
    hq = high_frequency_params(q)
    hf = hover_orbit(hq, U2=0.0)
    out = dict(
        averaged=av, orbit=orb, high_frequency=hf,
        avg_unstable=unstable_pair(av.eigenvalues), avg_heave=heave_mode(av.eigenvalues),
        U_R=orb.U_R_over_U_dagger, mu_unstable=unstable_pair(orb.floquet.multipliers, True),
        mu_heave=heave_mode(orb.floquet.multipliers, True),
        hf_U_R=hf.U_R_over_U_dagger, hf_mu_unstable=unstable_pair(hf.floquet.multipliers, True),
        hf_mu_heave=heave_mode(hf.floquet.multipliers, True),
    )
    if reference:
        out["reference"] = hover_orbit_reference(q, U2=0.07 * q.U_dagger, x_guess=orb.x0, U1_guess=orb.U1,
                                                 rtol=1e-11)
    return out


def paper_as_printed_study(theta_row: str = "paper", progress=None, reference: bool = True):
    """The paper-as-printed set and each of its six settings switched off in turn.

    Returns ``(full, ablations)``: ``full`` the summary of
    :meth:`HawkmothParams.paper_as_printed` (averaged analysis at the printed point, RK4 orbits at
    1× (U2 = 0.07 U†, the paper's gauge) and 10× (U2 = 0), their U_R/U† and multipliers, and with
    ``reference`` the DOP853 orbit at 1×); ``ablations`` one summary per item of
    :data:`PAPER_AS_PRINTED_ITEMS` with that field back at its :class:`HawkmothParams` default
    (``label``, ``field`` added).
    """
    base = HawkmothParams.paper_as_printed(theta_row=theta_row)
    default = HawkmothParams(theta_row=theta_row)
    full = _printed_summary(base, reference)
    ablations = []
    items = PAPER_AS_PRINTED_ITEMS if progress is None else progress(PAPER_AS_PRINTED_ITEMS)
    for label, field in items:
        q = dataclasses.replace(base, **{field: getattr(default, field)})
        row = _printed_summary(q, False)
        row.update(label=label, field=field)
        ablations.append(row)
    return full, ablations
