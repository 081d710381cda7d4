"""Each randomised animal's own trim cycle: solved on a grid of the randomised parameters once,
shipped (default parameters) or cached (others), and interpolated per episode.

Under mass / inertia randomisation (and the bird's root offset) the nominal cycle is not a
periodic orbit of the randomised animal: whatever the controller does within its authority, the
animal settles on a nearby cycle of its own, whose pitch rate and heave within the wingbeat can
differ from the nominal cycle by more than the success radius. Its own cycle is the reachable
reference: the hover cycle of that animal (hawkmoth, torque gauge U2 = 0, U1 re-solved) or its
level-flight cycle (bird, the flapping amplitude re-solved; its shoulder-position offset is an
input offset the root action cancels, so the own cycle keeps the nominal shoulder position).

* :func:`solve_grid` — the cycles on the grid :data:`GRIDS` (per axis: the randomisation deltas
  of :data:`flapenv.registry.FLIERS` ``[flier].randomizable``, relative for mass and inertia,
  metres for the root offset), on the environment grid :data:`flapenv.trimming.GRID_STEPS`.
* :func:`grid_for` — the grid for a parameter set: the shipped file when the parameters are the
  defaults, else the on-disk cache, else a fresh solve (announced and timed, then cached).
* :class:`OwnCycleGrid` — the data and its interpolation (cubic per axis, separable:
  :class:`scipy.interpolate.RegularGridInterpolator`); the interpolation error at the cell
  centres is recorded in the file (``meta["interpolation_error"]``) and tested against a fresh solve.
* ``python -m flapenv.own_cycles --regenerate [hawkmoth] [bird]`` rewrites
  ``flapenv/data/<flier>_own_cycles.npz``.

Only the regulation targets have own cycles (``target_cycle`` ``"hawkmoth"`` or ``"bird"``; the
altitude task's target is the hover cycle shifted in z, and so is each own cycle).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from flapenv import registry
from flapenv.cycles import DATA_DIR, params_record
from flapenv.trimming import GRID_STEPS, cache_dir

__all__ = ["GRIDS", "OwnCycleGrid", "solve_grid", "grid_for", "weighted_distance", "main"]

#: Grid axes per flier: (randomisable name, deltas). ±20 % of mass and inertia (the evaluator
#: randomises ±10 %). The
#: cubic interpolation's error at the cell centres is recorded in the files and printed by
#: ``python -m flapenv.own_cycles``: 7 points per axis for the hawkmoth (5 gave 3e-3 of the
#: 0.5 success radius), 5 for the bird.
GRIDS = {
    "hawkmoth": (("mass", np.linspace(-0.2, 0.2, 7)), ("inertia", np.linspace(-0.2, 0.2, 7))),
    # the bird's root offset is not an axis: it is an offset of the shoulder-position input,
    # which the root action cancels exactly (±0.5 cm in the evaluator, ±1 cm authority), while the
    # level-flight cycle with the offset kept and the amplitude re-trimmed is another flight
    # altogether (±0.5 cm: A_sx* 62° / 26°, 26 / 11 m/s instead of 43° at 19 m/s) — not a reference
    # a controller should be asked to reach. Its own cycle is that of its mass and inertia.
    "bird": (("mass", np.linspace(-0.2, 0.2, 5)), ("inertia", np.linspace(-0.2, 0.2, 5))),
}
_VERSION = 1


def weighted_distance(flier: str, dx) -> np.ndarray:
    """The success criterion's distance ``sqrt(Σ w_i (δx_i/s_i)²)`` of deviations ``dx`` (..., n)."""
    spec = registry.FLIERS[flier]
    w, s = np.asarray(spec.reward_weights), np.asarray(spec.state_scale)
    return np.sqrt(np.sum(w * (np.asarray(dx) / s) ** 2, axis=-1))


@dataclasses.dataclass(frozen=True)
class OwnCycleGrid:
    """Own trim cycles on a grid of randomised parameters.

    Attributes
    ----------
    flier : str
    axes : tuple of str
        Randomisable names (:data:`GRIDS`).
    values : tuple of ndarray
        The deltas of each axis.
    x : ndarray (*grid, nodes + 1, n)
        The cycles on the environment grid (the nominal cycle's times).
    inputs : ndarray (*grid, n_u)
        Their trim inputs (hawkmoth ``(U1, U2)``, bird ``(A_sx, r_sh_z)``).
    meta : dict
        ``params`` (the record of the nominal parameters), ``grid_steps``, ``interpolation_error``.
    """

    flier: str
    axes: tuple
    values: tuple
    x: np.ndarray
    inputs: np.ndarray
    meta: dict

    def __post_init__(self):
        vals = self.values
        shape = tuple(len(v) for v in vals)
        flat_x = self.x.reshape(shape + (-1,))
        object.__setattr__(self, "_ix", RegularGridInterpolator(vals, flat_x, method="cubic"))
        object.__setattr__(self, "_iu", RegularGridInterpolator(vals, self.inputs, method="cubic"))

    def inside(self, points) -> np.ndarray:
        """Whether each point (B, n_axes) lies in the grid's box."""
        p = np.atleast_2d(np.asarray(points, float))
        lo = np.array([v[0] for v in self.values])
        hi = np.array([v[-1] for v in self.values])
        return np.all((p >= lo - 1e-12) & (p <= hi + 1e-12), axis=-1)

    def cycles(self, points) -> np.ndarray:
        """Interpolated own cycles (B, nodes + 1, n) at ``points`` (B, n_axes); NaN outside the grid."""
        p = np.atleast_2d(np.asarray(points, float))
        out = np.full((p.shape[0],) + self.x.shape[-2:], np.nan)
        ok = self.inside(p)
        if ok.any():
            out[ok] = self._ix(p[ok]).reshape((-1,) + self.x.shape[-2:])
        return out

    def trim_inputs(self, points) -> np.ndarray:
        """Interpolated trim inputs (B, n_u) (NaN outside the grid)."""
        p = np.atleast_2d(np.asarray(points, float))
        out = np.full((p.shape[0], self.inputs.shape[-1]), np.nan)
        ok = self.inside(p)
        if ok.any():
            out[ok] = self._iu(p[ok])
        return out

    def save(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, flier=self.flier, axes=np.array(self.axes), x=self.x, inputs=self.inputs,
                            meta=json.dumps(self.meta), **{f"values_{i}": v for i, v in enumerate(self.values)})
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path) -> "OwnCycleGrid":
        with np.load(path, allow_pickle=False) as z:
            axes = tuple(str(a) for a in z["axes"])
            return cls(str(z["flier"]), axes, tuple(np.asarray(z[f"values_{i}"]) for i in range(len(axes))),
                       np.asarray(z["x"]), np.asarray(z["inputs"]), json.loads(str(z["meta"])))


# ---------------------------------------------------------------------------------------------
# solving
# ---------------------------------------------------------------------------------------------
def _default_params(flier):
    if flier == "hawkmoth":
        from flapenv.models.hawkmoth import HawkmothParams

        return HawkmothParams()
    from flapenv.models.bird import BirdParams

    return BirdParams()


def _solver(flier, params):
    """``solve(point (dict name -> delta), guess) -> (x (nodes + 1, n), inputs, guess)``."""
    steps = GRID_STEPS[flier]
    if flier == "hawkmoth":
        from flapenv.models.protocol import Mods
        from flapenv.studies.hawkmoth import hover_orbit

        def solve(pt, guess):
            mods = Mods(1.0 + pt.get("mass", 0.0), 1.0 + pt.get("inertia", 0.0))
            kw = {} if guess is None else dict(x_guess=guess[0], U1_guess=guess[1])
            r = hover_orbit(params, U2=0.0, n_steps=steps, mods=mods, **kw)
            if not r.success:
                r = hover_orbit(params, U2=0.0, n_steps=steps, mods=mods)
            if not r.success:
                raise RuntimeError(f"hawkmoth own cycle at {pt}: {r.message}")
            return r.x.copy(), np.array([r.U1, 0.0]), (r.x0, r.U1)

        return solve
    from flapenv.studies.bird import level_flight

    def solve(pt, guess):
        b = params.body
        q = dataclasses.replace(params, r_sh_z=params.r_sh_z + pt.get("root_offset", 0.0),
                                body=dataclasses.replace(b, mass=b.mass * (1.0 + pt.get("mass", 0.0)),
                                                         I_yy=b.I_yy * (1.0 + pt.get("inertia", 0.0))))
        # what flapenv.studies.bird.bird_trim_cycle solves, continued from a neighbour's cycle
        kw = dict(n_segments=4, n_steps=steps, tol=1e-9)
        r = None
        if guess is not None:
            r = level_flight(q, guess[1], x_guess=guess[0], **kw)
        if r is None or not r.success:
            r = level_flight(q, 43.4, **kw)
        if not r.success:
            raise RuntimeError(f"bird own cycle at {pt}: {r.message}")
        return r.x.copy(), np.array([r.A_sx, q.r_sh_z]), (r.x[:-1][:: steps // 4][:4].copy(), r.A_sx_deg)

    return solve


def solve_grid(flier: str, params=None, progress=None, check_error: bool = True) -> OwnCycleGrid:
    """Solve the own cycles of ``flier`` on :data:`GRIDS` (``params``: the nominal parameters)
    and, with ``check_error``, the interpolation error at the cell centres of the box's
    diagonal (fresh solves; the recorded ``meta["interpolation_error"]``, weighted distance)."""
    params = _default_params(flier) if params is None else params
    axes = tuple(a for a, _ in GRIDS[flier])
    values = tuple(np.asarray(v, float) for _, v in GRIDS[flier])
    shape = tuple(len(v) for v in values)
    solve = _solver(flier, params)
    idx = list(np.ndindex(*shape))
    it = progress(idx) if progress is not None else idx
    X, U, guesses = None, None, {}
    for ii in it:
        pt = {a: float(values[d][ii[d]]) for d, a in enumerate(axes)}
        # continuation from a solved neighbour (one index lower along the last axis that allows it)
        prev = next((ii[:d] + (ii[d] - 1,) + ii[d + 1:] for d in reversed(range(len(ii))) if ii[d] > 0), None)
        x, u, guesses[ii] = solve(pt, guesses.get(prev))
        if X is None:
            X = np.empty(shape + x.shape)
            U = np.empty(shape + u.shape)
        X[ii], U[ii] = x, u
    meta = dict(version=_VERSION, params=_record(flier, params), grid_steps=GRID_STEPS[flier],
                source="flapenv.own_cycles.solve_grid")
    grid = OwnCycleGrid(flier, axes, values, X, U, meta)
    if check_error:
        errs = []
        for c in range(len(values[0]) - 1):  # the cell centres along the diagonal
            pt = {a: float(0.5 * (values[d][c] + values[d][c + 1])) for d, a in enumerate(axes)}
            x, _, _ = solve(pt, None)
            xi = grid.cycles([[pt[a] for a in axes]])[0]
            errs.append(dict(point=pt, error=float(np.max(weighted_distance(flier, xi - x)))))
        meta["interpolation_error"] = errs
    return grid


def _record(flier, params) -> dict:
    """The parameter record a grid is identified by; the bird's flapping amplitude is an unknown
    of every level-flight solve (an env's parameters carry the solved one), so it is left out."""
    rec = json.loads(json.dumps(params_record(params)))
    if flier == "bird":
        rec["gait"]["shoulder_z"]["amplitude"] = None
    return rec


def _key(flier, params):
    return json.dumps({"flier": flier, "grid": GRID_STEPS[flier], "version": _VERSION, "params": _record(flier, params),
                       "axes": [[a, list(map(float, v))] for a, v in GRIDS[flier]]}, sort_keys=True)


def shipped_path(flier: str) -> Path:
    return DATA_DIR / f"{flier}_own_cycles.npz"


def _fits(grid, flier, params) -> bool:
    return (grid.meta.get("params") == _record(flier, params)
            and grid.meta.get("grid_steps") == GRID_STEPS[flier] and grid.meta.get("version") == _VERSION
            and grid.axes == tuple(a for a, _ in GRIDS[flier])
            and all(np.array_equal(v, w) for v, (_, w) in zip(grid.values, GRIDS[flier])))


_MEMO: dict = {}


def grid_for(flier: str, params=None, *, verbose: bool = True) -> OwnCycleGrid:
    """The own-cycle grid of ``flier`` for ``params`` (None: defaults): shipped, cached or solved."""
    if flier not in GRIDS:
        raise ValueError(f"flier must be one of {tuple(GRIDS)}, got {flier!r}")
    params = _default_params(flier) if params is None else params
    key = _key(flier, params)
    if key in _MEMO:
        return _MEMO[key]
    cache = cache_dir() / "own_cycles" / f"{flier}-{hashlib.sha256(key.encode()).hexdigest()[:16]}.npz"
    for path in (shipped_path(flier), cache):
        if path.exists():
            try:
                g = OwnCycleGrid.load(path)
            except (OSError, ValueError, KeyError):
                continue
            if _fits(g, flier, params):
                _MEMO[key] = g
                return g
    if verbose:
        print(f"flapenv: solving the {flier}'s own trim cycles on the randomisation grid for these parameters …",
              file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    g = solve_grid(flier, params, check_error=False)
    try:
        g.save(cache)
        where = f"cached in {cache}"
    except OSError as e:
        where = f"not cached ({e})"
    if verbose:
        print(f"flapenv: {flier} own cycles solved in {time.perf_counter() - t0:.1f} s, {where}", file=sys.stderr,
              flush=True)
    _MEMO[key] = g
    return g


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m flapenv.own_cycles", description=__doc__.split("\n\n")[0])
    ap.add_argument("fliers", nargs="*", default=list(GRIDS), choices=list(GRIDS))
    ap.add_argument("--regenerate", action="store_true", help=f"re-solve and overwrite {DATA_DIR}/<flier>_own_cycles.npz")
    args = ap.parse_args(argv)
    for flier in args.fliers:
        if args.regenerate:
            from tqdm.auto import tqdm

            t0 = time.perf_counter()
            g = solve_grid(flier, progress=lambda it: tqdm(it, desc=flier, leave=False))
            print(f"wrote {g.save(shipped_path(flier))} ({time.perf_counter() - t0:.1f} s)")
        else:
            g = OwnCycleGrid.load(shipped_path(flier))
        err = max((e["error"] for e in g.meta.get("interpolation_error", [])), default=math.nan)
        print(f"{flier}: axes {dict(zip(g.axes, [(float(v[0]), float(v[-1]), len(v)) for v in g.values]))}, "
              f"cycles {g.x.shape}, interpolation error (cell centres) {err:.2e} "
              f"(success radius 0.5)")


if __name__ == "__main__":
    main()
