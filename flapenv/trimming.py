"""Solving trim cycles, tying them to their parameters, and regenerating the shipped files.

* :func:`solve_trim` — the cycle of a flier for a parameter set on the environment grid
  (hawkmoth: hover, pure-cosine torque gauge; bird: level flight, flapping amplitude free).
* :func:`trim_for` — what an environment flies: the shipped cycle when the parameters are the
  ones it was solved for, else a cycle from the on-disk cache, else a fresh solve (announced,
  timed, then cached). An environment never flies a cycle solved for other parameters.
* ``python -m flapenv.trimming --regenerate [hawkmoth] [bird] [bird_climb] [bird_descend]``
  rewrites ``flapenv/data/*_trim.npz`` (a test re-solves them and compares, so shipped data cannot go
  stale silently).

Cache directory: ``$FLAPENV_CACHE_DIR`` or ``~/.cache/flapenv`` (``trim/<name>-<hash>.npz``,
the hash over the full parameter record and the grid).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Optional

from flapenv.cycles import (DATA_DIR, SHIPPED, TrimCycle, TrimFileError, cycle_names_parser, load_trim,
                            params_record, parse_cycle_names, summary)

__all__ = ["GRID_STEPS", "AMPLITUDE_CYCLES", "flier_of", "solve_trim", "trim_for", "trim_key", "mismatch", "cache_dir", "main"]

#: RK4 steps per wingbeat on which each cycle is solved and the environment steps: the hawkmoth
#: needs 120 to resolve its stroke reversals, the bird's lifting line 160 (both the papers' grids
#: refined until the multipliers settle, docs/hawkmoth.md and docs/bird.md). The bird's climbing
#: and descending cycles share the level cycle's grid (an episode starts on one, ends on the other).
GRID_STEPS = {"hawkmoth": 120, "bird": 160, "bird_climb": 160, "bird_descend": 160}
NAMES = tuple(GRID_STEPS)

#: Fixed flapping amplitudes A_sx [deg] of the bird's shipped climbing and descending cycles
#: (points of the paper's amplitude family, §4.2). Why these and not the paper's 44° / 42°: those
#: lie 0.7° above / 1.3° below level flight (A_sx* = 43.32°), and the level cycle is then only 0.42 /
#: 0.83 from them in the env's weighted norm — the climb target would start inside its own
#: success radius (0.5). 45.5° and 41.0° are +2.18° / −2.32° from level: the start lies 1.35 /
#: 1.43 from the target (about 3 success radii, like the hawkmoth altitude task's 2 cm = 2.0),
#: the mean climb rate is +0.12 / −0.11 m/s, and the offset uses 73 % / 77 % of the ±3° amplitude
#: authority, so the level cycle's amplitude is inside the action range of the target.
AMPLITUDE_CYCLES = {"bird_climb": 45.5, "bird_descend": 41.0}


def flier_of(name) -> str:
    """The flier (``"hawkmoth"`` or ``"bird"``) a cycle name belongs to."""
    _check_name(name)
    return SHIPPED[name]


def _check_name(name):
    if name not in GRID_STEPS:
        raise ValueError(f"name must be one of {NAMES}, got {name!r}")


def _default_params(name):
    if SHIPPED.get(name) == "hawkmoth":
        from flapenv.models.hawkmoth import HawkmothParams

        return HawkmothParams()
    from flapenv.models.bird import BirdParams

    return BirdParams()


def _check_params(name, params):
    cls = type(_default_params(name))
    if not isinstance(params, cls):
        raise TypeError(f"params must be a {cls.__name__} for the {name}, got {type(params).__name__}")


def trim_key(name: str, params, inputs: Optional[dict] = None) -> dict:
    """The parameter record a cycle is identified by (:func:`flapenv.cycles.params_record`).

    The bird's shoulder flapping amplitude is an unknown of its level-flight solve (a trim
    input), so with ``inputs`` (the cycle's) it is recorded at the solved value
    ``inputs["A_sx"]`` whatever ``params`` says.
    """
    rec = params_record(params) if not isinstance(params, dict) else json.loads(json.dumps(params))
    # A field added to the parameters after a cycle was recorded enters at its default: a new
    # field's default keeps the physics it was solved with (e.g. the hawkmoth's kappa_theta,
    # kappa_D = 1 run the same generated arithmetic as before they existed).
    for key, value in params_record(_default_params(name)).items():
        rec.setdefault(key, value)
    if SHIPPED.get(name, name) == "bird" and inputs is not None:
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
    if name in AMPLITUDE_CYCLES:  # the amplitude is this cycle's defining parameter, not an unknown
        want_A = math.radians(AMPLITUDE_CYCLES[name])
        if abs(float(trim.inputs["A_sx"]) - want_A) > 1e-12:
            return (f"a cycle at A_sx = {math.degrees(float(trim.inputs['A_sx'])):.4g} deg, "
                    f"{name} is the cycle at {AMPLITUDE_CYCLES[name]:g} deg")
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
        from flapenv.studies.hawkmoth import hover_trim_cycle

        return hover_trim_cycle(params, n_steps=GRID_STEPS["hawkmoth"])
    if name in AMPLITUDE_CYCLES:
        from flapenv.studies.bird import bird_amplitude_cycle

        # continuation from the level cycle of the same parameters (shipped, cached or solved)
        level = trim_for("bird", params, verbose=False)
        return bird_amplitude_cycle(AMPLITUDE_CYCLES[name], params, n_steps=GRID_STEPS[name], x_guess=level.x[0])
    from flapenv.studies.bird import bird_trim_cycle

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
    ap = cycle_names_parser("python -m flapenv.trimming", "Show, re-solve or regenerate the shipped trim cycles.",
                            GRID_STEPS)
    ap.add_argument("--regenerate", action="store_true", help="re-solve and overwrite flapenv/data/*_trim.npz")
    args = parse_cycle_names(ap, GRID_STEPS, argv)
    for name in args.names:
        if args.regenerate:
            t0 = time.perf_counter()
            tc = solve_trim(name)
            print(f"wrote {tc.save(DATA_DIR / f'{name}_trim.npz')} ({time.perf_counter() - t0:.1f} s)")
        else:
            tc = load_trim(name)
        print(summary(name, tc))


if __name__ == "__main__":
    main()
