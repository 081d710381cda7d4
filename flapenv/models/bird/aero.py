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

from .lifting_line import WingGeometry, build_wing
from .params import AeroParams, DiscretisationParams, GaitParams, WingParams

__all__ = ["Frame", "build_frame", "FrameCache", "loads_batch"]


@dataclass(frozen=True)
class Frame:
    """Time-only data of one instant (wing frame W; arrays over the 16 elements).

    Attributes
    ----------
    t : float
    wing : WingGeometry
        Geometry at t (the one at t - delta_kin is discarded after use).
    centres, junctions : ndarray (16, 3), (17, 3)
        Element centres C_i and junctions J_k of the merged line (shoulder-frame origin).
    v_kin : ndarray (16, 3)
        Kinematic velocity of the centres (backward difference, spec §7) [m/s].
    chord, chat, normal, ell, ds : ndarray
        Element chord [m], unit chord direction, normal n (not unit), line direction
        ell = n x chat (not unit), element length |J_{i+1} - J_i| [m].
    K : ndarray (16, 17)
        Downwash influence of unit trailing vortices at the junctions (spec §8).
    Gx, Gy : ndarray (16, 17)
        x_w / y_w induced velocity of unit trailing vortices.
    Bmat : ndarray (17, 16)
        Shed strengths from element circulations, gamma = B Gamma.
    half_ca0 : ndarray (16,)
        D = 1/2 a0 c.
    lin : ndarray (16, 48)
        Direct mode: [S^T | (Gx B S)^T | (Gy B S)^T] with S = (I + D K B)^{-1} D, so that
        (U alpha) @ lin = [Gamma | v_x | v_y]. Parity mode: [(K B)^T | (Gx B)^T | (Gy B)^T], so
        that Gamma @ lin = [w | v_x | v_y].
    """

    t: float
    wing: WingGeometry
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
    # component views (contiguous) for the state kernel
    _c: dict

    @property
    def system_matrix(self) -> np.ndarray:
        """I + D K B of the converged lifting-line equations (16 x 16)."""
        n = len(self.chord)
        return np.eye(n) + self.half_ca0[:, None] * (self.K @ self.Bmat)


def shed_matrix(n: int) -> np.ndarray:
    """B (n+1, n): gamma_0 = Gamma_0, gamma_k = Gamma_k - Gamma_{k-1}, gamma_n = -Gamma_{n-1}."""
    B = np.zeros((n + 1, n))
    idx = np.arange(n)
    B[idx, idx] = 1.0
    B[idx + 1, idx] = -1.0
    return B


def build_frame(t: float, wing: WingParams, gait: GaitParams, disc: DiscretisationParams,
                aero: AeroParams) -> Frame:
    """Build all time-only data at ``t`` (spec §5 steps 1-4 and the matrices of §8)."""
    g = build_wing(t, gait, wing, disc)
    g0 = build_wing(t - disc.delta_kin, gait, wing, disc)
    C, J = g.centres, g.junctions
    if g0.centres.shape != C.shape:
        raise RuntimeError(
            f"merged-line size changed between t and t - delta_kin at t={t!r} "
            f"(n_gap {g.n_gap} vs {g0.n_gap}); kinematic velocity undefined"
        )
    v_kin = (C - g0.centres) / disc.delta_kin
    chat, normal, chord = g.centre_chat, g.centre_normal, g.centre_chord
    ell = np.cross(normal, chat)
    ds = np.linalg.norm(np.diff(J, axis=0), axis=1)

    # Biot-Savart of semi-infinite trailing vortices along z_w, projected on (x_w, y_w)
    dX = C[:, 0, None] - J[None, :, 0]
    dY = C[:, 1, None] - J[None, :, 1]
    f4 = 1.0 / (4.0 * math.pi * (dX * dX + dY * dY))
    Gx = dY * f4
    Gy = -dX * f4
    dJx = np.diff(J[:, 0])
    dJy = np.diff(J[:, 1])
    dl = np.sqrt(dJx * dJx + dJy * dJy)
    dirx, diry = dJy / dl, -dJx / dl
    K = Gx * dirx[:, None] + Gy * diry[:, None]
    n = len(C)
    Bm = shed_matrix(n)
    KB, GBx, GBy = K @ Bm, Gx @ Bm, Gy @ Bm
    half_ca0 = 0.5 * aero.lift_slope * chord

    if aero.circulation == "direct":
        S = np.linalg.solve(np.eye(n) + half_ca0[:, None] * KB, np.diag(half_ca0))
        lin = np.hstack((S.T, (GBx @ S).T, (GBy @ S).T))
    else:
        lin = np.hstack((KB.T, GBx.T, GBy.T))
    lin = np.ascontiguousarray(lin)

    comps = {
        "vkx": v_kin[:, 0].copy(), "vky": v_kin[:, 1].copy(), "vkz": v_kin[:, 2].copy(),
        "Cy": C[:, 1].copy(), "Cz": C[:, 2].copy(),
        "lx": ell[:, 0].copy(), "ly": ell[:, 1].copy(), "lz": ell[:, 2].copy(),
        "cx": chat[:, 0].copy(), "cy": chat[:, 1].copy(), "cz": chat[:, 2].copy(),
        "nx": normal[:, 0].copy(), "ny": normal[:, 1].copy(), "nz": normal[:, 2].copy(),
    }
    return Frame(float(t), g, C, J, v_kin, chord, chat, normal, ell, ds, K, Gx, Gy, Bm,
                 half_ca0, lin, aero.circulation, comps)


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
        fr = build_frame(t, self.wing, self.gait, self.disc, self.aero)
        d[t] = fr
        if len(d) > self.maxsize:
            d.popitem(last=False)
        return fr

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
def _parity_iteration(fr: Frame, U, alpha, dg, tol, max_passes, relax):
    """The authors' relaxed fixed point, batched over states with per-state stopping (spec §8).

    Returns Gamma (N, n), v_x, v_y (N, n) (induced velocity of the *previous* iterate on a normal
    exit), passes (N,), and the tangents (N, 3, n) if ``dg`` is given (same pass counts).
    """
    N, n = U.shape
    lin = fr.lin
    hc = fr.half_ca0
    half_Uca0 = hc * U
    gam = np.zeros((N, n))
    vx = np.zeros((N, n))
    vy = np.zeros((N, n))
    eps_prev = np.full(N, np.inf)
    active = np.ones(N, dtype=bool)
    passes = np.zeros(N, dtype=int)
    tangent = dg is not None
    if tangent:
        dgam = np.zeros(dg.shape)
        dvx = np.zeros(dg.shape)
        dvy = np.zeros(dg.shape)
        hdg = hc * dg
    for _ in range(max_passes):
        if not active.any():
            break
        out = gam @ lin
        w = out[:, :n]
        g_tilde = half_Uca0 * (alpha - w / U)
        g_new = relax * g_tilde + (1.0 - relax) * gam
        with np.errstate(invalid="ignore", divide="ignore"):
            eps = np.mean(np.abs(gam - g_new), axis=1) / np.mean(np.abs(g_new), axis=1)
        reject = active & (eps > eps_prev)
        accept = active & ~reject
        a1 = active[:, None]
        vx = np.where(a1, out[:, n:2 * n], vx)
        vy = np.where(a1, out[:, 2 * n:], vy)
        if tangent:
            dout = dgam @ lin
            a2 = active[:, None, None]
            dvx = np.where(a2, dout[..., n:2 * n], dvx)
            dvy = np.where(a2, dout[..., 2 * n:], dvy)
            dg_new = relax * (hdg - hc * dout[..., :n]) + (1.0 - relax) * dgam
            dgam = np.where(accept[:, None, None], dg_new, dgam)
        gam = np.where(accept[:, None], g_new, gam)
        eps_prev = np.where(accept, eps, eps_prev)
        passes += active
        active = accept & (eps > tol)
    if tangent:
        return gam, vx, vy, passes, (dgam, dvx, dvy)
    return gam, vx, vy, passes, None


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
        circulation model (forward-mode through the direct solve or through the parity passes).
    details : bool
        Also return a dict of per-element intermediate quantities.

    Returns
    -------
    L : ndarray (N, 3)
    dL : ndarray (N, 3, 3) or None
    info : dict or None
    """
    c = fr._c
    u = X[:, 0:1]
    w = X[:, 1:2]
    q = X[:, 2:3]
    ry = c["Cy"]
    rz = c["Cz"] + r_sh_z
    lx, ly, lz = c["lx"], c["ly"], c["lz"]
    # V = U_inf - (Omega x r + v_kin), U_inf = (0, w, u), Omega x r = (0, -q r_z, q r_y)
    Vx = np.broadcast_to(-c["vkx"], (X.shape[0], len(ry)))
    Vy = w + q * rz - c["vky"]
    Vz = u - q * ry - c["vkz"]
    lv = lx * Vx + ly * Vy + lz * Vz
    Px = Vx - lx * lv
    Py = Vy - ly * lv
    Pz = Vz - lz * lv
    U = np.sqrt(Px * Px + Py * Py + Pz * Pz)
    a = Px * c["cx"] + Py * c["cy"] + Pz * c["cz"]
    b = Px * c["nx"] + Py * c["ny"] + Pz * c["nz"]
    alpha = np.arctan2(b, a)
    g = U * alpha

    n = len(ry)
    if derivative:
        # dV per direction (u, w, q): (3, 3 comps, n); dV⊥ = dV - ell (ell . dV), state-free
        zeros, ones = np.zeros(n), np.ones(n)
        dVy = np.stack((zeros, ones, rz))
        dVz = np.stack((ones, zeros, -ry))
        dlv = ly * dVy + lz * dVz
        dPx = -lx * dlv
        dPy = dVy - ly * dlv
        dPz = dVz - lz * dlv
        da = dPx * c["cx"] + dPy * c["cy"] + dPz * c["cz"]
        db = dPx * c["nx"] + dPy * c["ny"] + dPz * c["nz"]
        Pxe, Pye, Pze = Px[:, None], Py[:, None], Pz[:, None]
        Ue, ae, be = U[:, None], a[:, None], b[:, None]
        dU = (Pxe * dPx + Pye * dPy + Pze * dPz) / Ue
        dalpha = (ae * db - be * da) / (ae * ae + be * be)
        dg = alpha[:, None] * dU + Ue * dalpha  # (N, 3, n)

    passes = None
    dsol = None
    if fr.mode == "direct":
        out = g @ fr.lin
        gam, vx, vy = out[:, :n], out[:, n:2 * n], out[:, 2 * n:]
        if derivative:
            dout = dg @ fr.lin
            dsol = (dout[..., :n], dout[..., n:2 * n], dout[..., 2 * n:])
    else:
        gam, vx, vy, passes, dsol = _parity_iteration(
            fr, U, alpha, dg if derivative else None, aero.circulation_tol,
            aero.circulation_max_passes, aero.relaxation)

    # F_i = rho Gamma_i ((V_i + v_i) x ell_i) ds_i ; only the y_w, z_w components are needed
    Wx = Vx + vx
    Wy = Vy + vy
    Wz = Vz
    rds = rho * fr.ds
    cy_ = Wz * lx - Wx * lz
    cz_ = Wx * ly - Wy * lx
    Fy_i = rds * gam * cy_
    Fz_i = rds * gam * cz_
    L = np.empty((X.shape[0], 3))
    L[:, 0] = Fy_i.sum(axis=1)
    L[:, 1] = Fz_i.sum(axis=1)
    L[:, 2] = (ry * Fz_i - rz * Fy_i).sum(axis=1)

    dL = None
    if derivative:
        dgam, dvx, dvy = dsol
        dWx = dvx
        dWy = dVy + dvy
        dWz = dVz
        ge = gam[:, None]
        dFy = rds * (dgam * cy_[:, None] + ge * (dWz * lx - dWx * lz))
        dFz = rds * (dgam * cz_[:, None] + ge * (dWx * ly - dWy * lx))
        dL = np.empty((X.shape[0], 3, 3))
        dL[:, 0, :] = dFy.sum(axis=2)
        dL[:, 1, :] = dFz.sum(axis=2)
        dL[:, 2, :] = (ry * dFz - rz * dFy).sum(axis=2)

    info = None
    if details:
        Fx_i = rds * gam * (Wy * lz - Wz * ly)
        info = {
            "V": np.stack((Vx, Vy, Vz), axis=-1), "U": U, "alpha": alpha, "gamma": gam,
            "v_induced": np.stack((vx, vy, np.zeros_like(vx)), axis=-1),
            "F_elements": np.stack((Fx_i, Fy_i, Fz_i), axis=-1),
            "Fx_w": Fx_i.sum(axis=1), "passes": passes,
            "lever_arm": np.stack((fr.centres[:, 0], ry, rz), axis=-1),
        }
    return L, dL, info
