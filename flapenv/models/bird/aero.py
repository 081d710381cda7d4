"""Geometry frames of the merged lifting line (spec §6.4-§8), numpy: the full 16-element line at
one instant with its influence matrices, for :meth:`BirdModel.geometry` (plotting, rendering,
diagnostics and the checks of the circulation against the full system).

No load is computed here: every load evaluation of the package runs in the compiled kernel
(:mod:`.kernel`) on the shape tables of :mod:`.tables` (the mirror-folded equivalent of the system
below). The parity iteration and the numpy load kernel of earlier versions live on as the test
oracle (``tests/models/_bird_oracle.py``).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .lifting_line import WingBatch, WingGeometry, _cross, _norm, build_wings, merge
from .params import AeroParams, DiscretisationParams, GaitParams, WingParams

__all__ = ["Frame", "build_frame", "build_frames", "FrameCache", "shed_matrix"]


@dataclass(frozen=True, eq=False)
class Frame:
    """Time-only geometry of one instant (wing frame W; arrays over the n elements, n = 16).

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
    _wb: WingBatch  # right-wing batch the instant belongs to
    _k: int  # index in _wb
    _merged: tuple  # merged points / chord / chat / normal at t

    @property
    def wing(self) -> WingGeometry:
        """Full geometry at t (right-wing construction and merged line)."""
        return WingGeometry.from_batch(self._wb, self._k, merged=self._merged)

    @property
    def system_matrix(self) -> np.ndarray:
        """I + D K B of the converged lifting-line equations (n x n)."""
        n = len(self.chord)
        return np.eye(n) + self.half_ca0[:, None] * (self.K @ self.Bmat)


def shed_matrix(n: int) -> np.ndarray:
    """B (n+1, n): gamma_0 = Gamma_0, gamma_k = Gamma_k - Gamma_{k-1}, gamma_n = -Gamma_{n-1}."""
    B = np.zeros((n + 1, n))
    idx = np.arange(n)
    B[idx, idx] = 1.0
    B[idx + 1, idx] = -1.0
    return B


def build_frames(ts, wing: WingParams, gait: GaitParams, disc: DiscretisationParams,
                 aero: AeroParams) -> list:
    """Build the geometry frames at the instants ``ts`` (spec §5 steps 1-4, matrices of §8).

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
        Bm = shed_matrix(C.shape[1])
        half_ca0 = 0.5 * aero.lift_slope * chord
        for g, k in enumerate(sel):
            frames[k] = Frame(
                float(ts[k]), C[g], J[g], v_kin[g], chord[g], chat[g], normal[g], ell[g], ds[g],
                Kmat[g], Gx[g], Gy[g], Bm, half_ca0[g], wb, int(k), (mg[g], mc[g], mch[g], mn[g]))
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
    """LRU cache of geometry :class:`Frame` objects keyed by the exact float time."""

    def __init__(self, wing, gait, disc, aero, maxsize: int = 256):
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
