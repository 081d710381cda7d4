"""Solving trim cycles, tying them to their parameters, and regenerating the shipped files.

* :func:`solve_trim` — the cycle of a flier for a parameter set on the environment grid
  (hawkmoth: hover, pure-cosine torque gauge; bird: level flight, flapping amplitude free).
* :func:`trim_for` — what an environment flies: the shipped cycle when the parameters are the
  ones it was solved for, else a cycle from the on-disk cache, else a fresh solve (announced,
  timed, then cached). An environment never flies a cycle solved for other parameters.
* ``python -m flapenv.analyses.trim --regenerate [hawkmoth] [bird]`` rewrites
  ``flapenv/data/*_trim.npz`` (a test re-solves them and compares, so shipped data cannot go
  stale silently).

Cache directory: ``$FLAPENV_CACHE_DIR`` or ``~/.cache/flapenv`` (``trim/<name>-<hash>.npz``,
the hash over the full parameter record and the grid).
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Optional

from flapenv.trim import DATA_DIR, TrimCycle, TrimFileError, load_trim, params_record

__all__ = ["GRID_STEPS", "solve_trim", "trim_for", "trim_key", "mismatch", "cache_dir", "main"]

#: RK4 steps per wingbeat on which each cycle is solved and the environment steps: the hawkmoth
#: needs 120 to resolve its stroke reversals, the bird's lifting line 160 (both the papers' grids
#: refined until the multipliers settle, docs/hawkmoth.md and docs/bird.md).
GRID_STEPS = {"hawkmoth": 120, "bird": 160}
NAMES = tuple(GRID_STEPS)


def _check_name(name):
    if name not in GRID_STEPS:
        raise ValueError(f"name must be one of {NAMES}, got {name!r}")


def _default_params(name):
    if name == "hawkmoth":
        from flapenv.models.hawkmoth import HawkmothParams

        return HawkmothParams()
    from flapenv.models.bird import BirdParams

    return BirdParams()


def _check_params(name, params):
    cls = type(_default_params(name))
    if not isinstance(params, cls):
        raise TypeError(f"params must be a {cls.__name__} for the {name}, got {type(params).__name__}")


def trim_key(name: str, params, inputs: Optional[dict] = None) -> dict:
    """The parameter record a cycle is identified by (:func:`flapenv.trim.params_record`).

    The bird's shoulder flapping amplitude is an unknown of its level-flight solve (a trim
    input), so with ``inputs`` (the cycle's) it is recorded at the solved value
    ``inputs["A_sx"]`` whatever ``params`` says.
    """
    rec = params_record(params) if not isinstance(params, dict) else json.loads(json.dumps(params))
    if name == "bird" and inputs is not None:
        rec["gait"]["shoulder_z"]["amplitude"] = float(inputs["A_sx"])
    return rec


def mismatch(name, trim: TrimCycle, params, *, check_grid: bool = True) -> Optional[str]:
    """None if ``trim`` was solved for ``params`` (and, with ``check_grid``, on the environment
    grid :data:`GRID_STEPS`), else a sentence saying what differs."""
    if trim.params is None:
        return "the cycle records no parameters"
    have = trim_key(name, trim.params, trim.inputs)
    want = trim_key(name, params, trim.inputs)
    if have != want:
        diff = _diff(have, want)
        return "solved for other parameters: " + "; ".join(diff[:6]) + (" …" if len(diff) > 6 else "")
    if check_grid and trim.n_nodes != GRID_STEPS[name]:
        return f"solved on a grid of {trim.n_nodes} steps, the environment steps on {GRID_STEPS[name]}"
    return None


def _diff(a, b, prefix=""):
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    if a != b:
        out.append(f"{prefix[:-1]}: cycle {a!r} vs requested {b!r}")
    return out


def cache_dir() -> Path:
    """``$FLAPENV_CACHE_DIR`` or ``~/.cache/flapenv``."""
    env = os.environ.get("FLAPENV_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "flapenv"


def _cache_path(name, params) -> Path:
    key = json.dumps({"name": name, "grid": GRID_STEPS[name], "params": params_record(params)}, sort_keys=True)
    return cache_dir() / "trim" / f"{name}-{hashlib.sha256(key.encode()).hexdigest()[:16]}.npz"


def solve_trim(name: str, params=None) -> TrimCycle:
    """Solve a flier's trim cycle afresh on the environment grid (what ``--regenerate`` writes).

    Raises RuntimeError if the solver does not converge (the message says why).
    """
    _check_name(name)
    params = _default_params(name) if params is None else params
    _check_params(name, params)
    if name == "hawkmoth":
        from flapenv.analyses.hawkmoth import hover_trim_cycle

        return hover_trim_cycle(params, n_steps=GRID_STEPS["hawkmoth"])
    from flapenv.analyses.bird import bird_trim_cycle

    return bird_trim_cycle(params, n_steps=GRID_STEPS["bird"])


def trim_for(name: str, params=None, *, solve: bool = True, verbose: bool = True) -> TrimCycle:
    """The trim cycle of ``name`` for ``params`` (None: the defaults, i.e. the shipped cycle).

    Parameters
    ----------
    solve : bool
        Solve (and cache) a cycle when neither the shipped file nor the cache holds one for
        these parameters. False: raise a ValueError naming the mismatch instead.
    verbose : bool
        Announce a solve on stderr with its duration.
    """
    _check_name(name)
    params = _default_params(name) if params is None else params
    _check_params(name, params)
    shipped = load_trim(name)
    why = mismatch(name, shipped, params)
    if why is None:
        return shipped
    path = _cache_path(name, params)
    if path.exists():
        try:
            cached = TrimCycle.load(path, regenerate=f"delete {path}")
            if mismatch(name, cached, params) is None:
                return cached
        except TrimFileError:
            pass  # a corrupt cache entry is re-solved and overwritten
    if not solve:
        raise ValueError(f"the shipped {name} trim cycle does not fit these parameters ({why}); "
                         f"pass solve=True (the default) to solve one, or use the default parameters")
    if verbose:
        print(f"flapenv: solving the {name} trim cycle for non-default parameters ({why}) …",
              file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        tc = solve_trim(name, params)
    except RuntimeError as e:
        raise ValueError(f"no {name} trim cycle for these parameters: {e}") from None
    problem = mismatch(name, tc, params)
    if problem is not None:  # the solver must record what it solved for
        raise RuntimeError(f"solved {name} cycle does not record its parameters: {problem}")
    try:
        tc.save(path)
        where = f"cached in {path}"
    except OSError as e:
        where = f"not cached ({e})"
    if verbose:
        print(f"flapenv: {name} trim cycle solved in {time.perf_counter() - t0:.1f} s, {where}",
              file=sys.stderr, flush=True)
    return tc


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(prog="python -m flapenv.analyses.trim",
                                 description="Show, re-solve or regenerate the shipped trim cycles.")
    ap.add_argument("--regenerate", action="store_true", help="re-solve and overwrite flapenv/data/*_trim.npz")
    ap.add_argument("names", nargs="*", metavar="name", help="hawkmoth and/or bird (default: both)")
    args = ap.parse_args(argv)
    bad = [n for n in args.names if n not in GRID_STEPS]
    if bad:
        ap.error(f"unknown flier(s) {bad}; choose from {sorted(GRID_STEPS)}")
    for name in args.names or list(GRID_STEPS):
        if args.regenerate:
            t0 = time.perf_counter()
            tc = solve_trim(name)
            print(f"wrote {tc.save(DATA_DIR / f'{name}_trim.npz')} ({time.perf_counter() - t0:.1f} s)")
        else:
            tc = load_trim(name)
        mu = ", ".join(f"{m.real:.4f}{m.imag:+.4f}j" for m in tc.multipliers)
        print(f"{name}: T = {tc.period:.6g} s, {tc.n_nodes} steps, inputs {tc.inputs}, multipliers [{mu}]")


if __name__ == "__main__":
    main()
