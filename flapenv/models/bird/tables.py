"""Shape tables: everything of the bird's loads that depends only on time and gait, in the slot
layout the compiled kernel (:mod:`.kernel`) reads.

**Shape/rotation split (spec §4.3).** Every wing point is R1 = Rx(shoulder_x) Rz(shoulder_z)
Ry(shoulder_y) applied to a vector built from the elbow/wrist angles only, and the resampling,
smoothing and quarter-chord construction of §6.1-§6.3 commute with rotations. The right-wing
lifting line, chord directions, normals and line directions at t are therefore
``Rx(sx(t)) Rz(sz(t; A_sx)) S(t)``, with S(t) the construction for the gait whose shoulder_x and
shoulder_z laws are zero (sweep kept). S is tabulated here (with numpy, the geometry pipeline of
:mod:`.lifting_line`), at t and at the kinematic-difference time t_o; the kernel applies the
rotation of each member's own flapping amplitude. Exceptions, at round-off level only: decisions
at exact ties (nearest-vertex choice of §6.2, the smoothing trigger of §6.1 at its switching
instant) and the 1e-20 added to the chord vector of §6.3, which matters only at the tip point
(a junction, never a centre). ``tests/models/test_bird_actuated.py`` checks the split against full
rebuilds.

A table set does not depend on the flapping amplitude, the shoulder offset or the body: one set
serves a whole amplitude sweep (:func:`shared_tables`).

Slot layout (one row per instant, slot axis first; ``n`` = ``disc.n_ll`` line points, ``h = n/2``
elements per wing, ``nv = n + 3h``), the tuple :attr:`ShapeTables.arrays`:

* ``S`` (cap, 3, nv): components of the shape-frame vectors at t: right-wing line points
  Lambda_0..Lambda_{n-1}, then chat, normal and ell = normal x chat at the h centres
  Lambda_0, Lambda_2, ...;
* ``So`` (cap, 3, h): the centres at t_o;
* ``rx`` (cap, 4): cos/sin of shoulder_x at t and at t_o;
* ``hc`` (cap, h): D = a0 c / 2 at the centres;
* ``sod`` (cap,): sigma / delta_kin (sigma = +1 backward, -1 forward difference);
* ``tt`` (cap, 2): t and t_o.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict

import numpy as np

from .kinematics import joint_angle_array
from .lifting_line import build_wings
from .params import BirdParams, JointLaw

__all__ = ["ShapeTables", "shape_data", "shape_key", "shared_tables"]


def _shape_gait(gait):
    """The gait with zero shoulder_x and shoulder_z laws (the pre-rotation shape, spec §4.3)."""
    zero = JointLaw(0.0, 0.0, 0.0)
    return dataclasses.replace(gait, shoulder_x=zero, shoulder_z=zero)


def shape_key(p: BirdParams):
    """What the tables depend on: wing, discretisation, lift slope, and the gait up to the
    flapping amplitude (its shoulder_z law enters only through the kernel's rotation)."""
    g = p.gait
    law = dataclasses.replace(g.shoulder_z, amplitude=0.0)
    return (p.wing, dataclasses.replace(g, shoulder_z=law), p.disc, p.aero.lift_slope)


def shape_data(ts, p: BirdParams) -> dict:
    """Table rows at the instants ``ts`` (K,), vectorised (spec §4-§6.3, §7 time parts).

    Returns a dict of arrays with a leading K axis: ``S`` (K, 3, nv), ``So`` (K, 3, h),
    ``rx`` (K, 4), ``hc`` (K, h), ``sod`` (K,), ``tt`` (K, 2).
    """
    disc, wing = p.disc, p.wing
    n = disc.n_ll
    if n % 2:
        raise ValueError(f"params.disc.n_ll must be even (centres and junctions alternate, "
                         f"spec §6.4), got {n}")
    ts = np.atleast_1d(np.asarray(ts, dtype=float))
    K = len(ts)
    t_o = ts - disc.delta_kin
    gait0 = _shape_gait(p.gait)
    wb = build_wings(np.concatenate((ts, t_o)), gait0, wing, disc)
    ng = wb.n_gap
    if np.any(ng != 3):
        k = int(np.argmax(ng != 3))
        raise ValueError(
            "params: the bird kernel needs the body-gap point count n_gap = 3 of the reference "
            f"discretisation (spec §6.4), got {int(ng[k])} at "
            f"t = {np.concatenate((ts, t_o))[k]!r}")
    line_o = wb.line[K:].copy()
    sod = np.full(K, 1.0 / disc.delta_kin)
    if disc.kinematic_difference == "consistent":
        # where [t - delta, t] straddles a change of the smoothing pass count (a geometry jump),
        # use the forward difference over [t, t + delta] if that interval has none
        passes = wb.smoothing_passes
        bad = np.flatnonzero(np.any(passes[:K] != passes[K:], axis=1))
        if len(bad):
            wf = build_wings(ts[bad] + disc.delta_kin, gait0, wing, disc)
            ok = np.all(wf.smoothing_passes == passes[bad], axis=1) & (wf.n_gap == 3)
            k = bad[ok]
            line_o[k] = wf.line[ok]
            t_o[k] = ts[k] + disc.delta_kin
            sod[k] = -1.0 / disc.delta_kin
    ci = slice(0, n, 2)
    ch, nr = wb.chat[:K, ci], wb.normal[:K, ci]
    ell = np.empty_like(nr)  # ell = n x chat (spec §7)
    ell[..., 0] = nr[..., 1] * ch[..., 2] - nr[..., 2] * ch[..., 1]
    ell[..., 1] = nr[..., 2] * ch[..., 0] - nr[..., 0] * ch[..., 2]
    ell[..., 2] = nr[..., 0] * ch[..., 1] - nr[..., 1] * ch[..., 0]
    vecs = np.concatenate((wb.line[:K], ch, nr, ell), axis=1)  # (K, nv, 3)
    sx = joint_angle_array(ts, p.gait)[:, 0]
    sxo = joint_angle_array(t_o, p.gait)[:, 0]
    return {
        "S": vecs.transpose(0, 2, 1),
        "So": line_o[:, ci].transpose(0, 2, 1),
        "rx": np.stack((np.cos(sx), np.sin(sx), np.cos(sxo), np.sin(sxo)), axis=1),
        "hc": 0.5 * p.aero.lift_slope * wb.chord[:K, ci],
        "sod": sod,
        "tt": np.stack((ts, t_o), axis=1),
    }


_FIELDS = ("S", "So", "rx", "hc", "sod", "tt")


class ShapeTables:
    """Slot store of shape tables with a float-time-keyed FIFO cache and an optional pinned
    *grid* region.

    Slots ``[0, n_grid)`` hold a fixed grid (see :meth:`set_grid`; looked up by index, never
    evicted), slots ``[n_grid, n_grid + cache_size)`` the float-time cache (FIFO replacement,
    never of the slots the current call needs).

    Parameters
    ----------
    params : BirdParams
        Only :func:`shape_key` of it matters.
    cache_size : int
        Capacity of the float-time cache (distinct instants).
    """

    def __init__(self, params: BirdParams, cache_size: int = 2048):
        self.p = params
        n = params.disc.n_ll
        if n % 2:
            raise ValueError(f"params.disc.n_ll must be even (centres and junctions alternate, "
                             f"spec §6.4), got {n}")
        self.n, self.h = n, n // 2
        self.nv = n + 3 * self.h
        self.cache_size = int(cache_size)
        self._alloc(0)
        self.built = 0  # instants built (diagnostics)
        self.hits = 0
        self.misses = 0

    def _alloc(self, n_grid):
        cap = n_grid + self.cache_size
        h, nv = self.h, self.nv
        shapes = {"S": (cap, 3, nv), "So": (cap, 3, h), "rx": (cap, 4), "hc": (cap, h),
                  "sod": (cap,), "tt": (cap, 2)}
        self._a = {k: np.zeros(s) for k, s in shapes.items()}
        self.arrays = tuple(self._a[k] for k in _FIELDS)
        self.n_grid = n_grid
        self.slot = {}  # float t -> slot (cache region)
        self._keys = [None] * self.cache_size
        self._next = 0

    @property
    def capacity(self) -> int:
        return self.n_grid + self.cache_size

    def _fill(self, slots, ts):
        data = shape_data(ts, self.p)
        for k in _FIELDS:
            self._a[k][slots] = data[k]
        self.built += len(ts)

    # ------------------------------------------------------------------ grid region
    def set_grid(self, t0: float, dt: float, n: int) -> None:
        """Pin the instants ``t0 + i dt`` in slots i = 0..n-1 (built now, vectorised; the caller
        maps its times to slot indices); clears the float-time cache."""
        self._alloc(int(n))
        self._fill(np.arange(n), float(t0) + float(dt) * np.arange(n))

    # ------------------------------------------------------------------ float-time cache
    def build(self, ts, protect=()):
        """Fill cache slots for the times ``ts`` (1-d, not yet cached), FIFO replacement."""
        ts = np.asarray(ts, dtype=float)
        slots = np.empty(len(ts), dtype=np.intp)
        for k, tk in enumerate(ts.tolist()):
            s = self._next
            while s + self.n_grid in protect:
                s = (s + 1) % self.cache_size
            old = self._keys[s]
            if old is not None:
                del self.slot[old]
            self._keys[s] = tk
            self.slot[tk] = s + self.n_grid
            slots[k] = s + self.n_grid
            self._next = (s + 1) % self.cache_size
        self._fill(slots, ts)
        self.misses += len(ts)

    def prefetch(self, ts, chunk: int = 512) -> int:
        """Build (vectorised) the tables of all times in ``ts`` not yet cached; returns count."""
        ts = np.unique(np.asarray(ts, dtype=float).ravel())
        if not np.all(np.isfinite(ts)):
            raise ValueError("times must be finite")
        missing = [t for t in ts.tolist() if t not in self.slot][-self.cache_size:]
        for i in range(0, len(missing), chunk):
            self.build(np.array(missing[i:i + chunk]))
        return len(missing)

    def slots(self, times) -> np.ndarray:
        """Slot indices (same shape) of the float ``times`` (array), building missing ones."""
        t = np.asarray(times, dtype=float)
        flat = t.ravel()
        if flat.size > 64:
            ut, inv = np.unique(flat, return_inverse=True)
            return self._slots_unique(ut)[inv.reshape(-1)].reshape(t.shape)
        return self._slots_unique(flat).reshape(t.shape)

    def _slots_unique(self, ts) -> np.ndarray:
        tl = ts.tolist()
        sl = self.slot
        out = [sl.get(tk) for tk in tl]
        self.hits += len(tl)
        if None in out:
            if not all(math.isfinite(tk) for tk in tl):
                raise ValueError("t must be finite")
            missing = list(dict.fromkeys(tk for tk, s in zip(tl, out) if s is None))
            if len(set(tl)) > self.cache_size:
                raise ValueError(f"more distinct times ({len(set(tl))}) in one call than the "
                                 f"shape-table cache holds ({self.cache_size}); raise cache_size")
            self.hits -= len(missing)
            self.build(np.array(missing), protect={s for s in out if s is not None})
            out = [sl[tk] for tk in tl]
        return np.array(out, dtype=np.intp)

    def __contains__(self, t):
        return t in self.slot

    def __len__(self):
        return len(self.slot)

    def clear(self):
        """Empty the float-time cache (the grid region stays)."""
        self.slot.clear()
        self._keys = [None] * self.cache_size
        self._next = 0
        self.hits = self.misses = 0

    def info(self) -> dict:
        return {"size": len(self.slot), "maxsize": self.cache_size, "grid": self.n_grid,
                "hits": self.hits, "misses": self.misses, "built": self.built}


_SHARED: OrderedDict = OrderedDict()
_MAX_SHARED = 8


def shared_tables(p: BirdParams, cache_size: int = 2048) -> ShapeTables:
    """Float-time table store shared by every parameter set with the same :func:`shape_key`
    (amplitude, shoulder offset, body and circulation options do not matter)."""
    key = (shape_key(p), int(cache_size))
    tb = _SHARED.get(key)
    if tb is None:
        tb = _SHARED[key] = ShapeTables(p, cache_size)
        if len(_SHARED) > _MAX_SHARED:
            _SHARED.popitem(last=False)
    else:
        _SHARED.move_to_end(key)
    return tb
