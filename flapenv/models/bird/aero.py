"""Quasi-steady lifting-line aerodynamics of the merged wing line (spec §7-9).

Split in two parts:

* :func:`build_frame` — everything that depends only on time and gait (geometry at t and
  t - delta_kin, kinematic velocity, element lengths, line directions, the Biot-Savart influence
  matrices and, for the direct mode, the solution operator of the lifting-line system). Built once
  per time instant and cached by :class:`FrameCache`.
* :func:`loads_batch` — the state-dependent part, vectorised over N body states, optionally with
  the exact forward-mode derivative w.r.t. (u, w, q).

All loads here are in the wing frame W; the body-axis conversion is F_x' = -F_zw,
F_z' = -F_yw, M_y' = M_xw (spec §2).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .lifting_line import WingBatch, WingGeometry, _cross, _dot, _norm, build_wings, merge
from .params import AeroParams, DiscretisationParams, GaitParams, WingParams

__all__ = ["Frame", "FrameStack", "build_frame", "build_frames", "FrameCache", "loads_batch",
           "shed_matrix"]


@dataclass(frozen=True, eq=False)
class Frame:
    """Time-only data of one instant (wing frame W; arrays over the n elements, n = 16).

    Attributes
    ----------
    t : float
    centres, junctions : ndarray (n, 3), (n+1, 3)
        Element centres C_i and junctions J_k of the merged line (origin midway between the
        shoulders on the shoulder line, i.e. the right-shoulder frame shifted by b_half).
    v_kin : ndarray (n, 3)
        Kinematic velocity of the centres (backward difference, spec §7) [m/s].
    chord, chat, normal, ell, ds : ndarray
        Element chord [m], unit chord direction, normal n (not unit), line direction
        ell = n x chat (not unit), element length |J_{i+1} - J_i| [m].
    K : ndarray (n, n+1)
        Downwash influence of unit trailing vortices at the junctions (spec §8).
    Gx, Gy : ndarray (n, n+1)
        x_w / y_w induced velocity of unit trailing vortices.
    Bmat : ndarray (n+1, n)
        Shed strengths from element circulations, gamma = B Gamma.
    half_ca0 : ndarray (n,)
        D = 1/2 a0 c.
    lin : ndarray (n, 3n)
        Direct mode: [S^T | (Gx B S)^T | (Gy B S)^T] with S = (I + D K B)^{-1} D, so that
        (U alpha) @ lin = [Gamma | v_x | v_y]. Parity mode: [(K B)^T | (Gx B)^T | (Gy B)^T], so
        that Gamma @ lin = [w | v_x | v_y].
    mode : str
        Circulation mode the frame was built for.
    M : ndarray (4, 7n)
        With s = (1, u, w + r_sh_z q, q): s @ M = [V_perp,x | V_perp,y | V_perp,z | V_perp.chat |
        V_perp.n | c_y | c_z] where c = V x ell (y, z components) — everything in the loads that
        is linear in the state.
    Wsum : ndarray (2n, 3)
        [Gamma c_y | Gamma c_z] @ Wsum * rho = (F_yw, F_zw, M_xw about the shoulder line).
    """

    t: float
    centres: np.ndarray
    junctions: np.ndarray
    v_kin: np.ndarray
    chord: np.ndarray
    chat: np.ndarray
    normal: np.ndarray
    ell: np.ndarray
    ds: np.ndarray
    K: np.ndarray
    Gx: np.ndarray
    Gy: np.ndarray
    Bmat: np.ndarray
    half_ca0: np.ndarray
    lin: np.ndarray
    mode: str
    M: np.ndarray  # (4, 7n) state-linear quantities, see build_frames
    Wsum: np.ndarray  # (2n, 3) element-force to total-load weights (without rho)
    _wb: WingBatch  # right-wing batch the instant belongs to
    _k: int  # index in _wb
    _merged: tuple  # merged points / chord / chat / normal at t
    _packed: np.ndarray  # M, lin, Wsum, ell, half_ca0 flattened into one row

    @property
    def wing(self) -> WingGeometry:
        """Full geometry at t (right-wing construction and merged line)."""
        return WingGeometry.from_batch(self._wb, self._k, merged=self._merged)

    @property
    def system_matrix(self) -> np.ndarray:
        """I + D K B of the converged lifting-line equations (n x n)."""
        n = len(self.chord)
        return np.eye(n) + self.half_ca0[:, None] * (self.K @ self.Bmat)


_PACK_FIELDS = ("M", "lin", "Wsum", "ell", "half_ca0")


def _pack(arrays):
    """Copy arrays (G, ...) into one (G, P) buffer; return it and reshaped views of it."""
    G = arrays[0].shape[0]
    sizes = [a[0].size for a in arrays]
    packed = np.empty((G, sum(sizes)))
    views, o = [], 0
    for a, sz in zip(arrays, sizes):
        packed[:, o:o + sz] = a.reshape(G, sz)
        views.append(packed[:, o:o + sz].reshape(a.shape))
        o += sz
    return packed, views


def shed_matrix(n: int) -> np.ndarray:
    """B (n+1, n): gamma_0 = Gamma_0, gamma_k = Gamma_k - Gamma_{k-1}, gamma_n = -Gamma_{n-1}."""
    B = np.zeros((n + 1, n))
    idx = np.arange(n)
    B[idx, idx] = 1.0
    B[idx + 1, idx] = -1.0
    return B


def build_frames(ts, wing: WingParams, gait: GaitParams, disc: DiscretisationParams,
                 aero: AeroParams) -> list:
    """Build the time-only data at the instants ``ts`` (spec §5 steps 1-4, matrices of §8).

    The geometry at every t and t - delta_kin is constructed in one vectorised pass.
    """
    ts = np.atleast_1d(np.asarray(ts, dtype=float))
    T = len(ts)
    wb = build_wings(np.concatenate((ts, ts - disc.delta_kin)), gait, wing, disc)
    ng = wb.n_gap
    bad = ng[:T] != ng[T:]
    if bad.any():
        k = int(np.argmax(bad))
        raise RuntimeError(
            f"merged-line size changed between t and t - delta_kin at t={ts[k]!r} "
            f"(n_gap {ng[k]} vs {ng[T + k]}); kinematic velocity undefined")
    frames = [None] * T
    ng_t = ng[:T]
    groups = [ng_t[0]] if np.all(ng_t == ng_t[0]) else np.unique(ng_t)
    for n_mid in groups:
        (sel,) = np.nonzero(ng_t == n_mid)
        both = np.concatenate((sel, sel + T))
        mg, mc, mch, mn = merge(wb.line[both], wb.chord[both], wb.chat[both], wb.normal[both],
                                int(n_mid), wing.b_half)
        G = len(sel)
        C, J = mg[:G, 1::2], mg[:G, 0::2]
        v_kin = (C - mg[G:, 1::2]) / disc.delta_kin
        if disc.kinematic_difference == "consistent":
            _fix_straddling(v_kin, C, ts[sel], wb.smoothing_passes[sel],
                            wb.smoothing_passes[sel + T], int(n_mid), wing, gait, disc)
        chat, normal, chord = mch[:G, 1::2], mn[:G, 1::2], mc[:G, 1::2]
        ell = _cross(normal, chat)
        ds = _norm(J[:, 1:] - J[:, :-1])
        # Biot-Savart of semi-infinite trailing vortices along z_w, projected on (x_w, y_w)
        dX = C[:, :, None, 0] - J[:, None, :, 0]
        dY = C[:, :, None, 1] - J[:, None, :, 1]
        f4 = 1.0 / (4.0 * math.pi * (dX * dX + dY * dY))
        Gx = dY * f4
        Gy = -dX * f4
        dJx = J[:, 1:, 0] - J[:, :-1, 0]
        dJy = J[:, 1:, 1] - J[:, :-1, 1]
        dl = np.sqrt(dJx * dJx + dJy * dJy)
        Kmat = Gx * (dJy / dl)[:, :, None] + Gy * (-dJx / dl)[:, :, None]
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
        G = len(sel)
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
        # kernel data packed in one row per instant (cheap per-state gathering, FrameStack)
        packed, views = _pack((M, lin, Wsum, ell, half_ca0))
        M, lin, Wsum, ell, half_ca0 = views
        for g, k in enumerate(sel):
            frames[k] = Frame(
                float(ts[k]), C[g], J[g], v_kin[g], chord[g], chat[g], normal[g], ell[g], ds[g],
                Kmat[g], Gx[g], Gy[g], Bm, half_ca0[g], lin[g], aero.circulation,
                M[g], Wsum[g], wb, int(k), (mg[g], mc[g], mch[g], mn[g]), packed[g])
    return frames


def _fix_straddling(v_kin, C, ts, passes_t, passes_back, n_mid, wing, gait, disc):
    """Replace the backward difference by a forward one where [t - delta, t] straddles a
    change of the smoothing pass count of §6.1 (a geometry jump), if [t, t + delta] does not.

    Only for ``DiscretisationParams.kinematic_difference = "consistent"`` (see there).
    """
    bad = np.flatnonzero(np.any(passes_t != passes_back, axis=1))
    if len(bad) == 0:
        return
    wf = build_wings(ts[bad] + disc.delta_kin, gait, wing, disc)
    ok = np.all(wf.smoothing_passes == passes_t[bad], axis=1) & (wf.n_gap == n_mid)
    if not ok.any():
        return
    k = bad[ok]
    mg = merge(wf.line[ok], wf.chord[ok], wf.chat[ok], wf.normal[ok], n_mid, wing.b_half)[0]
    v_kin[k] = (mg[:, 1::2] - C[k]) / disc.delta_kin


def build_frame(t: float, wing: WingParams, gait: GaitParams, disc: DiscretisationParams,
                aero: AeroParams) -> Frame:
    """Time-only data at one instant (see :func:`build_frames`)."""
    return build_frames([t], wing, gait, disc, aero)[0]


class FrameCache:
    """LRU cache of :class:`Frame` objects keyed by the exact float time.

    One cache serves every parameter set sharing (wing, gait, discretisation, aero): the frames do
    not depend on the body constants or on the shoulder offset.
    """

    def __init__(self, wing, gait, disc, aero, maxsize: int = 2048):
        self.wing, self.gait, self.disc, self.aero = wing, gait, disc, aero
        self.maxsize = int(maxsize)
        self._d: OrderedDict = OrderedDict()
        self.hits = 0
        self.misses = 0

    def __call__(self, t: float) -> Frame:
        d = self._d
        fr = d.get(t)
        if fr is not None:
            d.move_to_end(t)
            self.hits += 1
            return fr
        self.misses += 1
        fr = build_frames([t], self.wing, self.gait, self.disc, self.aero)[0]
        d[t] = fr
        if len(d) > self.maxsize:
            d.popitem(last=False)
        return fr

    def prefetch(self, ts, chunk: int = 512) -> int:
        """Build (vectorised) the frames of all times in ``ts`` not yet cached; returns count."""
        ts = np.unique(np.asarray(ts, dtype=float).ravel())
        d = self._d
        missing = [t for t in ts.tolist() if t not in d]
        missing = missing[-self.maxsize:]
        for i in range(0, len(missing), chunk):
            part = missing[i:i + chunk]
            for t, fr in zip(part, build_frames(part, self.wing, self.gait, self.disc,
                                                self.aero)):
                d[t] = fr
            self.misses += len(part)
            while len(d) > self.maxsize:
                d.popitem(last=False)
        return len(missing)

    def __contains__(self, t):
        return t in self._d

    def __len__(self):
        return len(self._d)

    def clear(self):
        self._d.clear()
        self.hits = self.misses = 0

    def info(self) -> dict:
        return {"size": len(self._d), "maxsize": self.maxsize, "hits": self.hits,
                "misses": self.misses}


# ---------------------------------------------------------------------------------------------
# circulation
# ---------------------------------------------------------------------------------------------
def _mm(a, B):
    """a @ B for one shared matrix B (k, m), or per-state matrices B (N, k, m) with a (N, k)
    or (N, d, k)."""
    if B.ndim == 2 or a.ndim == 3:
        return a @ B
    return (a[:, None, :] @ B)[:, 0, :]


class FrameStack:
    """Per-state stack of frames (leading axis N) for evaluating states at distinct times in one
    vectorised kernel call. Has the attributes of :class:`Frame` used by :func:`loads_batch`."""

    stacked = True

    def __init__(self, frames, index=None):
        f0 = frames[0]
        self.mode = f0.mode
        pk = np.stack([f._packed for f in frames])
        if index is not None:
            pk = pk[index]
        N, o = len(pk), 0
        for name in _PACK_FIELDS:
            ref = getattr(f0, name)
            setattr(self, name, pk[:, o:o + ref.size].reshape((N,) + ref.shape))
            o += ref.size
        self.ell_c = tuple(self.ell[..., k] for k in range(3))


def _parity_iteration(fr: Frame, U, alpha, dg, tol, max_passes, relax):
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


# ---------------------------------------------------------------------------------------------
# state-dependent kernel
# ---------------------------------------------------------------------------------------------
def loads_batch(fr: Frame, X: np.ndarray, r_sh_z: float, rho: float, aero: AeroParams,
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
    stacked = getattr(fr, "stacked", False)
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
