"""Lifting-line construction from the wing edges (spec §6), vectorised over time instants.

Edge resampling with corner smoothing (§6.1), quarter-chord line with the improvement iteration
(§6.2), chord / normal / mean spacing (§6.3), mirroring and merging of both wings (§6.4).

The resampling walk of the reference code is exact arc-length resampling, so the copying passes
are done on the cumulative length (the segment index of output i is the number of cumulative
lengths below i h); decisions (segment index, smoothing trigger) agree with the walk up to
round-off at measure-zero ties. The in-place passes >= 2 of §6.1 (which read already overwritten
vertices) and the Gauss-Seidel smoothing sweep after its first trigger are inherently sequential:
they run as short scalar loops, only for the instants whose trailing edge triggers smoothing
(mid-upstroke, t/T in [0.43, 0.57] for the reference gait).

All functions take arrays with a leading batch axis K (one wing per time instant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .kinematics import Skeleton, edges, skeleton
from .params import DiscretisationParams, GaitParams, WingParams

__all__ = ["WingBatch", "WingGeometry", "build_wings", "build_wing", "merge",
           "resample_smooth", "quarter_chord_line"]

_MIRROR = np.array([-1.0, 1.0, 1.0])


def _dot(a, b):
    # einsum has the least overhead on small arrays, component sums are fastest on large ones
    if a.size < 4096:
        return np.einsum("...i,...i->...", a, b)
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _norm(v):
    return np.sqrt(_dot(v, v))


def _cross(a, b):
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


# ---------------------------------------------------------------------------------------------
# arc-length resampling (copying version), batched
# ---------------------------------------------------------------------------------------------
def _walk(S: np.ndarray, n: int):
    """Segment indices and weights of the resampling walk of S (K, m, 3) to ``n`` points.

    Output point i >= 1 is ``(1 - phi) S[j+1] + phi S[j]``, or ``S[-1]`` where ``end``.
    """
    seglen = _norm(S[:, 1:] - S[:, :-1])  # (K, m-1)
    cum = np.cumsum(seglen, axis=1)  # arc length at vertex j+1
    h = cum[:, -1] / (n - 1)
    s = h[:, None] * np.arange(1, n)  # (K, n-1)
    # walk: advance while the remaining length to S[j+1] is < h <=> first j with cum[j] >= s
    j = np.sum(cum[:, None, :] < s[:, :, None], axis=2)
    m1 = seglen.shape[1]
    end = j >= m1
    jc = np.minimum(j, m1 - 1)
    kk = np.arange(len(S))[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        phi = (cum[kk, jc] - s) / seglen[kk, jc]
    return jc, phi, end


def _apply_walk(S, walk):
    jc, phi, end = walk
    K = S.shape[0]
    out = np.empty((K, jc.shape[1] + 1, S.shape[2]))
    out[:, 0] = S[:, 0]
    kk = np.arange(K)[:, None]
    ph = phi[..., None]
    val = (1.0 - ph) * S[kk, jc + 1] + ph * S[kk, jc]
    out[:, 1:] = np.where(end[..., None], S[:, -1:, :], val)
    return out


# ---------------------------------------------------------------------------------------------
# §6.1 sequential parts (one wing, Python scalars)
# ---------------------------------------------------------------------------------------------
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


def _corner(B, i, clip):
    p0, p1, p2 = B[i - 1], B[i], B[i + 1]
    v1 = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
    v2 = (p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2])
    n1 = math.sqrt(v1[0] * v1[0] + v1[1] * v1[1] + v1[2] * v1[2])
    n2 = math.sqrt(v2[0] * v2[0] + v2[1] * v2[1] + v2[2] * v2[2])
    den = n1 * n2
    x = (v1[0] * v2[0] + v1[1] * v2[1] + v1[2] * v2[2]) / den if den > 0.0 else math.nan
    if clip:
        x = min(1.0, x)
    return (math.acos(x) if -1.0 <= x <= 1.0 else math.nan), n1


def _smooth_triggers(B, r_smooth):
    """Vectorised smoothing test of §6.1 step 3 on the unmodified points, (K, n-2) bool."""
    v1 = B[:, 1:-1] - B[:, :-2]
    v2 = B[:, 2:] - B[:, 1:-1]
    n1 = _norm(v1)
    with np.errstate(invalid="ignore", divide="ignore"):
        gamma = np.arccos(np.minimum(1.0, _dot(v1, v2) / (n1 * _norm(v2))))
    return gamma > n1 / r_smooth


def _smooth_sweep(L: list, i0: int, r_smooth: float) -> bool:
    """Gauss-Seidel corner smoothing in place from index i0 (nothing changes before it)."""
    changed = False
    for i in range(i0, len(L) - 1):
        gamma, n1 = _corner(L, i, clip=True)
        while gamma > n1 / r_smooth:
            changed = True
            p0, p1, p2 = L[i - 1], L[i], L[i + 1]
            L[i] = [0.5 * (p1[k] + 0.5 * (p0[k] + p2[k])) for k in range(3)]
            gamma, n1 = _corner(L, i, clip=False)  # no clipping here (code); NaN ends the loop
    return changed


def _finish_smoothing(B0: np.ndarray, i0: int, r_smooth, in_place, max_passes):
    """Remaining passes of §6.1 for one wing whose first sweep triggers at index i0."""
    L = B0.tolist()
    passes = 1
    changed = _smooth_sweep(L, i0, r_smooth)
    while changed and passes < max_passes:
        passes += 1
        if in_place:
            _resample_inplace(L)  # S := B itself
        else:
            arr = np.array(L)[None]
            L = _apply_walk(arr, _walk(arr, len(L)))[0].tolist()
        trig = _smooth_triggers(np.array(L)[None], r_smooth)[0]
        if not trig.any():
            break
        changed = _smooth_sweep(L, int(np.argmax(trig)) + 1, r_smooth)
    return np.array(L), passes


def resample_smooth(S: np.ndarray, n: int, r_smooth: float, *, in_place: bool = True,
                    max_passes: int = 50):
    """Resample polylines ``S`` (K, m, 3) to ``n`` points with corner smoothing (spec §6.1).

    Returns
    -------
    B : ndarray (K, n, 3)
    passes : ndarray (K,) int
        Number of resample passes (1 = smoothing never triggered).
    """
    S = np.asarray(S, dtype=float)
    B = _apply_walk(S, _walk(S, n))
    passes = np.ones(len(B), dtype=int)
    trig = _smooth_triggers(B, r_smooth)
    for k in np.flatnonzero(trig.any(axis=1)):
        B[k], passes[k] = _finish_smoothing(B[k], int(np.argmax(trig[k])) + 1, r_smooth,
                                            in_place, max_passes)
    return B, passes


# ---------------------------------------------------------------------------------------------
# §6.2 quarter-chord line
# ---------------------------------------------------------------------------------------------
def _resample3(P, A, Bt):
    """Arc-length resample of P; A and Bt interpolated with the same (j, phi) (spec §6.2)."""
    out = _apply_walk(np.concatenate((P, A, Bt), axis=2), _walk(P, P.shape[1]))
    return out[..., :3], out[..., 3:6], out[..., 6:]


def _foot_on_edge(E, P, chat):
    """Point of the edge line closest to each chord line {P_i + s chat_i} (spec §6.2 step 2).

    E (K, n, 3) edge vertices; P, chat (K, m, 3). The edge line passes through the two vertices
    of E nearest to the chord line (ties: first encountered).
    """
    D = E[:, None, :, :] - P[:, :, None, :]  # (K, m, n, 3)
    s = _dot(D, chat[:, :, None, :])
    dist = _norm(D - s[..., None] * chat[:, :, None, :])
    order = np.argsort(dist, axis=2, kind="stable")
    kk = np.arange(E.shape[0])[:, None]
    p1 = E[kk, order[:, :, 0]]
    v1 = E[kk, order[:, :, 1]] - p1
    v1 = v1 / _norm(v1)[..., None]
    w = P - p1
    v12 = _dot(v1, chat)
    s1 = (_dot(w, v1) - _dot(w, chat) * v12) / (1.0 - v12 * v12)
    return p1 + s1[..., None] * v1


def quarter_chord_line(le16, te16, *, tol=0.1, max_iter=9):
    """Quarter-chord line with the improvement iteration (spec §6.2), batched (K, n, 3).

    Returns
    -------
    line : ndarray (K, n, 3)
        Final resampled line Lambda.
    A, Bt : ndarray (K, n, 3)
        Leading/trailing chord end points, interpolated consistently with ``line``.
    P : ndarray (K, n, 3)
        Line before the final resampling (its tangent is used for the normal, spec §6.3).
    iterations : ndarray (K,) int
    """
    P = 0.75 * le16 + 0.25 * te16
    A = le16.copy()
    Bt = te16.copy()
    K, n, _ = P.shape
    c = np.full(K, 1.1)
    it = np.zeros(K, dtype=int)
    idx = np.arange(n - 1)
    edges2 = np.concatenate((le16, te16))  # LE and TE feet in one vectorised call
    while True:
        active = (c > tol) & (it < max_iter)
        if not active.any():
            break
        Pr, Ar, Br = _resample3(P, A, Bt)
        t = Pr[:, 2:] - Pr[:, :-2]
        t = t / _norm(t)[..., None]
        cv = Br[:, 1:-1] - Ar[:, 1:-1]
        cv = cv - _dot(cv, t)[..., None] * t
        chat = cv / _norm(cv)[..., None]
        Pi = Pr[:, 1:-1]
        Ahat = Ar.copy()
        Bhat = Br.copy()
        feet = _foot_on_edge(edges2, np.concatenate((Pi, Pi)), np.concatenate((chat, chat)))
        Ahat[:, 1:-1] = feet[:K]
        Bhat[:, 1:-1] = feet[K:]
        Phat = Pr.copy()
        Phat[:, 1:-1] = 0.75 * Ahat[:, 1:-1] + 0.25 * Bhat[:, 1:-1]
        den = _norm(Pr[:, np.maximum(0, idx - 1)] - Pr[:, idx + 1])
        c_new = np.sum(0.25 * _norm(Phat[:, :-1] - Pr[:, :-1]) / den, axis=1) / n
        if active.all():
            P = 0.25 * Phat + 0.75 * Pr
            A = 0.25 * Ahat + 0.75 * Ar
            Bt = 0.25 * Bhat + 0.75 * Br
            c = c_new
        else:
            a3 = active[:, None, None]
            P = np.where(a3, 0.25 * Phat + 0.75 * Pr, P)
            A = np.where(a3, 0.25 * Ahat + 0.75 * Ar, A)
            Bt = np.where(a3, 0.25 * Bhat + 0.75 * Br, Bt)
            c = np.where(active, c_new, c)
        it = it + active
    line, A, Bt = _resample3(P, A, Bt)
    return line, A, Bt, P, it


# ---------------------------------------------------------------------------------------------
# right wing, batched
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WingBatch:
    """Right-wing construction at K instants (wing frame W, shoulder origin, metres).

    ``le`` (K, 5, 3), ``te`` (K, 4, 3): raw edges; ``le16``, ``te16``: resampled edges;
    ``line_pre``: quarter-chord line before the final resampling; ``line``: lifting line Lambda
    (root to tip); ``chord_le``/``chord_te``: chord end points; ``chord`` (K, n); ``chat``: unit
    chord direction; ``tangent``: unit tangent of ``line_pre``; ``normal`` = chat x tangent (not
    unit, spec §6.3); ``dx`` (K,): mean spacing; ``smoothing_passes`` (K, 2): resample passes of
    LE and TE; ``line_iterations`` (K,); ``n_gap`` (K,): body-gap point count n_mid of §6.4.
    """

    t: np.ndarray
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
    dx: np.ndarray
    smoothing_passes: np.ndarray
    line_iterations: np.ndarray
    n_gap: np.ndarray

    def take(self, k):
        """Sub-batch (index array / slice) of the batch."""
        kw = {f.name: getattr(self, f.name)[k] for f in fields(self) if f.name != "skeleton"}
        return WingBatch(skeleton=self.skeleton.take(k), **kw)


def build_wings(ts, gait: GaitParams, wing: WingParams, disc: DiscretisationParams) -> WingBatch:
    """Right-wing geometry at the instants ``ts`` (K,) (spec §4, §6.1-6.3)."""
    ts = np.atleast_1d(np.asarray(ts, dtype=float))
    n = disc.n_ll
    sk = skeleton(ts, gait, wing)
    le, te = edges(sk, wing)
    kw = dict(in_place=disc.resample_in_place, max_passes=disc.max_smoothing_passes)
    le16, p_le = resample_smooth(le, n, disc.r_smooth, **kw)
    te16, p_te = resample_smooth(te, n, disc.r_smooth, **kw)
    line, A, Bt, P, iters = quarter_chord_line(le16, te16, tol=disc.line_tol,
                                               max_iter=disc.max_line_iterations)
    # §6.3
    d = (Bt - A) + 1e-20
    chord = _norm(d)
    chat = d / chord[..., None]
    tau = np.empty_like(P)
    tau[:, 0] = P[:, 1] - P[:, 0]
    tau[:, -1] = P[:, -1] - P[:, -2]
    tau[:, 1:-1] = P[:, 2:] - P[:, :-2]
    tau = tau / _norm(tau)[..., None]
    normal = _cross(chat, tau)
    seg = _norm(line[:, 1:] - line[:, :-1])
    dx = (np.sum(seg, axis=1) + seg[:, -1]) / n
    n_gap = np.ceil(2.0 * wing.b_half / dx).astype(int)
    return WingBatch(ts, sk, le, te, le16, te16, P, line, A, Bt, chord, chat, tau, normal, dx,
                     np.stack((p_le, p_te), axis=1), iters, n_gap)


def merge(line, chord, chat, normal, n_mid: int, b_half: float):
    """Mirror, body gap and merge (spec §6.4) of right-wing arrays (K, n, ...), common n_mid.

    Returns merged points, chord, chat, normal: (K, 2n + n_mid - 2, ...), left tip -> right tip.
    """
    K = line.shape[0]
    right = line + [b_half, 0.0, 0.0]
    left = (line * _MIRROR)[:, ::-1] - [b_half, 0.0, 0.0]
    ng = max(n_mid - 2, 0)
    gap = np.empty((K, ng, 3))
    if ng:
        xs = np.linspace(left[:, -1, 0], right[:, 0, 0], n_mid, axis=1)  # (K, n_mid)
        gap[:, :, 0] = xs[:, 1:-1]
        gap[:, :, 1:] = right[:, :1, 1:]
    merged = np.concatenate((left, gap, right), axis=1)
    if merged.shape[1] % 2 == 0:
        raise ValueError(
            f"lifting-line merge produced an even number of points ({merged.shape[1]}, n_gap="
            f"{n_mid}); choose DiscretisationParams.n_ll / WingParams.b_half so that "
            "ceil(2 b_half / dx) is odd (default: 3)")
    m_chord = np.concatenate((chord[:, ::-1], np.repeat(chord[:, :1] / 1e4, ng, axis=1), chord),
                             axis=1)
    m_chat = np.concatenate(((chat * _MIRROR)[:, ::-1], np.repeat(chat[:, :1], ng, axis=1), chat),
                            axis=1)
    m_norm = np.concatenate(((normal * _MIRROR)[:, ::-1], np.repeat(normal[:, :1], ng, axis=1),
                             normal), axis=1)
    return merged, m_chord, m_chat, m_norm


# ---------------------------------------------------------------------------------------------
# single-instant view
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WingGeometry(WingBatch):
    """Geometry of both wings at one instant (wing frame W, metres).

    The right-wing fields of :class:`WingBatch` for a single instant (no batch axis; ``t``,
    ``dx`` floats, ``smoothing_passes`` a tuple (LE, TE), ``line_iterations``, ``n_gap`` ints;
    origin at the right shoulder, before the body offset), plus the merged line (left tip ->
    right tip, right wing shifted by +b_half, left by -b_half): ``merged`` (N_m, 3),
    ``merged_chord``, ``merged_chat``, ``merged_normal``; element ``centres`` (odd merged
    indices) with ``centre_chord``, ``centre_chat``, ``centre_normal``; element ``junctions``
    (even merged indices).
    """

    merged: np.ndarray = None
    merged_chord: np.ndarray = None
    merged_chat: np.ndarray = None
    merged_normal: np.ndarray = None

    @property
    def centres(self):
        return self.merged[1::2]

    @property
    def junctions(self):
        return self.merged[0::2]

    @property
    def centre_chord(self):
        return self.merged_chord[1::2]

    @property
    def centre_chat(self):
        return self.merged_chat[1::2]

    @property
    def centre_normal(self):
        return self.merged_normal[1::2]

    @classmethod
    def from_batch(cls, wb: WingBatch, k: int, merged=None, b_half=None) -> "WingGeometry":
        """Instant ``k`` of a batch (``merged`` = output of :func:`merge` row k, or recomputed)."""
        if merged is None:
            one = wb.take(slice(k, k + 1))
            merged = tuple(a[0] for a in merge(one.line, one.chord, one.chat, one.normal,
                                               int(one.n_gap[0]), b_half))
        kw = {f.name: getattr(wb, f.name)[k] for f in fields(WingBatch)
              if f.name != "skeleton"}
        kw.update(t=float(kw["t"]), dx=float(kw["dx"]), n_gap=int(kw["n_gap"]),
                  line_iterations=int(kw["line_iterations"]),
                  smoothing_passes=tuple(int(v) for v in kw["smoothing_passes"]))
        return cls(skeleton=wb.skeleton.take(k), merged=merged[0], merged_chord=merged[1],
                   merged_chat=merged[2], merged_normal=merged[3], **kw)


def build_wing(t: float, gait: GaitParams, wing: WingParams,
               disc: DiscretisationParams) -> WingGeometry:
    """Complete geometry at one instant ``t`` (spec §4, §6.1-6.4)."""
    wb = build_wings([t], gait, wing, disc)
    return WingGeometry.from_batch(wb, 0, b_half=wing.b_half)
