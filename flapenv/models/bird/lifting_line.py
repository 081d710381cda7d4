"""Lifting-line construction from the wing edges (spec §6).

Edge resampling with corner smoothing (§6.1), quarter-chord line with one improvement pass
(§6.2), chord / normal / mean spacing (§6.3), mirroring and merging of both wings (§6.4).

The resampling walk of the reference code is exact arc-length resampling, so the first
(copying) pass is done with ``np.searchsorted`` on the cumulative length; the decisions
(segment index, smoothing trigger) are the same up to round-off at measure-zero ties. The
in-place passes >= 2 of §6.1 (which read already overwritten vertices) and the Gauss-Seidel
smoothing sweep after its first trigger are inherently sequential; they run as short scalar
loops, and only in the mid-upstroke window where smoothing is active.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import Skeleton, edges, skeleton
from .params import DiscretisationParams, GaitParams, WingParams

__all__ = ["WingGeometry", "build_wing", "resample_smooth", "quarter_chord_line"]

_MIRROR = np.array([-1.0, 1.0, 1.0])


def _norm(v):
    return np.sqrt(np.einsum("...i,...i->...", v, v))


# ---------------------------------------------------------------------------------------------
# §6.1 / §6.2 arc-length resampling
# ---------------------------------------------------------------------------------------------
def _walk_indices(S: np.ndarray, n: int):
    """Segment indices j and weights phi of the resampling walk of S to ``n`` points.

    Returns ``(j, phi, end)`` for output points 1..n-1; output i is
    ``(1 - phi) S[j+1] + phi S[j]`` unless ``end`` (walk ran past the last vertex: S[-1]).
    """
    seglen = _norm(np.diff(S, axis=0))
    cum = np.cumsum(seglen)  # cum[j] = arc length at vertex j+1
    h = cum[-1] / (n - 1)
    s = h * np.arange(1, n)
    # walk: advance j while the remaining length to S[j+1] is < h  <=>  first j: cum[j] >= s_i
    j = np.searchsorted(cum, s, side="left")
    end = j >= len(seglen)
    jc = np.minimum(j, len(seglen) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = (cum[jc] - s) / seglen[jc]
    return jc, phi, end


def _apply_walk(S, jc, phi, end):
    out = np.empty((len(jc) + 1, S.shape[1]))
    out[0] = S[0]
    ph = phi[:, None]
    out[1:] = (1.0 - ph) * S[jc + 1] + ph * S[jc]
    out[1:][end] = S[-1]
    return out


def _resample_clean(S: np.ndarray, n: int) -> np.ndarray:
    jc, phi, end = _walk_indices(S, n)
    return _apply_walk(S, jc, phi, end)


def _dist(a, b):
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def _resample_inplace(B: list) -> None:
    """The code's resample of a buffer into itself (passes >= 2 of §6.1), on a list of lists.

    Vertices S_k with k < i have already been overwritten when B_i is computed (spec pitfall).
    """
    n = len(B)
    total = 0.0
    for k in range(n - 1):
        total += _dist(B[k + 1], B[k])
    h = total / (n - 1)
    j = 0
    for i in range(1, n):
        d = _dist(B[j + 1], B[i - 1])
        while d < h:
            j += 1
            if j < n - 1:
                d += _dist(B[j + 1], B[j])
            else:
                d = h + 1.0
        if j < n - 1:
            phi = (d - h) / _dist(B[j + 1], B[j])
            p, q = B[j + 1], B[j]
            B[i] = [(1.0 - phi) * p[0] + phi * q[0],
                    (1.0 - phi) * p[1] + phi * q[1],
                    (1.0 - phi) * p[2] + phi * q[2]]
        else:
            B[i] = list(B[n - 1])


def _acos_nan(x: float) -> float:
    return math.acos(x) if -1.0 <= x <= 1.0 else math.nan


def _corner(B, i, clip):
    p0, p1, p2 = B[i - 1], B[i], B[i + 1]
    v1 = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
    v2 = (p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2])
    n1 = math.sqrt(v1[0] * v1[0] + v1[1] * v1[1] + v1[2] * v1[2])
    n2 = math.sqrt(v2[0] * v2[0] + v2[1] * v2[1] + v2[2] * v2[2])
    den = n1 * n2
    dot = v1[0] * v2[0] + v1[1] * v2[1] + v1[2] * v2[2]
    x = dot / den if den > 0.0 else math.nan
    if clip:
        x = min(1.0, x)
    return _acos_nan(x), n1


def _smooth(B: np.ndarray, r_smooth: float):
    """Corner-smoothing sweep of §6.1 step 3 (Gauss-Seidel, in place). Returns (B, changed)."""
    v1 = B[1:-1] - B[:-2]
    v2 = B[2:] - B[1:-1]
    n1 = _norm(v1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosg = np.minimum(1.0, np.einsum("ij,ij->i", v1, v2) / (n1 * _norm(v2)))
        gamma = np.arccos(cosg)
    trig = gamma > n1 / r_smooth
    if not trig.any():
        return B, False
    # Nothing changes before the first trigger, so the sequential sweep can start there.
    i0 = int(np.argmax(trig)) + 1
    L = B.tolist()
    n = len(L)
    changed = False
    for i in range(i0, n - 1):
        gamma_i, n1_i = _corner(L, i, clip=True)
        while gamma_i > n1_i / r_smooth:
            changed = True
            p0, p1, p2 = L[i - 1], L[i], L[i + 1]
            L[i] = [0.5 * (p1[k] + 0.5 * (p0[k] + p2[k])) for k in range(3)]
            gamma_i, n1_i = _corner(L, i, clip=False)  # no clipping here (code); NaN stops
    return np.array(L), changed


def resample_smooth(S: np.ndarray, n: int, r_smooth: float, *, in_place: bool = True,
                    max_passes: int = 50):
    """Resample polyline ``S`` to ``n`` points with corner smoothing (spec §6.1).

    Returns
    -------
    B : ndarray (n, 3)
    passes : int
        Number of resample passes (1 = no smoothing was triggered).
    """
    B = _resample_clean(np.asarray(S, dtype=float), n)
    passes = 1
    while True:
        B, changed = _smooth(B, r_smooth)
        if not changed or passes >= max_passes:
            return B, passes
        passes += 1
        if in_place:
            L = B.tolist()
            _resample_inplace(L)
            B = np.array(L)
        else:
            B = _resample_clean(B, n)


# ---------------------------------------------------------------------------------------------
# §6.2 quarter-chord line
# ---------------------------------------------------------------------------------------------
def _resample3(P, A, Bt):
    """Arc-length resample of P; A and Bt interpolated with the same (j, phi) (spec §6.2)."""
    jc, phi, end = _walk_indices(P, len(P))
    return _apply_walk(P, jc, phi, end), _apply_walk(A, jc, phi, end), _apply_walk(Bt, jc, phi, end)


def _foot_on_edge(E, P, chat):
    """Point of the edge line closest to each chord line {P_i + s chat_i} (spec §6.2 step 2).

    The edge line passes through the two vertices of E nearest to the chord line.
    """
    D = E[None, :, :] - P[:, None, :]  # (m, n, 3)
    s = np.einsum("mnk,mk->mn", D, chat)
    perp = D - s[:, :, None] * chat[:, None, :]
    dist = _norm(perp)
    order = np.argsort(dist, axis=1, kind="stable")  # ties: first encountered
    p1 = E[order[:, 0]]
    v1 = E[order[:, 1]] - p1
    v1 = v1 / _norm(v1)[:, None]
    w = P - p1
    v12 = np.einsum("ij,ij->i", v1, chat)
    s1 = (np.einsum("ij,ij->i", w, v1) - np.einsum("ij,ij->i", w, chat) * v12) / (1.0 - v12 * v12)
    return p1 + s1[:, None] * v1


def quarter_chord_line(le16, te16, *, tol=0.1, max_iter=9):
    """Quarter-chord line with the improvement iteration (spec §6.2).

    Returns
    -------
    line : ndarray (n, 3)
        Final resampled line Lambda.
    A, Bt : ndarray (n, 3)
        Leading/trailing chord end points, interpolated consistently with ``line``.
    P : ndarray (n, 3)
        Line before the final resampling (its tangent is used for the normal, spec §6.3).
    iterations : int
    """
    P = 0.75 * le16 + 0.25 * te16
    A = le16.copy()
    Bt = te16.copy()
    n = len(P)
    c = 1.1
    it = 0
    while c > tol and it < max_iter:
        P, A, Bt = _resample3(P, A, Bt)
        t = P[2:] - P[:-2]
        t = t / _norm(t)[:, None]
        cv = Bt[1:-1] - A[1:-1]
        cv = cv - np.einsum("ij,ij->i", cv, t)[:, None] * t
        chat = cv / _norm(cv)[:, None]
        Pi = P[1:-1]
        Ahat = A.copy()
        Bhat = Bt.copy()
        Ahat[1:-1] = _foot_on_edge(le16, Pi, chat)
        Bhat[1:-1] = _foot_on_edge(te16, Pi, chat)
        Phat = P.copy()
        Phat[1:-1] = 0.75 * Ahat[1:-1] + 0.25 * Bhat[1:-1]
        idx = np.arange(n - 1)
        den = _norm(P[np.maximum(0, idx - 1)] - P[idx + 1])
        c = float(np.sum(0.25 * _norm(Phat[:-1] - P[:-1]) / den)) / n
        P = 0.25 * Phat + 0.75 * P
        A = 0.25 * Ahat + 0.75 * A
        Bt = 0.25 * Bhat + 0.75 * Bt
        it += 1
    line, A, Bt = _resample3(P, A, Bt)
    return line, A, Bt, P, it


# ---------------------------------------------------------------------------------------------
# Full right wing + merged line
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WingGeometry:
    """Geometry of both wings at one instant (wing frame W, metres).

    Right-wing arrays (origin at the right shoulder, before the body offset):
    ``le``, ``te`` (raw edges, 5 and 4 points), ``le16``, ``te16`` (resampled edges),
    ``line`` (lifting line Lambda, root to tip), ``chord_le``/``chord_te`` (chord end points),
    ``chord`` (n,), ``chat`` (n, 3) unit chord direction, ``normal`` (n, 3) = chat x tangent
    (not normalised, spec §6.3), ``tangent`` (n, 3) unit tangent of the pre-final line, ``dx``.

    Merged line (left tip -> right tip, right wing shifted by +b_half, left by -b_half):
    ``merged`` (N_m, 3), ``merged_chord``, ``merged_chat``, ``merged_normal``;
    element ``centres`` (odd merged indices) with ``centre_chord``, ``centre_chat``,
    ``centre_normal``; element ``junctions`` (even merged indices).

    Diagnostics: ``smoothing_passes`` (LE, TE) of §6.1, ``line_iterations`` of §6.2,
    ``n_gap`` (= n_mid of §6.4).
    """

    t: float
    skeleton: Skeleton
    le: np.ndarray
    te: np.ndarray
    le16: np.ndarray
    te16: np.ndarray
    line_pre: np.ndarray
    line: np.ndarray
    chord_le: np.ndarray
    chord_te: np.ndarray
    chord: np.ndarray
    chat: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    dx: float
    merged: np.ndarray
    merged_chord: np.ndarray
    merged_chat: np.ndarray
    merged_normal: np.ndarray
    centres: np.ndarray
    centre_chord: np.ndarray
    centre_chat: np.ndarray
    centre_normal: np.ndarray
    junctions: np.ndarray
    smoothing_passes: tuple
    line_iterations: int
    n_gap: int


def build_wing(t: float, gait: GaitParams, wing: WingParams,
               disc: DiscretisationParams) -> WingGeometry:
    """Complete geometry at time ``t`` (spec §4, §6.1-6.4)."""
    n = disc.n_ll
    sk = skeleton(t, gait, wing)
    le, te = edges(sk, wing)
    le16, p_le = resample_smooth(le, n, disc.r_smooth, in_place=disc.resample_in_place,
                                 max_passes=disc.max_smoothing_passes)
    te16, p_te = resample_smooth(te, n, disc.r_smooth, in_place=disc.resample_in_place,
                                 max_passes=disc.max_smoothing_passes)
    line, A, Bt, P, iters = quarter_chord_line(le16, te16, tol=disc.line_tol,
                                               max_iter=disc.max_line_iterations)

    # §6.3
    d = (Bt - A) + 1e-20
    chord = _norm(d)
    chat = d / chord[:, None]
    tau = np.empty_like(P)
    tau[0] = P[1] - P[0]
    tau[-1] = P[-1] - P[-2]
    tau[1:-1] = P[2:] - P[:-2]
    tau = tau / _norm(tau)[:, None]
    normal = np.cross(chat, tau)
    seg = _norm(np.diff(line, axis=0))
    dx = float((np.sum(seg) + seg[-1]) / n)

    # §6.4 mirror, body gap, merge
    b = wing.b_half
    right = line + [b, 0.0, 0.0]
    left = (line * _MIRROR)[::-1] - [b, 0.0, 0.0]
    n_mid = int(math.ceil(2.0 * b / dx))
    gap = np.empty((max(n_mid - 2, 0), 3))
    if n_mid > 2:
        gap[:, 0] = np.linspace(left[-1, 0], right[0, 0], n_mid)[1:-1]
        gap[:, 1:] = right[0, 1:]
    merged = np.concatenate((left, gap, right))
    if len(merged) % 2 == 0:
        raise ValueError(
            f"lifting-line merge produced an even number of points ({len(merged)}, n_gap="
            f"{n_mid}); choose DiscretisationParams.n_ll / WingParams.b_half so that "
            "ceil(2 b_half / dx) is odd (default: 3)"
        )
    ng = len(gap)
    merged_chord = np.concatenate((chord[::-1], np.full(ng, chord[0] / 1e4), chord))
    merged_chat = np.concatenate(((chat * _MIRROR)[::-1], np.tile(chat[0], (ng, 1)), chat))
    merged_normal = np.concatenate(((normal * _MIRROR)[::-1], np.tile(normal[0], (ng, 1)), normal))

    return WingGeometry(
        t=float(t), skeleton=sk, le=le, te=te, le16=le16, te16=te16, line_pre=P, line=line,
        chord_le=A, chord_te=Bt, chord=chord, chat=chat, tangent=tau, normal=normal, dx=dx,
        merged=merged, merged_chord=merged_chord, merged_chat=merged_chat,
        merged_normal=merged_normal,
        centres=merged[1::2], centre_chord=merged_chord[1::2], centre_chat=merged_chat[1::2],
        centre_normal=merged_normal[1::2], junctions=merged[0::2],
        smoothing_passes=(p_le, p_te), line_iterations=iters, n_gap=n_mid,
    )
