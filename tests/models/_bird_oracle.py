"""Test oracle of the bird model: the numpy implementations of earlier versions.

``flapenv.models.bird`` evaluates every load in one compiled kernel (``kernel.py``: rotated shape
tables, mirror-folded 8x8 lifting-line system). This module keeps the two numpy implementations
it replaced, unchanged in their arithmetic, as independent references for the tests and the
"before" column of the benchmarks:

* :func:`full_frames` + :func:`loads_batch` + :class:`FullModel` — the full 16-element merged
  line and 16x16 system on a full rebuild of the geometry for the parameter set's own gait
  (the former ``BirdModel``), direct or parity circulation. The parity iteration here
  (:func:`_parity_iteration`) is the emulation of the authors' code that reproduced their loads
  sample (``docs/spec/bird-loads-sample.json``) to ~1e-13.
* :class:`ActuatedBird` — the former per-member numpy field (shape/rotation split, folded 8x8
  system, batched LU without pivoting + LAPACK fallback; A_sx in degrees), with its tables from
  :func:`flapenv.models.bird.tables.shape_data`.

Not physics of the package: nothing in ``flapenv`` imports this.
"""

from __future__ import annotations

import math
import numbers
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from flapenv.models.bird.aero import build_frames, shed_matrix
from flapenv.models.bird.lifting_line import _dot
from flapenv.models.bird.params import BirdParams, JointLaw
from flapenv.models.bird.tables import shape_data

A_SX_RANGE_DEG = (0.0, 90.0)
R_SH_Z_MAX = 0.2
_INV_4PI = 1.0 / (4.0 * math.pi)
_PIVOT_INV_MAX = 1e8


def body_wind(theta, wind):
    wind = np.asarray(wind, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    wx, wz = wind[..., 0], wind[..., 1]
    return wx * c - wz * s, wx * s + wz * c


# =============================================================================================
# full 16-element system (former BirdModel)
# =============================================================================================
class FullFrame:
    """Geometry frame (``flapenv.models.bird.aero.Frame``) plus the load matrices of the numpy
    kernel of earlier versions: ``lin``, ``M``, ``Wsum`` (see :func:`loads_batch`)."""

    def __init__(self, fr, lin, M, Wsum, mode):
        self.geo, self.lin, self.M, self.Wsum, self.mode = fr, lin, M, Wsum, mode
        self.ell, self.half_ca0, self.centres = fr.ell, fr.half_ca0, fr.centres
        self.v_kin, self.ds = fr.v_kin, fr.ds


def full_frames(ts, p: BirdParams) -> list:
    """Oracle frames at the instants ``ts`` for the parameter set ``p`` (full gait rebuild)."""
    aero = p.aero
    geo = build_frames(ts, p.wing, p.gait, p.disc, p.aero)
    out = []
    for fr in geo:
        C, J, v_kin, ell, ds = (a[None] for a in (fr.centres, fr.junctions, fr.v_kin, fr.ell,
                                                  fr.ds))
        chat, normal, chord = fr.chat[None], fr.normal[None], fr.chord[None]
        Gx, Gy, Kmat = fr.Gx[None], fr.Gy[None], fr.K[None]
        n = C.shape[1]
        Bm = shed_matrix(n)
        KB, GBx, GBy = Kmat @ Bm, Gx @ Bm, Gy @ Bm
        half_ca0 = 0.5 * aero.lift_slope * chord
        if aero.circulation == "direct":
            eye = np.eye(n)
            S = np.linalg.solve(eye + half_ca0[:, :, None] * KB, half_ca0[:, :, None] * eye)
            lin = np.concatenate((S, GBx @ S, GBy @ S), axis=1).transpose(0, 2, 1)
        else:
            lin = np.concatenate((KB, GBx, GBy), axis=1).transpose(0, 2, 1)
        lin = np.ascontiguousarray(lin)
        # State-linear quantities (spec §7): with s = (1, u, w + r_sh_z q, q) every component of
        # V, V_perp = V - ell (ell . V), a = V_perp . chat, b = V_perp . n and the force factors
        # c_y = V_z ell_x - V_x ell_z, c_z = V_x ell_y - V_y ell_x is s @ M. Basis fields:
        # V(1) = -v_kin, V(u) = e_z, V(w) = e_y, V(q) = (0, C_z, -C_y) (shoulder at the origin).
        G = 1
        basis = np.zeros((G, 4, n, 3))
        basis[:, 0] = -v_kin
        basis[:, 1, :, 2] = 1.0
        basis[:, 2, :, 1] = 1.0
        basis[:, 3, :, 1] = C[:, :, 2]
        basis[:, 3, :, 2] = -C[:, :, 1]
        el = ell[:, None]
        Pb = basis - el * _dot(el, basis)[..., None]
        M = np.concatenate((
            Pb[..., 0], Pb[..., 1], Pb[..., 2],
            _dot(Pb, chat[:, None]), _dot(Pb, normal[:, None]),
            basis[..., 2] * el[..., 0] - basis[..., 0] * el[..., 2],
            basis[..., 0] * el[..., 1] - basis[..., 1] * el[..., 0],
        ), axis=2)  # (G, 4, 7n)
        # totals: L = [Gamma c_y | Gamma c_z] @ Wsum, moment about the shoulder-frame origin
        rds = ds  # rho is applied in the kernel
        Wsum = np.zeros((G, 2 * n, 3))
        Wsum[:, :n, 0] = rds
        Wsum[:, :n, 2] = -C[:, :, 2] * rds
        Wsum[:, n:, 1] = rds
        Wsum[:, n:, 2] = C[:, :, 1] * rds
        out.append(FullFrame(fr, lin[0], M[0], Wsum[0], aero.circulation))
    return out


def _mm(a, B):
    """a @ B for one shared matrix B (k, m), or per-state matrices B (N, k, m) with a (N, k)
    or (N, d, k)."""
    if B.ndim == 2 or a.ndim == 3:
        return a @ B
    return (a[:, None, :] @ B)[:, 0, :]


def _parity_iteration(fr: FullFrame, U, alpha, dg, tol, max_passes, relax):
    """The authors' relaxed fixed point, batched over states with per-state stopping (spec §8).

    Gamma^(0) = 0; pass m computes the downwash of Gamma^(m-1), Gamma_new = relax Gamma~ +
    (1 - relax) Gamma^(m-1) and eps = mean|Gamma^(m-1) - Gamma_new| / mean|Gamma_new|; it stops
    (keeping Gamma^(m-1)) if eps grew, else accepts Gamma_new and stops when eps <= tol or after
    ``max_passes``. The induced velocity returned is the one of the last pass, i.e. of
    Gamma^(m-1) (one iterate behind on a normal exit).

    All states iterate in lockstep (the iteration of a state does not depend on the others); each
    state's result is recorded at its own stopping pass. If ``dg`` = d(U alpha) (N, 3, n) is given,
    the tangents are propagated through the same passes (exact derivative at fixed pass count).

    Returns Gamma, v_x, v_y (N, n), passes (N,), and the tangents (dGamma, dv_x, dv_y) or None.
    """
    N, n = U.shape
    KBT = fr.lin[..., :n]
    GBT = fr.lin[..., n:]
    hc = fr.half_ca0
    half_Uca0 = hc * U
    keep = 1.0 - relax
    gam = np.zeros((N, n))
    g_out = np.zeros((N, n))
    gprev_out = np.zeros((N, n))
    eps_prev = np.full(N, np.inf)
    active = np.ones(N, dtype=bool)
    passes = np.zeros(N, dtype=int)
    tangent = dg is not None
    if tangent:
        dgam = np.zeros(dg.shape)
        dg_out = np.zeros(dg.shape)
        dgprev_out = np.zeros(dg.shape)
    for m in range(1, max_passes + 1):
        w = _mm(gam, KBT)
        g_new = relax * (half_Uca0 * (alpha - w / U)) + keep * gam
        with np.errstate(invalid="ignore", divide="ignore"):
            # ratio of means = ratio of sums (same n)
            eps = np.abs(gam - g_new).sum(axis=1) / np.abs(g_new).sum(axis=1)
        reject = eps > eps_prev
        stop = reject | ~(eps > tol)
        if m == max_passes:
            stop[:] = True
        stop &= active
        if tangent:
            hce = hc[:, None] if hc.ndim == 2 else hc
            dg_new = relax * (hce * dg - hce * _mm(dgam, KBT)) + keep * dgam
        if stop.any():
            acc = (stop & ~reject)[:, None]
            g_out[stop] = np.where(acc, g_new, gam)[stop]
            gprev_out[stop] = gam[stop]
            passes[stop] = m
            if tangent:
                dg_out[stop] = np.where(acc[:, :, None], dg_new, dgam)[stop]
                dgprev_out[stop] = dgam[stop]
            active &= ~stop
            if not active.any():
                break
        eps_prev = eps
        gam = g_new
        if tangent:
            dgam = dg_new
    v = _mm(gprev_out, GBT)
    if tangent:
        dv = _mm(dgprev_out, GBT)
        return g_out, v[:, :n], v[:, n:], passes, (dg_out, dv[..., :n], dv[..., n:])
    return g_out, v[:, :n], v[:, n:], passes, None


def loads_batch(fr: FullFrame, X: np.ndarray, r_sh_z: float, rho: float, aero: AeroParams,
                derivative: bool = False, details: bool = False):
    """Wing-frame loads (F_yw, F_zw, M_xw) for states X (N, 4) at one frame.

    Parameters
    ----------
    derivative : bool
        Also return dL (N, 3, 3) = d(F_yw, F_zw, M_xw)/d(u, w, q), exact for the implemented
        circulation model (forward mode through the direct solve, or through the same number of
        parity passes).
    details : bool
        Also return a dict of per-element intermediate quantities.

    Returns
    -------
    L : ndarray (N, 3)
    dL : ndarray (N, 3, 3) or None
    info : dict or None
    """
    stacked = False
    M = fr.M
    n = M.shape[-1] // 7
    # d(s)/d(u, w, q) with s = (1, u, w + r q, q): rows of M3 are the directional derivatives
    M3 = M[..., 1:, :]
    if r_sh_z != 0.0:
        M3 = M3.copy()
        M3[..., 2, :] += r_sh_z * M[..., 2, :]
    if stacked:
        lin_part = (X[:, None, :3] @ M3)[:, 0, :] + M[:, 0, :]
        lx, ly, lz = fr.ell_c
    else:
        lin_part = X[:, :3] @ M3
        lin_part += M[0]
        lx, ly, lz = fr.ell[:, 0], fr.ell[:, 1], fr.ell[:, 2]
    P3 = lin_part[:, :3 * n].reshape(-1, 3, n)
    a = lin_part[:, 3 * n:4 * n]
    b = lin_part[:, 4 * n:5 * n]
    U = np.sqrt(np.einsum("ikn,ikn->in", P3, P3))
    alpha = np.arctan2(b, a)
    g = U * alpha

    passes = None
    dsol = None
    if derivative:
        da = M3[..., 3 * n:4 * n]
        db = M3[..., 4 * n:5 * n]
        if stacked:
            dP3 = M3[..., :3 * n].reshape(-1, 3, 3, n)
            dU = np.einsum("ikn,ijkn->ijn", P3, dP3) / U[:, None]
        else:
            dP3 = M3[:, :3 * n].reshape(3, 3, n)
            dU = np.einsum("ikn,jkn->ijn", P3, dP3) / U[:, None]
        dalpha = (a[:, None] * db - b[:, None] * da) / (a * a + b * b)[:, None]
        dg = alpha[:, None] * dU + U[:, None] * dalpha  # (N, 3, n)
    if fr.mode == "direct":
        out = _mm(g, fr.lin)
        gam, vx, vy = out[:, :n], out[:, n:2 * n], out[:, 2 * n:]
        if derivative:
            dout = dg @ fr.lin
            dsol = (dout[..., :n], dout[..., n:2 * n], dout[..., 2 * n:])
    else:
        gam, vx, vy, passes, dsol = _parity_iteration(
            fr, U, alpha, dg if derivative else None, aero.circulation_tol,
            aero.circulation_max_passes, aero.relaxation)

    # F_i = rho Gamma_i ((V_i + v_i) x ell_i) ds_i; v has no z_w component
    cy = lin_part[:, 5 * n:6 * n] - vx * lz
    cz = lin_part[:, 6 * n:] + vx * ly - vy * lx
    GC = np.empty((X.shape[0], 2 * n))
    np.multiply(gam, cy, out=GC[:, :n])
    np.multiply(gam, cz, out=GC[:, n:])
    L = _mm(GC, fr.Wsum)
    L *= rho
    L[:, 2] -= r_sh_z * L[:, 0]  # lever arm r_z = C_z + r_sh_z

    dL = None
    if derivative:
        dgam, dvx, dvy = dsol
        if stacked:
            lxe, lye, lze = lx[:, None], ly[:, None], lz[:, None]
        else:
            lxe, lye, lze = lx, ly, lz
        dcy = M3[..., 5 * n:6 * n] - dvx * lze
        dcz = M3[..., 6 * n:] + dvx * lye - dvy * lxe
        dGC = np.empty((X.shape[0], 3, 2 * n))
        ge = gam[:, None]
        dGC[..., :n] = dgam * cy[:, None] + ge * dcy
        dGC[..., n:] = dgam * cz[:, None] + ge * dcz
        dL = (dGC @ fr.Wsum).transpose(0, 2, 1)  # (N, load, direction)
        dL *= rho
        dL[:, 2, :] -= r_sh_z * dL[:, 0, :]

    info = None
    if details:
        if stacked:
            raise ValueError("details are available for a single frame only")
        u, w, q = X[:, 0:1], X[:, 1:2], X[:, 2:3]
        ry, rz = fr.centres[:, 1], fr.centres[:, 2] + r_sh_z
        Vx = np.broadcast_to(-fr.v_kin[:, 0], U.shape)
        Vy = w + q * rz - fr.v_kin[:, 1]
        Vz = u - q * ry - fr.v_kin[:, 2]
        Wx, Wy = Vx + vx, Vy + vy
        rds = rho * fr.ds
        F = np.stack((rds * gam * (Wy * lz - Vz * ly), rds * gam * cy, rds * gam * cz), axis=-1)
        info = {
            "V": np.stack((Vx, Vy, Vz), axis=-1), "U": U, "alpha": alpha, "gamma": gam,
            "v_induced": np.stack((vx, vy, np.zeros_like(vx)), axis=-1),
            "F_elements": F, "Fx_w": F[..., 0].sum(axis=1), "passes": passes,
            "lever_arm": np.stack((fr.centres[:, 0], ry, rz), axis=-1),
        }
    return L, dL, info


class FullModel:
    """Former ``BirdModel`` loads/field/stability matrix on :func:`full_frames` (one frame per
    distinct time, states grouped per time; no caching beyond a dict)."""

    def __init__(self, params: BirdParams | None = None):
        self.params = BirdParams() if params is None else params
        self._frames = {}

    def frame(self, t):
        t = float(t)
        fr = self._frames.get(t)
        if fr is None:
            fr = self._frames[t] = full_frames([t], self.params)[0]
        return fr

    def prefetch(self, ts):
        ts = [t for t in np.unique(np.asarray(ts, float).ravel()).tolist() if t not in self._frames]
        if ts:
            for t, fr in zip(ts, full_frames(ts, self.params)):
                self._frames[t] = fr

    def _wing(self, t, x, derivative):
        x = np.asarray(x, dtype=float)
        X = x.reshape(-1, 4)
        tt = np.broadcast_to(np.asarray(t, float), x.shape[:-1]).reshape(-1)
        self.prefetch(tt)
        L = np.empty((len(X), 3))
        dL = np.empty((len(X), 3, 3))
        p = self.params
        for tk in np.unique(tt):
            idx = np.flatnonzero(tt == tk)
            Li, dLi, _ = loads_batch(self.frame(tk), X[idx], p.r_sh_z, p.body.rho, p.aero,
                                     derivative)
            L[idx] = Li
            if derivative:
                dL[idx] = dLi
        return x, L, dL

    @staticmethod
    def _to_body(Lw, dLw=None):
        L = np.stack((-Lw[..., 1], -Lw[..., 0], Lw[..., 2]), axis=-1)
        if dLw is None:
            return L
        return L, np.stack((-dLw[..., 1, :], -dLw[..., 0, :], dLw[..., 2, :]), axis=-2)

    def loads(self, t, x):
        x, L, _ = self._wing(t, x, False)
        return self._to_body(L).reshape(x.shape[:-1] + (3,))

    def load_derivatives(self, t, x):
        x, L, dL = self._wing(t, x, True)
        L, dL = self._to_body(L, dL)
        return L.reshape(x.shape[:-1] + (3,)), dL.reshape(x.shape[:-1] + (3, 3))

    def rhs(self, x, L, mass_scale=1.0, inertia_scale=1.0):
        b = self.params.body
        u, w, q, th = (np.asarray(x)[..., k] for k in range(4))
        m = b.mass * mass_scale
        return np.stack((-q * w - b.g * np.sin(th) + L[..., 0] / m,
                         q * u + b.g * np.cos(th) + L[..., 1] / m,
                         L[..., 2] / (b.I_yy * inertia_scale), q), axis=-1)

    def f(self, t, x, p=None):
        return self.rhs(np.asarray(x, float), self.loads(t, x))

    def f_and_dfdx(self, t, x, p=None):
        x = np.asarray(x, float)
        L, dL = self.load_derivatives(t, x)
        b = self.params.body
        u, w, q, th = (x[..., k] for k in range(4))
        J = np.zeros(x.shape[:-1] + (4, 4))
        J[..., 0, 0:3] = dL[..., 0, :] / b.mass
        J[..., 0, 1] -= q
        J[..., 0, 2] -= w
        J[..., 0, 3] = -b.g * np.cos(th)
        J[..., 1, 0:3] = dL[..., 1, :] / b.mass
        J[..., 1, 0] += q
        J[..., 1, 2] += u
        J[..., 1, 3] = -b.g * np.sin(th)
        J[..., 2, 0:3] = dL[..., 2, :] / b.I_yy
        J[..., 3, 2] = 1.0
        return self.rhs(x, L), J


# =============================================================================================
# former per-member numpy field (ActuatedBird), A_sx in degrees
# =============================================================================================
def _per_member(value, name, batch_shape, *, default=None, lo=None, hi=None, closed=False,
                positive=False):
    """Float (0-d input) or flat (N,) array broadcast from ``batch_shape``; range-checked."""
    if value is None:
        return default
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    if positive and np.any(arr <= 0.0):
        raise ValueError(f"{name} must be > 0, got min {arr.min():g}")
    if lo is not None:
        out = ((arr < lo) | (arr > hi)) if closed else ((arr <= lo) | (arr >= hi))
        if np.any(out):
            rng = f"[{lo:g}, {hi:g}]" if closed else f"({lo:g}, {hi:g})"
            raise ValueError(f"{name} must be in {rng}, got values in "
                             f"[{arr.min():g}, {arr.max():g}]")
    if arr.ndim == 0:
        return float(arr)
    try:
        flat = np.broadcast_to(arr, batch_shape).reshape(-1)
    except ValueError:
        raise ValueError(f"{name} with shape {arr.shape} is not broadcastable to x.shape[:-1] = "
                         f"{batch_shape}") from None
    if len(flat) and flat.min() == flat.max():
        return float(flat[0])  # uniform: treat as shared
    return flat


class _ShapeTables:
    """Pre-rotation wing data per time instant, in slots (slot axis last, for ``np.take``).

    * ``S`` (3, nv, cap): components of the shape-frame vectors at t: right-wing line points
      Lambda_0..Lambda_{n-1}, then chat, normal and ell = normal x chat at the h = n/2 centres
      Lambda_0, Lambda_2, ...;
    * ``So`` (3, h, cap): the centres at t_o (t - delta_kin, or t + delta_kin where the
      "consistent" kinematic difference switches to a forward difference);
    * ``rx`` (4, cap): cos/sin of shoulder_x at t and at t_o;
    * ``hc`` (h, cap): D = a0 c / 2 at the centres; ``sod`` (cap,): sigma / delta_kin
      (sigma = +1 backward, -1 forward difference); ``t_o`` (cap,).
    """

    def __init__(self, p: BirdParams, capacity: int):
        self.p = p
        n = p.disc.n_ll
        self.n, self.h = n, n // 2
        self.nv = n + 3 * self.h
        self.capacity = cap = int(capacity)
        g = p.gait
        zero = JointLaw(0.0, 0.0, 0.0)
        self.gait0 = type(g)(frequency=g.frequency, shoulder_x=zero, shoulder_z=zero,
                             shoulder_y=g.shoulder_y, elbow_y=g.elbow_y, elbow_x=g.elbow_x,
                             wrist_y=g.wrist_y, wrist_z=g.wrist_z)
        self.S = np.empty((3, self.nv, cap))
        self.So = np.empty((3, self.h, cap))
        self.Ct = np.empty((cap, 3 * self.nv, 3))  # coefficients(s), one matrix per slot
        self.Cto = np.empty((cap, 3 * self.h, 3))
        self.rx = np.empty((4, cap))
        self.hc = np.empty((self.h, cap))
        self.sod = np.empty(cap)
        self.t_o = np.empty(cap)
        self.slot = {}  # float t -> slot
        self._keys = [None] * cap
        self._next = 0
        self.built = 0

    def build(self, ts, protect=()):
        """Fill slots (FIFO replacement, never of the slots in ``protect``) for the times
        ``ts`` (1-d, not yet cached), from :func:`flapenv.models.bird.tables.shape_data`."""
        ts = np.asarray(ts, dtype=float)
        d = shape_data(ts, self.p)
        for k in range(len(ts)):
            s = self._next
            while s in protect:
                s = (s + 1) % self.capacity
            old = self._keys[s]
            if old is not None:
                del self.slot[old]
            tk = float(ts[k])
            self._keys[s] = tk
            self.slot[tk] = s
            self._next = (s + 1) % self.capacity
            self.S[:, :, s] = d["S"][k]
            self.So[:, :, s] = d["So"][k]
            self.rx[:, s] = d["rx"][k]
            self.hc[:, s] = d["hc"][k]
            self.sod[s] = d["sod"][k]
            self.t_o[s] = d["tt"][k, 1]
            self.Ct[s] = self.coefficients(s)
            self.Cto[s] = self.coefficients(s, o=True)
        self.built += len(ts)

    def prefetch(self, ts, chunk=256):
        ts = np.unique(np.asarray(ts, dtype=float).ravel())
        missing = [t for t in ts.tolist() if t not in self.slot][-self.capacity:]
        for i in range(0, len(missing), chunk):
            self.build(np.array(missing[i:i + chunk]))
        return len(missing)

    def slots(self, times):
        """Slot indices of the 1-d array of distinct ``times`` (building missing ones)."""
        tl = times.tolist()
        if len(tl) > self.capacity:
            raise ValueError(f"more distinct times ({len(tl)}) in one call than the shape-table "
                             f"capacity ({self.capacity}); raise ActuatedBird(cache_size=...)")
        sl = self.slot
        missing = [t for t in tl if t not in sl]
        if missing:  # keep the slots this call needs
            self.build(np.array(missing), protect={sl[t] for t in tl if t in sl})
        return np.array([sl[t] for t in tl], dtype=np.intp)

    def coefficients(self, s, o=False):
        """(3 m, 3) matrix C with rotated vectors = C @ (1, cos sz, sin sz) for slot ``s``.

        Rz(sz) v = (c v0 - s v1, s v0 + c v1, v2), then Rx(sx): y -> ca y - sa z, z -> sa y + ca z.
        """
        v = self.So[:, :, s] if o else self.S[:, :, s]
        ca, sa = (self.rx[2, s], self.rx[3, s]) if o else (self.rx[0, s], self.rx[1, s])
        m = v.shape[1]
        C = np.zeros((3, m, 3))
        C[0, :, 1] = v[0]
        C[0, :, 2] = -v[1]
        C[1, :, 0] = -sa * v[2]
        C[1, :, 1] = ca * v[1]
        C[1, :, 2] = ca * v[0]
        C[2, :, 0] = ca * v[2]
        C[2, :, 1] = sa * v[1]
        C[2, :, 2] = sa * v[0]
        return C.reshape(3 * m, 3)


def _rotate_into(out, v, c, s, ca, sa, tmp):
    """out (3, m, G) = Rx(sx) Rz(sz) v for per-member v (3, m, G) and angles' cos/sin (G,)."""
    a = tmp
    np.multiply(v[0], s, out=a)  # a = s v0 + c v1
    np.multiply(v[1], c, out=out[1])
    a += out[1]
    np.multiply(v[0], c, out=out[0])  # X = c v0 - s v1
    np.multiply(v[1], s, out=out[2])
    out[0] -= out[2]
    np.multiply(a, ca, out=out[1])  # Y = ca a - sa v2
    np.multiply(v[2], sa, out=out[2])
    out[1] -= out[2]
    a *= sa  # Z = sa a + ca v2
    np.multiply(v[2], ca, out=out[2])
    out[2] += a


# ---------------------------------------------------------------------------------------------
# work buffers
# ---------------------------------------------------------------------------------------------
class _Buffers:
    """Named, reused float buffers (allocation-free steady state, see the module notes)."""

    def __init__(self):
        self._b = {}

    def __call__(self, name, shape):
        b = self._b.get(name)
        if b is None or b.shape != shape:
            b = self._b[name] = np.empty(shape)
        return b


class _Kernel:
    """Geometry + state kernel with its own buffers and geometry memo (one per thread)."""

    def __init__(self, bird: "ActuatedBird", memo_size: int = 3):
        self.bird = bird
        self.tb = bird._tables
        self.buf = _Buffers()
        self.memo = []  # [key, entry] most recent last
        self.memo_size = memo_size
        self.hits = 0
        self.misses = 0
        self.prof = None  # {stage: [seconds, ...]} when profiling (benchmarks), else None
        self._t = 0.0

    def _mark(self, stage):
        if self.prof is not None:
            t = time.perf_counter()
            self.prof.setdefault(stage, []).append(t - self._t)
            self._t = t

    # -- geometry -------------------------------------------------------------------------------
    def geometry(self, key, slot, sg, tg, Ag):
        """Per-geometry data (dict of arrays, batch axis last) for G = len(Ag) geometries.

        ``slot``: the common slot (all geometries at one time) or None with per-geometry slots
        ``sg`` and times ``tg``.
        """
        for k, (mk, ent) in enumerate(self.memo):
            if mk == key:
                self.hits += 1
                if k != len(self.memo) - 1:
                    self.memo.append(self.memo.pop(k))
                return ent
        self.misses += 1
        if len(self.memo) >= self.memo_size:
            _, ent = self.memo.pop(0)  # recycle the least recently used entry's buffers
        else:
            ent = {"buf": _Buffers()}
        self._build(ent, slot, sg, tg, Ag)
        self.memo.append([key, ent])
        return ent

    def _build(self, ent, slot, sg, tg, Ag):
        tb, bird, B, W = self.tb, self.bird, ent["buf"], self.buf
        if self.prof is not None:
            self._t = time.perf_counter()
        n, h, nv, b = tb.n, tb.h, tb.nv, bird._b
        G = len(Ag)
        q0, ph, om = bird._sz
        amp = np.radians(Ag)
        to = tb.t_o[slot] if slot is not None else tb.t_o[sg]
        # same arithmetic as kinematics.joint_angle_array
        sz = q0 + amp * np.sin(om * tg + ph)
        szo = q0 + amp * np.sin(om * to + ph)
        V = B("V", (3, nv, G))
        Co = B("Co", (3, h, G))
        if slot is not None:
            m = W("m", (3, G))
            m[0] = 1.0
            np.cos(sz, out=m[1])
            np.sin(sz, out=m[2])
            np.matmul(tb.Ct[slot], m, out=V.reshape(3 * nv, G))
            np.cos(szo, out=m[1])
            np.sin(szo, out=m[2])
            np.matmul(tb.Cto[slot], m, out=Co.reshape(3 * h, G))
            hc = B("hc", (h, 1))  # copies: the table slot may be refilled later
            hc[:, 0] = tb.hc[:, slot]
            sod = float(tb.sod[slot])
        else:
            c, s = np.cos(sz), np.sin(sz)
            rx = np.take(tb.rx, sg, axis=1)
            Sg = np.take(tb.S, sg, axis=2, out=W("Sg", (3, nv, G)))
            _rotate_into(V, Sg, c, s, rx[0], rx[1], W("rot", (nv, G)))
            Sgo = np.take(tb.So, sg, axis=2, out=W("Sgo", (3, h, G)))
            _rotate_into(Co, Sgo, np.cos(szo), np.sin(szo), rx[2], rx[3], W("roto", (h, G)))
            hc = np.take(tb.hc, sg, axis=1, out=B("hc", (h, G)))
            sod = tb.sod[sg]
        self._mark('geometry: rotate shape tables')
        C = V[:, 0:n:2]  # centres (shoulder origin), (3, h, G)
        Jr = V[:, 1:n:2]  # right-wing junctions
        vk = np.subtract(C, Co, out=B("vk", (3, h, G)))  # kinematic velocity (spec §7)
        vk *= sod
        # element junction segments; the root element starts at the body mid point (-b, y0, z0)
        dJ = W("dJ", (3, h, G))
        np.subtract(Jr[:, 1:], Jr[:, :-1], out=dJ[:, 1:])
        np.add(Jr[0, 0], b, out=dJ[0, 0])
        np.subtract(Jr[1:, 0], C[1:, 0], out=dJ[1:, 0])
        sq = W("sq", (3, h, G))
        np.multiply(dJ, dJ, out=sq)
        dl = np.add(sq[0], sq[1], out=W("dl", (h, G)))
        ds = np.add(dl, sq[2], out=B("ds", (h, G)))
        np.sqrt(ds, out=ds)
        np.sqrt(dl, out=dl)
        self._mark('geometry: v_kin, segments, ds')
        # folded Biot-Savart influence (spec §8): right junction k minus its mirror image, which
        # carries the opposite shed strength; H[i, k] = (v_x, v_y) at centre i per unit gamma_k
        Xc = np.add(C[0], b, out=W("Xc", (h, G)))
        Xj = np.add(Jr[0], b, out=W("Xj", (h, G)))
        sh3 = (h, h, G)
        dXr = np.subtract(Xc[:, None], Xj[None], out=W("dXr", sh3))
        dXl = np.add(Xc[:, None], Xj[None], out=W("dXl", sh3))
        dY = np.subtract(C[1][:, None], Jr[1][None], out=W("dY", sh3))
        dY2 = np.multiply(dY, dY, out=W("dY2", sh3))
        fr = np.multiply(dXr, dXr, out=W("fr", sh3))
        fr += dY2
        np.divide(_INV_4PI, fr, out=fr)
        fl = np.multiply(dXl, dXl, out=W("fl", sh3))
        fl += dY2
        np.divide(_INV_4PI, fl, out=fl)
        Hx = np.subtract(fr, fl, out=B("Hx", sh3))
        Hx *= dY
        dXr *= fr
        dXl *= fl
        Hy = np.subtract(dXl, dXr, out=B("Hy", sh3))
        self._mark('geometry: influence H (8x8 pairs)')
        # downwash w = v . (dJy, -dJx)/dl; with D folded in: Kc = D (Hx dJy - Hy dJx)/dl
        dxn = np.divide(dJ[1], dl, out=W("dxn", (h, G)))
        dxn *= hc
        dyn = np.divide(dJ[0], dl, out=W("dyn", (h, G)))
        dyn *= hc
        Kc = np.multiply(Hx, dxn[:, None], out=W("Kc", sh3))
        tmp = np.multiply(Hy, dyn[:, None], out=W("fr", sh3))
        Kc -= tmp
        # system (I + D K B) restricted to symmetric Gamma: Gamma_R -> shed strengths
        # gamma_R[k] = Gamma_R[k+1] - Gamma_R[k] (Gamma_R[h] = 0)
        A = B("LU", sh3)
        np.multiply(Kc[:, 0], -1.0, out=A[:, 0])  # (np.negative: see _NEG_NOTE)
        np.subtract(Kc[:, :-1], Kc[:, 1:], out=A[:, 1:])
        A.reshape(h * h, G)[::h + 1] += 1.0
        self._mark('geometry: system assembly')
        inv = B("inv", (h, G))
        _lu_factor(A, inv, W("lut", (h * h * G,)))
        self._mark('geometry: LU factorisation')
        ent.update(Cy=C[1], Cz=C[2], vk=vk, chat=V[:, n:n + h], nrm=V[:, n + h:n + 2 * h],
                   ell=V[:, n + 2 * h:], ds=ds, hc=hc, Hx=Hx, Hy=Hy, LU=A, inv=inv, bad=None)
        badmask = ~(np.abs(inv) < _PIVOT_INV_MAX).all(axis=0)
        if badmask.any():  # rebuild those systems (LU overwrote them) for a pivoting solve
            idx = np.flatnonzero(badmask)
            Kb = np.moveaxis(Kc[..., idx], -1, 0)
            Ab = np.empty_like(Kb)
            Ab[..., 0] = -Kb[..., 0]
            np.subtract(Kb[..., :-1], Kb[..., 1:], out=Ab[..., 1:])
            Ab += np.eye(h)
            bird.fallbacks += len(idx)
            ent["bad"] = (idx, Ab)

    # -- state part -----------------------------------------------------------------------------
    def loads(self, geo, inv, u, w, q, rz):
        """Body loads (3, N) = (F_x', F_z', M_y') of members with states (u_rel, w_rel, q)."""
        W = self.buf
        h = geo["ds"].shape[0]
        N = len(q)
        if inv is not None:  # members share geometries: gather per member
            g = {}
            for k in ("Cy", "Cz", "vk", "chat", "nrm", "ell", "ds", "hc", "Hx", "Hy", "LU",
                      "inv"):
                v = geo[k]
                g[k] = v if v.shape[-1] == 1 else np.take(v, inv, axis=-1,
                                                          out=W("g" + k, v.shape[:-1] + (N,)))
        else:
            g = geo
        if self.prof is not None:
            self._t = time.perf_counter()
        sh = (h, N)
        Cy, Cz, vk, chat, nrm, ell = g["Cy"], g["Cz"], g["vk"], g["chat"], g["nrm"], g["ell"]
        t1, t2 = W("t1", sh), W("t2", sh)
        rze = np.add(Cz, rz, out=W("rze", sh))  # lever-arm z from G
        # relative air velocity V = U_inf - Omega x r - v_kin, U_inf = (0, w, u) (spec §7)
        Vx = np.multiply(vk[0], -1.0, out=W("Vx", sh))
        Vy = np.multiply(rze, q, out=W("Vy", sh))
        Vy += w
        Vy -= vk[1]
        Vz = np.multiply(Cy, q, out=W("Vz", sh))
        np.subtract(u, Vz, out=Vz)
        Vz -= vk[2]
        lx, ly, lz = ell[0], ell[1], ell[2]
        lV = np.multiply(lx, Vx, out=W("lV", sh))
        lV += np.multiply(ly, Vy, out=t1)
        lV += np.multiply(lz, Vz, out=t1)
        # V_perp = V - ell (ell . V)
        Px = np.multiply(lx, lV, out=W("Px", sh))
        np.subtract(Vx, Px, out=Px)
        Py = np.multiply(ly, lV, out=W("Py", sh))
        np.subtract(Vy, Py, out=Py)
        Pz = np.multiply(lz, lV, out=W("Pz", sh))
        np.subtract(Vz, Pz, out=Pz)
        U = np.multiply(Px, Px, out=W("U", sh))
        U += np.multiply(Py, Py, out=t1)
        U += np.multiply(Pz, Pz, out=t1)
        np.sqrt(U, out=U)
        a = np.multiply(Px, chat[0], out=W("a", sh))
        a += np.multiply(Py, chat[1], out=t1)
        a += np.multiply(Pz, chat[2], out=t1)
        bb = np.multiply(Px, nrm[0], out=t2)
        bb += np.multiply(Py, nrm[1], out=t1)
        bb += np.multiply(Pz, nrm[2], out=t1)
        self._mark('state: V, V_perp, U, a, b')
        rhs = np.arctan2(bb, a, out=W("rhs", sh))
        rhs *= U
        rhs *= g["hc"]
        self._mark('state: alpha, rhs')
        gam = _lu_solve(g["LU"], g["inv"], rhs, W("gam", sh), W("lst", sh))
        if geo["bad"] is not None:
            _lapack_fix(geo, inv, rhs, gam)
        self._mark('state: LU solve')
        # shed strengths of the right junctions, gamma_R[k] = Gamma_R[k+1] - Gamma_R[k]
        gr = W("gr", sh)
        np.subtract(gam[1:], gam[:-1], out=gr[:-1])
        np.multiply(gam[-1], -1.0, out=gr[-1])
        Wx = np.einsum("ijn,jn->in", g["Hx"], gr, out=W("Wx", sh))  # induced v; W = V + v
        Wx += Vx
        Wy = np.einsum("ijn,jn->in", g["Hy"], gr, out=W("Wy", sh))
        Wy += Vy
        self._mark('state: induced velocity')
        # element force factors (W x ell)_y, _z; F_i = rho Gamma_i ds_i (W x ell)
        cy = np.multiply(Vz, lx, out=Vz)
        cy -= np.multiply(Wx, lz, out=t1)
        cz = np.multiply(Wx, ly, out=Wx)
        cz -= np.multiply(Wy, lx, out=t1)
        gd = np.multiply(gam, g["ds"], out=gam)
        Fy = np.multiply(gd, cy, out=cy)
        Fz = np.multiply(gd, cz, out=cz)
        out = np.empty((3, N))
        two_rho = 2.0 * self.bird._rho  # both wings (mirror symmetry)
        Fy_t = Fy.sum(axis=0)
        Fz_t = Fz.sum(axis=0)
        Mx = np.multiply(Cy, Fz, out=t1)
        Mx -= np.multiply(rze, Fy, out=t2)
        np.multiply(Fz_t, -two_rho, out=out[0])  # F_x' = -F_zw
        np.multiply(Fy_t, -two_rho, out=out[1])  # F_z' = -F_yw
        np.multiply(Mx.sum(axis=0), two_rho, out=out[2])  # M_y' = M_xw about G
        self._mark('state: forces, totals')
        return out


def _lu_factor(A, inv, tmp):
    """In-place Doolittle LU without pivoting of A (h, h, G) (batch axis last); 1/diag(U) in
    ``inv`` (h, G); ``tmp`` is a scratch buffer of h*h*G floats."""
    h, _, G = A.shape
    for k in range(h):
        np.divide(1.0, A[k, k], out=inv[k])
        if k + 1 < h:
            r = h - k - 1
            lk = A[k + 1:, k]
            lk *= inv[k]
            t = tmp[:r * r * G].reshape(r, r, G)
            np.multiply(lk[:, None], A[k, None, k + 1:], out=t)
            A[k + 1:, k + 1:] -= t


def _lu_solve(LU, inv, b, y, tmp):
    """Solve with the factors of :func:`_lu_factor` (broadcast on the last axis) into ``y``."""
    h = b.shape[0]
    np.copyto(y, b)
    for j in range(h - 1):
        t = np.multiply(LU[j + 1:, j], y[j], out=tmp[:h - j - 1])
        y[j + 1:] -= t
    for j in range(h - 1, -1, -1):
        y[j] *= inv[j]
        if j:
            t = np.multiply(LU[:j, j], y[j], out=tmp[:j])
            y[:j] -= t
    return y


def _lapack_fix(geo, inv, rhs, gam):
    idx, A = geo["bad"]
    for j, k in enumerate(idx):
        cols = np.array([k]) if inv is None else np.flatnonzero(inv == k)
        if len(cols):
            gam[:, cols] = np.linalg.solve(A[j], rhs[:, cols])


class ActuatedBird:
    """Bird vector field with per-member flapping amplitude, shoulder offset, wind and
    mass/inertia scales, evaluated for a batch of states in one vectorised call.

    Parameters
    ----------
    params : BirdParams, optional
        Base parameters (default ``BirdParams()``): the defaults of ``A_sx`` (its
        ``gait.shoulder_z`` amplitude) and ``r_sh_z``, and everything else (gait, wing,
        discretisation, body constants). ``aero.circulation`` must be ``"direct"``.
    cache_size : int
        Number of distinct time instants whose shape tables are kept (FIFO). One RK4 period with
        160 steps visits 320 instants.
    dedupe : bool
        Detect members sharing (t, A_sx) and factorise once per distinct pair (costs one
        ``np.unique``; uniform t/A_sx arrays are always detected).
    n_threads : int
        Split batches of at least ``2 * thread_min`` members into this many chunks evaluated in
        parallel threads (numpy releases the GIL in its loops). Default 1.
    thread_min : int
        Minimum members per thread chunk.

    Notes
    -----
    All methods take ``t`` (float or array broadcastable to ``x.shape[:-1]``) and ``x`` (..., 4);
    the per-member arguments must be broadcastable to ``x.shape[:-1]``. With ``A_sx`` and
    ``r_sh_z`` equal to a parameter set's values the results equal :class:`BirdModel` of those
    parameters up to round-off.
    """

    def __init__(self, params: BirdParams | None = None, cache_size: int = 2048,
                 dedupe: bool = True, n_threads: int = 1, thread_min: int = 128):
        if params is None:
            params = BirdParams()
        if not isinstance(params, BirdParams):
            raise TypeError(f"params must be a BirdParams, got {type(params).__name__}")
        if params.aero.circulation != "direct":
            raise ValueError("params.aero.circulation must be 'direct' for the actuated model "
                             f"(parity iteration not implemented), got "
                             f"{params.aero.circulation!r}")
        if params.disc.n_ll % 2:
            raise ValueError(f"params.disc.n_ll must be even (centres and junctions alternate, "
                             f"spec §6.4), got {params.disc.n_ll}")
        for name, v in (("cache_size", cache_size), ("n_threads", n_threads),
                        ("thread_min", thread_min)):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        self.params = params
        self.dedupe = bool(dedupe)
        self.n_threads = int(n_threads)
        self.thread_min = int(thread_min)
        self._tables = _ShapeTables(params, int(cache_size))
        law = params.gait.shoulder_z
        self._sz = (law.q0, law.phase, params.gait.omega)
        self._A0 = params.amplitude_deg
        self._rz0 = params.r_sh_z
        body = params.body
        self._m, self._I, self._g, self._rho = body.mass, body.I_yy, body.g, body.rho
        self._b = params.wing.b_half
        self._kernels = [_Kernel(self) for _ in range(self.n_threads)]
        self._pool = None
        self.fallbacks = 0  # geometries re-solved with LAPACK (tiny pivot), diagnostics

    def __reduce__(self):
        return (ActuatedBird, (self.params, self._tables.capacity, self.dedupe, self.n_threads,
                               self.thread_min))

    def __repr__(self):
        return f"ActuatedBird(A_sx={self._A0:g} deg, r_sh_z={self._rz0:g} m)"

    @property
    def period(self) -> float:
        """Flapping period T [s]."""
        return self.params.period

    def prefetch(self, times) -> int:
        """Build the shape tables of all ``times`` not yet cached (vectorised); returns count."""
        t = np.asarray(times, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError("times must be finite")
        return self._tables.prefetch(t)

    def cache_info(self) -> dict:
        """Shape-table and geometry-memo statistics."""
        tb = self._tables
        return {"size": len(tb.slot), "maxsize": tb.capacity, "built": tb.built,
                "geometry_hits": sum(k.hits for k in self._kernels),
                "geometry_misses": sum(k.misses for k in self._kernels),
                "lapack_fallbacks": self.fallbacks}

    # ------------------------------------------------------------------ input handling
    def _inputs(self, t, x, A_sx, r_sh_z, wind):
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != 4:
            raise ValueError(f"x must have shape (..., 4) = (u, w, q, theta), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("x must be finite")
        bs = x.shape[:-1]
        X = x.reshape(-1, 4)
        t = _per_member(t, "t", bs)
        A = _per_member(A_sx, "A_sx", bs, default=self._A0, lo=A_SX_RANGE_DEG[0],
                        hi=A_SX_RANGE_DEG[1])
        rz = _per_member(r_sh_z, "r_sh_z", bs, default=self._rz0, lo=-R_SH_Z_MAX,
                         hi=R_SH_Z_MAX, closed=True)
        u, w = X[:, 0], X[:, 1]
        if wind is not None:
            wind = np.asarray(wind, dtype=float)
            if wind.ndim == 0 or wind.shape[-1] != 2:
                raise ValueError(f"wind must have shape (..., 2) = (W_x forward, W_z down), got "
                                 f"{wind.shape}")
            if not np.all(np.isfinite(wind)):
                raise ValueError("wind must be finite")
            try:
                wind = np.broadcast_to(wind, bs + (2,)).reshape(-1, 2)
            except ValueError:
                raise ValueError(f"wind with shape {wind.shape} is not broadcastable to "
                                 f"x.shape[:-1] + (2,) = {bs + (2,)}") from None
            wx, wz = body_wind(X[:, 3], wind)
            u, w = u - wx, w - wz
        return x, X, t, A, rz, u, w

    # ------------------------------------------------------------------ evaluation
    def _loads_flat(self, t, A, X, rz, u, w):
        """(3, N) body loads; t, A, rz floats or flat (N,) arrays."""
        N = len(X)
        if N == 0:
            return np.empty((3, 0))
        q = X[:, 2]
        # make sure all shape tables exist (built in this thread)
        if isinstance(t, np.ndarray):
            ut, tinv = np.unique(t, return_inverse=True)
            slots = self._tables.slots(ut)
            sg_all = slots[tinv]
            slot = None
        else:
            slot = int(self._tables.slots(np.array([t]))[0])
            sg_all = None
        nt = self.n_threads
        if nt > 1 and N >= 2 * self.thread_min:
            nt = min(nt, N // self.thread_min)
            bounds = np.linspace(0, N, nt + 1).astype(int)
            parts = [slice(bounds[i], bounds[i + 1]) for i in range(nt)]
            if self._pool is None:
                self._pool = ThreadPoolExecutor(self.n_threads)

            def sub(v, sl):
                return v[sl] if isinstance(v, np.ndarray) else v

            futs = [self._pool.submit(self._chunk, self._kernels[i], sub(t, sl), slot,
                                      sub(sg_all, sl) if sg_all is not None else None,
                                      sub(A, sl), u[sl], w[sl], q[sl], sub(rz, sl))
                    for i, sl in enumerate(parts)]
            return np.concatenate([f.result() for f in futs], axis=1)
        return self._chunk(self._kernels[0], t, slot, sg_all, A, u, w, q, rz)

    def _chunk(self, kern, t, slot, sg, A, u, w, q, rz):
        N = len(q)
        t_arr, A_arr = isinstance(t, np.ndarray), isinstance(A, np.ndarray)
        inv = None
        if not t_arr and not A_arr:
            tg, Ag, key = np.array([t]), np.array([A]), (t, A)
        else:
            tg = t if t_arr else np.full(N, t)
            Ag = A if A_arr else np.full(N, A)
            if self.dedupe and N > 1:
                keyv = (tg + 1j * Ag) if (t_arr and A_arr) else (tg if t_arr else Ag)
                uk, uinv = np.unique(keyv, return_inverse=True)
                if len(uk) <= N // 2:
                    first = np.zeros(len(uk), dtype=np.intp)
                    first[uinv[::-1]] = np.arange(N - 1, -1, -1)
                    tg, Ag, inv = tg[first], Ag[first], uinv.reshape(-1)
                    if sg is not None:
                        sg = sg[first]
            key = (t if not t_arr else t.tobytes(), A if not A_arr else A.tobytes())
        geo = kern.geometry(key, slot, sg, tg, Ag)
        return kern.loads(geo, inv, u, w, q, rz)

    def loads(self, t, x, A_sx=None, r_sh_z=None, wind=None) -> np.ndarray:
        """Body-axis aerodynamic loads (F_x' [N] forward, F_z' [N] down, M_y' [N m] nose-up).

        Parameters
        ----------
        t : float or array
            Time [s], broadcastable to ``x.shape[:-1]``.
        x : array (..., 4)
            States (u, w, q, theta): inertial velocity in body axes [m/s], pitch rate [rad/s],
            pitch angle [rad].
        A_sx : float or array, optional
            Shoulder flapping amplitude [deg] in (0, 90), per member; default: the params'.
        r_sh_z : float or array, optional
            Shoulder z_w offset from the CG [m] in [-0.2, 0.2]; default ``params.r_sh_z``.
        wind : array (..., 2), optional
            Inertial wind (W_x forward, W_z down) [m/s] per member.

        Returns
        -------
        ndarray, shape x.shape[:-1] + (3,)
        """
        x, X, t, A, rz, u, w = self._inputs(t, x, A_sx, r_sh_z, wind)
        L = self._loads_flat(t, A, X, rz, u, w)
        return L.T.reshape(x.shape[:-1] + (3,))

    def f(self, t, x, A_sx=None, r_sh_z=None, wind=None, mass_scale=None,
          inertia_scale=None) -> np.ndarray:
        """State derivative dx/dt (spec §3) with per-member actions and disturbances.

        Parameters are those of :meth:`loads`, plus ``mass_scale`` and ``inertia_scale``
        (float or array broadcastable to ``x.shape[:-1]``, > 0): the body mass and pitch inertia
        are ``params.body.mass * mass_scale`` and ``params.body.I_yy * inertia_scale``.

        Returns
        -------
        ndarray, shape of ``x``
        """
        x, X, t, A, rz, u, w = self._inputs(t, x, A_sx, r_sh_z, wind)
        bs = x.shape[:-1]
        ms = _per_member(mass_scale, "mass_scale", bs, default=1.0, positive=True)
        Is = _per_member(inertia_scale, "inertia_scale", bs, default=1.0, positive=True)
        L = self._loads_flat(t, A, X, rz, u, w)
        return self.rhs(X, L.T, ms, Is).reshape(x.shape)

    __call__ = f

    def rhs(self, x, loads, mass_scale=1.0, inertia_scale=1.0) -> np.ndarray:
        """Equations of motion (spec §3) for given body loads (..., 3) = (F_x', F_z', M_y').

        du/dt = -q w - g sin(th) + F_x'/(m s_m), dw/dt = q u + g cos(th) + F_z'/(m s_m),
        dq/dt = M_y'/(I_yy s_I), dth/dt = q.
        """
        x = np.asarray(x, dtype=float)
        L = np.asarray(loads, dtype=float)
        u, w, q, th = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
        g = self._g
        m = self._m * mass_scale
        dx = np.empty(np.broadcast_shapes(x.shape, L.shape[:-1] + (4,)))
        dx[..., 0] = -q * w - g * np.sin(th) + L[..., 0] / m
        dx[..., 1] = q * u + g * np.cos(th) + L[..., 1] / m
        dx[..., 2] = L[..., 2] / (self._I * inertia_scale)
        dx[..., 3] = q
        return dx

    def right_wing(self, t: float, A_sx: float | None = None) -> dict:
        """Rotated right-wing quantities at one (t, A_sx) (wing frame W, shoulder origin).

        Returns a dict with ``line`` (n, 3) = the lifting line Lambda, and ``chat``,
        ``normal``, ``ell``, ``v_kin`` (n/2, 3) at the element centres Lambda_0, Lambda_2, ...
        """
        t = _per_member(t, "t", ())
        A = _per_member(A_sx, "A_sx", (), default=self._A0, lo=A_SX_RANGE_DEG[0],
                        hi=A_SX_RANGE_DEG[1])
        tb = self._tables
        n, h = tb.n, tb.h
        s = int(tb.slots(np.array([t]))[0])
        q0, ph, om = self._sz
        amp = math.radians(A)
        sz = q0 + amp * np.sin(om * np.array([t]) + ph)
        szo = q0 + amp * np.sin(om * tb.t_o[s:s + 1] + ph)
        V = (tb.Ct[s] @ np.array([1.0, np.cos(sz[0]), np.sin(sz[0])]))
        V = V.reshape(3, tb.nv).T
        Co = (tb.Cto[s] @ np.array([1.0, np.cos(szo[0]), np.sin(szo[0])]))
        Co = Co.reshape(3, h).T
        return {"line": V[:n], "chat": V[n:n + h], "normal": V[n + h:n + 2 * h],
                "ell": V[n + 2 * h:], "v_kin": (V[:n:2] - Co) * tb.sod[s]}
