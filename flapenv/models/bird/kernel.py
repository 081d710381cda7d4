"""The compiled bird physics (numba): one per-member kernel for every load evaluation of the
package — :class:`~flapenv.models.bird.model.BirdModel` (analyses, shooting, Floquet) and
:class:`~flapenv.models.bird.actuated.BirdFlier` (environments).

Per member, from the time-only shape tables of :mod:`.tables` (slot ``s``) and the member's
flapping amplitude ``A`` [rad], shoulder offset ``r_sh_z`` [m], state, wind and mass/inertia
scales:

1. **geometry** (spec §4.3, §6.4, §7, §8): rotation of the shape vectors by
   Rx(shoulder_x(t)) Rz(shoulder_z(t; A)); element centres, chords, normals, line directions,
   kinematic velocity (backward difference with the table's t_o), element lengths; the folded
   Biot–Savart influence of the trailing vortices and the lifting-line system, LU-factorised
   with partial pivoting (direct mode). Depends on (slot, A) only and is reused across members
   and RK4 stages sharing them.
2. **loads** (spec §7-§9): relative velocity, profile velocity, angle of attack, circulation
   (direct solve, or the authors' relaxed fixed point in parity mode), induced velocity, element
   forces, body-axis totals (F_x', F_z', M_y'), optionally with their exact forward-mode
   derivatives w.r.t. (u, w, q) (three tangent directions carried through atan2, |V_perp|, the
   solve or the same number of parity passes, and the induced velocity).
3. **rigid body** (spec §3) and the stability matrix (spec §11 with the correct -g sin(theta),
   paper eq. 22 prints +), plus the theta column that an inertial wind adds.

**Mirror symmetry (spec §6.4).** For longitudinal states the merged line, the flow and hence the
circulation are symmetric (Gamma_i = Gamma_{15-i}; the shed strength at the body mid point is 0),
so the 16x16 system of §8 is solved as the equivalent 8x8 system of the right wing with the
mirrored trailing vortices folded in, and the totals are twice the right-wing sums (F_xw = 0).
Identical to the full system up to round-off (``tests/models/test_bird_kernel.py`` compares with the
full-system numpy oracle ``tests/models/_bird_oracle.py``).

**Wind** (inertial, W_x forward-horizontal, W_z down [m/s], uniform around the bird): the loads
are those at the air-relative velocity (u - W_x', w - W_z', q) with the body-axis wind of
:func:`body_wind`; the state (u, w) stays the inertial velocity in body axes, so the equations of
motion are unchanged.

All kernels are ``fastmath`` off, serial, with numpy's floating-point error model (a
non-finite state gives non-finite outputs, never an exception). Batched entry points:
:func:`f_batch` (field, loads, optionally derivatives and Jacobian), :func:`advance_batch`
(classical RK4 with inputs held, geometry shared by the stages, non-finite members frozen) and
:func:`details_batch` (per-element diagnostics). Arguments must be C-contiguous writable arrays
(:func:`as_arg`): one compiled signature per entry point, cached on disk by
:mod:`flapenv.models._jit`. :func:`warm_up` runs at import (numba's per-process initialisation,
~0.3 s, is then not paid inside the first solve).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import announce_compile, njit

__all__ = ["pack_params", "body_wind", "as_arg", "warm_up", "f_batch", "advance_batch",
           "details_batch", "right_wing_batch", "N_DETAILS", "DETAIL_ROWS"]

_INV_4PI = 1.0 / (4.0 * math.pi)

# layout of the parameter vector ``par`` (pack_params)
_Q0, _PH, _OM, _B, _RHO, _M, _I, _G, _MODE, _TOL, _MAXP, _RELAX = range(12)

#: Rows of the per-element diagnostics of :func:`details_batch` (right wing, rho included).
DETAIL_ROWS = ("U", "alpha", "gamma", "V_x", "V_y", "V_z", "v_x", "v_y", "F_x", "F_y", "F_z")
N_DETAILS = len(DETAIL_ROWS)


def pack_params(p) -> np.ndarray:
    """The kernel's parameter vector of a :class:`~flapenv.models.bird.params.BirdParams`:
    shoulder_z law (q0, phase, omega), b_half, rho, mass, I_yy, g, circulation mode (0 direct,
    1 parity), parity tolerance, pass limit, relaxation."""
    law = p.gait.shoulder_z
    mode = 0.0 if p.aero.circulation == "direct" else 1.0
    return np.array([law.q0, law.phase, p.gait.omega, p.wing.b_half, p.body.rho, p.body.mass,
                     p.body.I_yy, p.body.g, mode, p.aero.circulation_tol,
                     float(p.aero.circulation_max_passes), p.aero.relaxation])


def body_wind(theta, wind):
    """Body-axis components (W_x', W_z') of an inertial wind (W_x forward, W_z down) [m/s].

    The body axes (spec §2: x' forward, z' down) pitched nose-up by theta are, in inertial
    (x forward, z down) components, x' = (cos th, -sin th), z' = (sin th, cos th) (consistent
    with :func:`~flapenv.models.bird.model.fixed_frame_velocities`), so
    W_x' = W_x cos(theta) - W_z sin(theta), W_z' = W_x sin(theta) + W_z cos(theta).
    """
    wind = np.asarray(wind, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    wx, wz = wind[..., 0], wind[..., 1]
    return wx * c - wz * s, wx * s + wz * c


# ---------------------------------------------------------------------------------------------
# work arrays: a few multi-dimensional float arrays indexed by row constants (no tuples of
# arrays or array views in the hot loops: their reference counting cost as much as the
# arithmetic). The helpers below never allocate and are compiled with ``_nrt=False``: numba
# otherwise increments/decrements (atomically) the reference count of every array argument on
# entry/exit of each non-inlined call, which was ~40% of an RK4 step; the batched entry points,
# which allocate the work arrays, keep the runtime.
# ---------------------------------------------------------------------------------------------
# geometry rows GV[g, row, i] (element i of the right wing)
_CY, _CZ, _VK, _CH, _NR, _EL, _DS, _HC = 0, 1, 2, 5, 8, 11, 14, 15  # vectors take rows r..r+2
_NGV = 16
# geometry matrices GM[g, which, i, k]: folded influence Hx, Hy; the system (LU factors in
# direct mode, D K B in parity mode); pivots GP[g, k]
_HX, _HY, _SYS = 0, 1, 2
# state rows WS[row, i]: V_x, V_y, V_z, rhs = D U alpha, Gamma, previous Gamma, new Gamma, shed
# strengths; then the tangents (rows r + j for direction j = u, w, q) of rhs, Gamma, previous
# Gamma, new Gamma, shed strengths
_VX, _VY, _VZ, _RHS, _GAM, _GPV, _GNEW, _GR = 0, 1, 2, 3, 4, 5, 6, 7
_DRHS, _DGAM, _DGPV, _DGNEW, _DGR = 8, 11, 14, 17, 20
_NWS = 23


@njit(error_model="numpy")
def _work(tab, nw):
    """``nw`` geometry workspaces (GV, GM, GP), one state workspace WS, and the rotation scratch
    V (3, nv), Co (3, h) for the tables ``tab``."""
    h = tab[3].shape[1]
    return (np.empty((nw, _NGV, h)), np.empty((nw, 3, h, h)), np.empty((nw, h), dtype=np.int64),
            np.empty((_NWS, h)), np.empty((3, tab[0].shape[2])), np.empty((3, h)))


# ---------------------------------------------------------------------------------------------
# dense 8x8 algebra on workspace rows
# ---------------------------------------------------------------------------------------------
@njit(error_model="numpy", _nrt=False)
def _lu_factor(GM, GP, g):
    """In-place LU with partial pivoting of the system GM[g, _SYS] (row swaps in GP[g])."""
    h = GM.shape[2]
    for k in range(h):
        p = k
        amax = abs(GM[g, _SYS, k, k])
        for i in range(k + 1, h):
            v = abs(GM[g, _SYS, i, k])
            if v > amax:
                amax = v
                p = i
        GP[g, k] = p
        if p != k:
            for j in range(h):
                tmp = GM[g, _SYS, k, j]
                GM[g, _SYS, k, j] = GM[g, _SYS, p, j]
                GM[g, _SYS, p, j] = tmp
        inv = 1.0 / GM[g, _SYS, k, k]
        for i in range(k + 1, h):
            lik = GM[g, _SYS, i, k] * inv
            GM[g, _SYS, i, k] = lik
            for j in range(k + 1, h):
                GM[g, _SYS, i, j] -= lik * GM[g, _SYS, k, j]


@njit(error_model="numpy", _nrt=False)
def _lu_solve(GM, GP, g, WS, r):
    """Solve in place (right-hand side WS[r]) with the factors of :func:`_lu_factor`."""
    h = GM.shape[2]
    for k in range(h):
        p = GP[g, k]
        if p != k:
            tmp = WS[r, k]
            WS[r, k] = WS[r, p]
            WS[r, p] = tmp
    for i in range(1, h):
        s = WS[r, i]
        for j in range(i):
            s -= GM[g, _SYS, i, j] * WS[r, j]
        WS[r, i] = s
    for i in range(h - 1, -1, -1):
        s = WS[r, i]
        for j in range(i + 1, h):
            s -= GM[g, _SYS, i, j] * WS[r, j]
        WS[r, i] = s / GM[g, _SYS, i, i]


# ---------------------------------------------------------------------------------------------
# geometry of one (slot, amplitude)
# ---------------------------------------------------------------------------------------------
@njit(error_model="numpy", _nrt=False)
def _rotated(tab, s, A, par, V, Co):
    """Rotated shape vectors of slot ``s`` at amplitude ``A`` [rad] (spec §4.3):
    V (3, nv) = Rx(sx(t)) Rz(sz(t)) S(t), Co (3, h) = the centres at t_o likewise, with
    sz(t) = q0 + A sin(omega t + phase) (as kinematics.joint_angle_array)."""
    S, So, rx, hct, sodt, tt = tab
    q0 = par[_Q0]
    ph = par[_PH]
    om = par[_OM]
    for which in range(2):
        src = S if which == 0 else So
        out = V if which == 0 else Co
        z = q0 + A * math.sin(om * tt[s, which] + ph)
        c = math.cos(z)
        sn = math.sin(z)
        ca = rx[s, 2 * which]
        sa = rx[s, 2 * which + 1]
        for v in range(src.shape[2]):
            v0 = src[s, 0, v]
            v1 = src[s, 1, v]
            v2 = src[s, 2, v]
            a = sn * v0 + c * v1  # Rz(z), then Rx: y -> ca y - sa z, z -> sa y + ca z
            out[0, v] = c * v0 - sn * v1
            out[1, v] = ca * a - sa * v2
            out[2, v] = sa * a + ca * v2


@njit(error_model="numpy", _nrt=False)
def _geometry(tab, s, A, par, GV, GM, GP, g, V, Co, direct):
    """Fill geometry workspace ``g`` for slot ``s`` and amplitude ``A`` [rad]."""
    h = GV.shape[2]
    n = 2 * h
    hct = tab[3]
    sod = tab[4][s]
    b = par[_B]
    _rotated(tab, s, A, par, V, Co)
    for i in range(h):
        ci = 2 * i
        GV[g, _CY, i] = V[1, ci]
        GV[g, _CZ, i] = V[2, ci]
        for c in range(3):
            GV[g, _VK + c, i] = (V[c, ci] - Co[c, i]) * sod  # kinematic velocity (spec §7)
            GV[g, _CH + c, i] = V[c, n + i]
            GV[g, _NR + c, i] = V[c, n + h + i]
            GV[g, _EL + c, i] = V[c, n + 2 * h + i]
        GV[g, _HC, i] = hct[s, i]
    for i in range(h):
        # element segment; the root element starts at the body mid point (-b, C_y0, C_z0)
        if i == 0:
            dx = V[0, 1] + b
            dy = V[1, 1] - V[1, 0]
            dz = V[2, 1] - V[2, 0]
        else:
            dx = V[0, 2 * i + 1] - V[0, 2 * i - 1]
            dy = V[1, 2 * i + 1] - V[1, 2 * i - 1]
            dz = V[2, 2 * i + 1] - V[2, 2 * i - 1]
        dl2 = dx * dx + dy * dy
        GV[g, _DS, i] = math.sqrt(dl2 + dz * dz)
        dl = math.sqrt(dl2)
        # downwash direction (dJy, -dJx)/dl, with D = a0 c / 2 folded in
        hci = GV[g, _HC, i]
        dxn = dy / dl * hci
        dyn = dx / dl * hci
        # folded Biot-Savart (spec §8): right junction k minus its mirror image, which carries
        # the opposite shed strength; (Hx, Hy)[i, k] = induced (v_x, v_y) per unit gamma_k
        Xc = V[0, 2 * i] + b
        Yc = V[1, 2 * i]
        for k in range(h):
            Xj = V[0, 2 * k + 1] + b
            dXr = Xc - Xj
            dXl = Xc + Xj
            dY = Yc - V[1, 2 * k + 1]
            dY2 = dY * dY
            d2r = dXr * dXr + dY2
            d2l = dXl * dXl + dY2
            f = _INV_4PI / (d2r * d2l)  # one division for both: fr = 1/(4 pi d2r), fl likewise
            fr = f * d2l
            fl = f * d2r
            hx = (fr - fl) * dY
            hy = dXl * fl - dXr * fr
            GM[g, _HX, i, k] = hx
            GM[g, _HY, i, k] = hy
            GM[g, _SYS, i, k] = hx * dxn - hy * dyn  # D K (folded), row i
        # (D K B)[i, j] for symmetric Gamma: shed strength gamma_R[k] = Gamma_R[k+1] - Gamma_R[k]
        for j in range(h - 1, 0, -1):
            GM[g, _SYS, i, j] = GM[g, _SYS, i, j - 1] - GM[g, _SYS, i, j]
        GM[g, _SYS, i, 0] = -GM[g, _SYS, i, 0]
        if direct:
            GM[g, _SYS, i, i] += 1.0
    if direct:
        _lu_factor(GM, GP, g)


# ---------------------------------------------------------------------------------------------
# circulation: the authors' relaxed fixed point (parity mode)
# ---------------------------------------------------------------------------------------------
@njit(error_model="numpy", _nrt=False)
def _parity(GM, g, WS, nd, par):
    """The authors' under-relaxed iteration (spec §8) on the folded system D K B = GM[g, _SYS].

    Gamma^(0) = 0; pass m: Gamma_new = relax (rhs - D K B Gamma^(m-1)) + (1 - relax)
    Gamma^(m-1), eps = sum|Gamma^(m-1) - Gamma_new| / sum|Gamma_new| (the ratio of means of the
    full line, by symmetry); stop keeping Gamma^(m-1) if eps grew, else accept Gamma_new and
    stop when eps <= tol or after the pass limit. Row _GPV gets Gamma^(m-1), the iterate the
    induced velocity of the loads is computed from (one behind on a normal exit). The ``nd``
    tangents go through the same passes (exact derivative at fixed pass count). Returns the pass
    count.
    """
    h = WS.shape[1]
    relax = par[_RELAX]
    keep = 1.0 - relax
    tol = par[_TOL]
    maxp = int(par[_MAXP])
    for i in range(h):
        WS[_GAM, i] = 0.0
        for d in range(nd):
            WS[_DGAM + d, i] = 0.0
    eps_prev = np.inf
    passes = maxp
    for m in range(1, maxp + 1):
        num = 0.0
        den = 0.0
        for i in range(h):
            w = 0.0
            for j in range(h):
                w += GM[g, _SYS, i, j] * WS[_GAM, j]
            gn = relax * (WS[_RHS, i] - w) + keep * WS[_GAM, i]
            WS[_GNEW, i] = gn
            num += abs(WS[_GAM, i] - gn)
            den += abs(gn)
        for d in range(nd):
            for i in range(h):
                w = 0.0
                for j in range(h):
                    w += GM[g, _SYS, i, j] * WS[_DGAM + d, j]
                WS[_DGNEW + d, i] = relax * (WS[_DRHS + d, i] - w) + keep * WS[_DGAM + d, i]
        eps = num / den
        reject = eps > eps_prev
        stop = reject or not (eps > tol) or m == maxp
        if stop:
            passes = m
            for i in range(h):
                WS[_GPV, i] = WS[_GAM, i]
                for d in range(nd):
                    WS[_DGPV + d, i] = WS[_DGAM + d, i]
        if not reject:
            for i in range(h):
                WS[_GAM, i] = WS[_GNEW, i]
                for d in range(nd):
                    WS[_DGAM + d, i] = WS[_DGNEW + d, i]
        if stop:
            break
        eps_prev = eps
    return passes


# ---------------------------------------------------------------------------------------------
# loads of one member
# ---------------------------------------------------------------------------------------------
@njit(error_model="numpy", _nrt=False)
def _dV(j, rze, cy):
    """(dV_y, dV_z) of the relative velocity per unit u (j=0), w (1), q (2); dV_x = 0."""
    if j == 0:
        return 0.0, 1.0
    if j == 1:
        return 1.0, 0.0
    return rze, -cy


@njit(error_model="numpy", _nrt=False)
def _loads(GV, GM, GP, g, rz, ur, wr, q, par, deriv, WS, L, dL, det, want_det):
    """Body loads L = (F_x', F_z', M_y') of one member at air-relative (ur, wr) and pitch rate q
    with geometry workspace ``g``; dL[i, j] = dL_i/d(u, w, q)_j if ``deriv``; per-element
    diagnostics (right wing, :data:`DETAIL_ROWS`) into ``det`` (N_DETAILS, h) if ``want_det``.
    Returns the parity pass count (0 in direct mode)."""
    h = GV.shape[2]
    for i in range(h):
        # relative air velocity V = U_inf - Omega x r - v_kin, U_inf = (0, w, u), lever arm from
        # G r = (., C_y, C_z + r_sh_z) (spec §7)
        rze = GV[g, _CZ, i] + rz
        cyi = GV[g, _CY, i]
        vx = -GV[g, _VK, i]
        vy = wr + q * rze - GV[g, _VK + 1, i]
        vz = ur - q * cyi - GV[g, _VK + 2, i]
        lx = GV[g, _EL, i]
        ly = GV[g, _EL + 1, i]
        lz = GV[g, _EL + 2, i]
        c0 = GV[g, _CH, i]
        c1 = GV[g, _CH + 1, i]
        c2 = GV[g, _CH + 2, i]
        n0 = GV[g, _NR, i]
        n1 = GV[g, _NR + 1, i]
        n2 = GV[g, _NR + 2, i]
        hci = GV[g, _HC, i]
        lV = lx * vx + ly * vy + lz * vz
        px = vx - lx * lV  # V_perp = V - ell (ell . V)
        py = vy - ly * lV
        pz = vz - lz * lV
        U = math.sqrt(px * px + py * py + pz * pz)
        a = px * c0 + py * c1 + pz * c2
        bb = px * n0 + py * n1 + pz * n2
        al = math.atan2(bb, a)
        WS[_RHS, i] = al * U * hci
        WS[_VX, i] = vx
        WS[_VY, i] = vy
        WS[_VZ, i] = vz
        if want_det:
            det[0, i] = U
            det[1, i] = al
        if deriv:
            ab = a * a + bb * bb
            for j in range(3):
                dvy, dvz = _dV(j, rze, cyi)
                dlV = ly * dvy + lz * dvz
                dpx = -lx * dlV
                dpy = dvy - ly * dlV
                dpz = dvz - lz * dlV
                dU = (px * dpx + py * dpy + pz * dpz) / U
                da = dpx * c0 + dpy * c1 + dpz * c2
                db = dpx * n0 + dpy * n1 + dpz * n2
                WS[_DRHS + j, i] = hci * (dU * al + U * ((a * db - bb * da) / ab))

    passes = 0
    nd = 3 if deriv else 0
    if par[_MODE] == 0.0:  # converged lifting line: (I + D K B) Gamma = D U alpha
        for i in range(h):
            WS[_GAM, i] = WS[_RHS, i]
            for j in range(nd):
                WS[_DGAM + j, i] = WS[_DRHS + j, i]
        _lu_solve(GM, GP, g, WS, _GAM)
        for j in range(nd):
            _lu_solve(GM, GP, g, WS, _DGAM + j)
        src = _GAM
        dsrc = _DGAM
    else:
        passes = _parity(GM, g, WS, nd, par)
        src = _GPV
        dsrc = _DGPV

    # shed strengths of the right junctions, gamma_R[k] = src[k+1] - src[k] (src[h] = 0)
    for k in range(h - 1):
        WS[_GR, k] = WS[src, k + 1] - WS[src, k]
    WS[_GR, h - 1] = -WS[src, h - 1]
    for j in range(nd):
        for k in range(h - 1):
            WS[_DGR + j, k] = WS[dsrc + j, k + 1] - WS[dsrc + j, k]
        WS[_DGR + j, h - 1] = -WS[dsrc + j, h - 1]
        for r in range(3):
            dL[r, j] = 0.0
    rho = par[_RHO]
    sFy = 0.0
    sFz = 0.0
    sM = 0.0
    for i in range(h):
        ix = 0.0
        iy = 0.0
        for k in range(h):
            ix += GM[g, _HX, i, k] * WS[_GR, k]
            iy += GM[g, _HY, i, k] * WS[_GR, k]
        Wx = ix + WS[_VX, i]  # W = V + v_induced (no z_w component)
        Wy = iy + WS[_VY, i]
        Vz = WS[_VZ, i]
        lx = GV[g, _EL, i]
        ly = GV[g, _EL + 1, i]
        lz = GV[g, _EL + 2, i]
        gam = WS[_GAM, i]
        dsi = GV[g, _DS, i]
        cyi = GV[g, _CY, i]
        # F_i = rho Gamma_i ds_i (W x ell) (spec §9)
        cy = Vz * lx - Wx * lz
        cz = Wx * ly - Wy * lx
        gd = gam * dsi
        Fy = gd * cy
        Fz = gd * cz
        rze = GV[g, _CZ, i] + rz
        sFy += Fy
        sFz += Fz
        sM += cyi * Fz - rze * Fy
        if want_det:
            det[2, i] = gam
            det[3, i] = WS[_VX, i]
            det[4, i] = WS[_VY, i]
            det[5, i] = Vz
            det[6, i] = ix
            det[7, i] = iy
            det[8, i] = rho * gd * (Wy * lz - Vz * ly)
            det[9, i] = rho * Fy
            det[10, i] = rho * Fz
        for j in range(nd):
            dvy, dvz = _dV(j, rze, cyi)
            dWx = 0.0
            dWy = 0.0
            for k in range(h):
                dWx += GM[g, _HX, i, k] * WS[_DGR + j, k]
                dWy += GM[g, _HY, i, k] * WS[_DGR + j, k]
            dWy += dvy
            dcy = dvz * lx - dWx * lz
            dcz = dWx * ly - dWy * lx
            dgam = WS[_DGAM + j, i]
            dFy = dsi * (dgam * cy + gam * dcy)
            dFz = dsi * (dgam * cz + gam * dcz)
            dL[0, j] += dFz
            dL[1, j] += dFy
            dL[2, j] += cyi * dFz - rze * dFy
    # both wings (mirror symmetry); F_x' = -F_zw, F_z' = -F_yw, M_y' = M_xw about G (spec §2)
    two_rho = 2.0 * rho
    L[0] = sFz * -two_rho
    L[1] = sFy * -two_rho
    L[2] = sM * two_rho
    for j in range(nd):
        dL[0, j] *= -two_rho
        dL[1, j] *= -two_rho
        dL[2, j] *= two_rho
    return passes


@njit(error_model="numpy", _nrt=False)
def _member(GV, GM, GP, g, x, rz, ms, Is, wx, wz, has_wind, par, deriv, WS, L, dL, F, J, det):
    """Loads (at the air-relative velocity), field (spec §3) and, if ``deriv``, the stability
    matrix (spec §11) of one member with geometry workspace ``g``."""
    u = x[0]
    w = x[1]
    q = x[2]
    th = x[3]
    st = math.sin(th)
    ct = math.cos(th)
    wxp = 0.0
    wzp = 0.0
    ur = u
    wr = w
    if has_wind:
        wxp = wx * ct - wz * st  # body-axis wind, see body_wind
        wzp = wx * st + wz * ct
        ur = u - wxp
        wr = w - wzp
    _loads(GV, GM, GP, g, rz, ur, wr, q, par, deriv, WS, L, dL, det, False)
    grav = par[_G]
    m = par[_M] * ms
    inertia = par[_I] * Is
    F[0] = -q * w - grav * st + L[0] / m
    F[1] = q * u + grav * ct + L[1] / m
    F[2] = L[2] / inertia
    F[3] = q
    if deriv:
        for j in range(3):
            J[0, j] = dL[0, j] / m
            J[1, j] = dL[1, j] / m
            J[2, j] = dL[2, j] / inertia
            J[3, j] = 0.0
        J[0, 1] -= q
        J[0, 2] -= w
        J[0, 3] = -grav * ct
        J[1, 0] += q
        J[1, 2] += u
        J[1, 3] = -grav * st  # correct sign (paper eq. 22 prints +g sin theta)
        J[2, 3] = 0.0
        J[3, 2] = 1.0
        J[3, 3] = 0.0
        if has_wind:
            # air-relative velocity (u - W_x'(th), w - W_z'(th)): d/dth = (W_z', -W_x')
            J[0, 3] += (dL[0, 0] * wzp - dL[0, 1] * wxp) / m
            J[1, 3] += (dL[1, 0] * wzp - dL[1, 1] * wxp) / m
            J[2, 3] += (dL[2, 0] * wzp - dL[2, 1] * wxp) / inertia


# ---------------------------------------------------------------------------------------------
# batched entry points
# ---------------------------------------------------------------------------------------------
@njit(error_model="numpy")
def f_batch(tab, par, slots, X, A, rz, ms, Is, wind, has_wind, deriv, F, J, L, dL):
    """Field F (N, 4), loads L (N, 3) and, if ``deriv``, J (N, 4, 4) and dL (N, 3, 3) of members
    at table slots ``slots`` (N,) with amplitudes A [rad], offsets rz [m], scales ms, Is, winds
    (N, 2) (read if ``has_wind``). Consecutive members with the same (slot, A) share one
    geometry. J and dL may be (1, ...) dummies if not ``deriv``."""
    N = X.shape[0]
    GV, GM, GP, WS, V, Co = _work(tab, 1)
    det = np.empty((1, 1))
    direct = par[_MODE] == 0.0
    last_s = -1
    last_A = 0.0
    for i in range(N):
        s = slots[i]
        if s != last_s or A[i] != last_A:
            _geometry(tab, s, A[i], par, GV, GM, GP, 0, V, Co, direct)
            last_s = s
            last_A = A[i]
        k = i if deriv else 0
        wx = 0.0
        wz = 0.0
        if has_wind:
            wx = wind[i, 0]
            wz = wind[i, 1]
        _member(GV, GM, GP, 0, X[i], rz[i], ms[i], Is[i], wx, wz, has_wind, par, deriv, WS,
                L[i], dL[k], F[i], J[k], det)


@njit(error_model="numpy", _nrt=False)
def _ensure(tab, s, A, par, GV, GM, GP, wsl, avoid_a, avoid_b, V, Co, direct):
    """Index of a geometry workspace holding slot ``s`` (built into one not in use if absent)."""
    for k in range(wsl.shape[0]):
        if wsl[k] == s:
            return k
    for k in range(wsl.shape[0]):
        if k != avoid_a and k != avoid_b:
            _geometry(tab, s, A, par, GV, GM, GP, k, V, Co, direct)
            wsl[k] = s
            return k
    return -1


@njit(error_model="numpy", _nrt=False)
def _finite4(x):
    return (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])
            and math.isfinite(x[3]))


@njit(error_model="numpy", nogil=True)  # member blocks on threads (flapenv.models._threads)
def advance_batch(tab, par, slots, X, A, rz, ms, Is, wind, has_wind, hstep, n_steps, ok):
    """``n_steps`` classical RK4 steps of size ``hstep`` in place on X (N, 4), inputs held.

    Step j of member i evaluates the field at table slots ``slots[i, 2j]`` (t), ``2j+1``
    (t + h/2, both middle stages) and ``2j+2`` (t + h) with wind ``wind[i, j]`` (N, n_steps, 2,
    read if ``has_wind``). The three geometries of a step are kept, so a step builds two new ones
    (its end is the next step's start). A member whose state turns non-finite stops at its last
    finite state with ok[i] = False. Same arithmetic as :func:`analysis.rk4`.
    """
    N = X.shape[0]
    GV, GM, GP, WS, V, Co = _work(tab, 3)
    det = np.empty((1, 1))
    direct = par[_MODE] == 0.0
    wsl = np.empty(3, dtype=np.int64)
    x = np.empty(4)
    xt = np.empty(4)
    xn = np.empty(4)
    K1 = np.empty(4)
    K2 = np.empty(4)
    K3 = np.empty(4)
    K4 = np.empty(4)
    L = np.empty(3)
    dL = np.empty((3, 3))
    J = np.empty((4, 4))
    half = 0.5 * hstep
    sixth = hstep / 6.0
    for i in range(N):
        for c in range(4):
            x[c] = X[i, c]
        ok[i] = _finite4(x)
        if not ok[i]:
            continue
        wsl[:] = -1
        Ai = A[i]
        ri = rz[i]
        msi = ms[i]
        Isi = Is[i]
        for j in range(n_steps):
            g0 = _ensure(tab, slots[i, 2 * j], Ai, par, GV, GM, GP, wsl, -1, -1, V, Co, direct)
            g1 = _ensure(tab, slots[i, 2 * j + 1], Ai, par, GV, GM, GP, wsl, g0, -1, V, Co,
                         direct)
            g2 = _ensure(tab, slots[i, 2 * j + 2], Ai, par, GV, GM, GP, wsl, g0, g1, V, Co,
                         direct)
            wx = 0.0
            wz = 0.0
            if has_wind:
                wx = wind[i, j, 0]
                wz = wind[i, j, 1]
            _member(GV, GM, GP, g0, x, ri, msi, Isi, wx, wz, has_wind, par, False, WS, L, dL,
                    K1, J, det)
            for c in range(4):
                xt[c] = x[c] + half * K1[c]
            _member(GV, GM, GP, g1, xt, ri, msi, Isi, wx, wz, has_wind, par, False, WS, L, dL,
                    K2, J, det)
            for c in range(4):
                xt[c] = x[c] + half * K2[c]
            _member(GV, GM, GP, g1, xt, ri, msi, Isi, wx, wz, has_wind, par, False, WS, L, dL,
                    K3, J, det)
            for c in range(4):
                xt[c] = x[c] + hstep * K3[c]
            _member(GV, GM, GP, g2, xt, ri, msi, Isi, wx, wz, has_wind, par, False, WS, L, dL,
                    K4, J, det)
            for c in range(4):
                xn[c] = x[c] + sixth * (K1[c] + 2.0 * (K2[c] + K3[c]) + K4[c])
            if not _finite4(xn):
                ok[i] = False
                break
            for c in range(4):
                x[c] = xn[c]
        for c in range(4):
            X[i, c] = x[c]


@njit(error_model="numpy")
def details_batch(tab, par, s, A, rz, X, det, L, passes):
    """Per-element diagnostics ``det`` (N, N_DETAILS, h) (right wing), loads L (N, 3) and parity
    pass counts (N,) of states X (N, 4) (no wind) at one slot and amplitude."""
    GV, GM, GP, WS, V, Co = _work(tab, 1)
    dL = np.empty((3, 3))
    _geometry(tab, s, A, par, GV, GM, GP, 0, V, Co, par[_MODE] == 0.0)
    for i in range(X.shape[0]):
        passes[i] = _loads(GV, GM, GP, 0, rz, X[i, 0], X[i, 1], X[i, 2], par, False, WS, L[i],
                           dL, det[i], True)


@njit(error_model="numpy")
def right_wing_batch(tab, par, s, A, V, Co):
    """Rotated right-wing shape vectors of slot ``s`` at amplitude A into V (3, nv), Co (3, h)."""
    _rotated(tab, s, A, par, V, Co)


# ---------------------------------------------------------------------------------------------
# argument hygiene and warm-up
# ---------------------------------------------------------------------------------------------
def as_arg(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a C-contiguous, writable, aligned array of ``dtype``: the one layout the entry
    points are compiled for (a read-only or strided view would trigger another compilation)."""
    if (isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous
            and a.flags.writeable and a.flags.aligned):
        return a
    return np.require(a, dtype, ("C", "W", "A"))


def warm_up() -> None:
    """Load every entry point from numba's cache (or compile it) on tiny inputs.

    Called once at import: the first dispatch of any numba function in a process costs
    ~0.3 s of runtime initialisation, better paid at import than inside the first solve or
    environment step.
    """
    h, nv = 8, 40
    tab = (np.zeros((1, 3, nv)), np.zeros((1, 3, h)), np.ones((1, 4)), np.ones((1, h)),
           np.ones(1), np.zeros((1, 2)))
    par = np.zeros(12)
    par[_M] = par[_I] = 1.0
    one = np.ones(1)
    X = np.ones((1, 4))
    F, L = np.empty((1, 4)), np.empty((1, 3))
    J, dL = np.empty((1, 4, 4)), np.empty((1, 3, 3))
    with np.errstate(all="ignore"):
        f_batch(tab, par, np.zeros(1, np.int64), X, one, one, one, one, np.zeros((1, 2)), True,
                True, F, J, L, dL)
        advance_batch(tab, par, np.zeros((1, 3), np.int64), X.copy(), one, one, one, one,
                      np.zeros((1, 1, 2)), True, 1e-3, 1, np.empty(1, np.bool_))
        details_batch(tab, par, 0, 0.5, 0.0, X, np.empty((1, N_DETAILS, h)), L,
                      np.empty(1, np.int64))
        right_wing_batch(tab, par, 0, 0.5, np.empty((3, nv)), np.empty((3, h)))


announce_compile("bird", [advance_batch, f_batch])
warm_up()
