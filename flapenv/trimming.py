"""Solving trim cycles, tying them to their parameters, and regenerating the shipped files.

* :func:`solve_trim` — the cycle of a flier for a parameter set on the environment grid
  (hawkmoth: hover, pure-cosine torque gauge; bird: level flight, flapping amplitude free).
* :func:`trim_for` — what an environment flies: the shipped cycle when the parameters are the
  ones it was solved for, else a cycle from the on-disk cache, else a fresh solve (announced,
  timed, then cached). An environment never flies a cycle solved for other parameters.
* What a cycle *is* does not change with the parameters: the hawkmoth's is hover, the bird's
  level flight (zero mean climb rate), and the bird's climbing and descending cycles
  (``bird_climb``, ``bird_descend``) are the cycles of the amplitude family that climb at the
  rate of the shipped ones (:func:`target_climb_rate`, +0.12 / −0.11 m/s). The shipped files
  are these cycles for the default parameters, at the amplitudes :data:`AMPLITUDE_CYCLES`; for
  other parameters the amplitude is solved for the climb rate (one shooting solve with the
  amplitude free and the mean climb rate as the extra equation) and the solved cycle's climb
  rate is checked (:func:`mismatch`). Parameters for which the cycle cannot exist (no air, no
  weight) are refused up front, naming the parameter; a solve that does not converge is a
  ValueError that says so.
* ``python -m flapenv.trimming --regenerate [hawkmoth] [bird] [bird_climb] [bird_descend]``
  rewrites ``flapenv/data/*_trim.npz`` (a test re-solves them and compares, so shipped data cannot go
  stale silently).

Cache directory: ``$FLAPENV_CACHE_DIR`` or ``~/.cache/flapenv`` (``trim/<name>-<hash>.npz``,
the hash over the full parameter record and the grid). Entries are written atomically (unique
temporary file, then a replace), so concurrent solvers and readers of the same parameters never
see a partial file; a damaged entry is discarded with a :class:`TrimCacheWarning` naming it and
re-solved, and an entry that does not fit its parameters is re-solved and replaced.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Optional

import numpy as np

from flapenv.cycles import (DATA_DIR, SHIPPED, TrimCycle, TrimFileError, cycle_names_parser, load_trim,
                            params_record, parse_cycle_names, summary)

__all__ = ["GRID_STEPS", "AMPLITUDE_CYCLES", "CLIMB_RATE_TOL", "TrimCacheWarning", "flier_of", "solve_trim",
           "trim_for", "trim_key", "mismatch", "climb_rate", "target_climb_rate", "cache_dir", "main"]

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
#: authority, so the level cycle's amplitude is inside the action range of the target. These
#: amplitudes hold for the default parameters only: what defines the two cycles is their climb
#: rate (:func:`target_climb_rate`), for which the amplitude is solved at other parameters.
AMPLITUDE_CYCLES = {"bird_climb": 45.5, "bird_descend": 41.0}
#: Largest accepted difference [m/s] between a solved climbing/descending cycle's mean climb rate
#: and its target (the solve converges to ~1e-9 m/s).
CLIMB_RATE_TOL = 1e-6


class TrimCacheWarning(UserWarning):
    """A trim cache entry was damaged and has been discarded (it is re-solved)."""


def climb_rate(trim: TrimCycle) -> float:
    """Mean climb rate W̄_ff = mean(u sin θ − w cos θ) [m/s, up] of a bird cycle over its grid
    nodes (the quadrature of the level-flight condition)."""
    x = np.asarray(trim.x)[:-1]
    return float(np.mean(x[:, 0] * np.sin(x[:, 3]) - x[:, 1] * np.cos(x[:, 3])))


@lru_cache(maxsize=None)
def target_climb_rate(name: str) -> float:
    """The mean climb rate [m/s, up] that defines ``name``: that of its shipped cycle (0 for
    level flight; the climbing and descending cycles of :data:`AMPLITUDE_CYCLES`)."""
    _check_name(name)
    if flier_of(name) != "bird":
        raise ValueError(f"name must be a bird cycle {tuple(n for n in NAMES if SHIPPED[n] == 'bird')}, got {name!r}")
    return 0.0 if name == "bird" else climb_rate(load_trim(name))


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


def _check_solvable(name, params):
    """Refuse parameters for which the cycle ``name`` cannot exist (ValueError naming the
    parameter and why), before any solve: both trims balance the weight with aerodynamic lift."""
    if flier_of(name) == "hawkmoth":
        rho, g, where = params.rho, params.g, "HawkmothParams"
        what = "hover"
    else:
        rho, g, where = params.body.rho, params.body.g, "BirdParams.body"
        what = "level flight" if name == "bird" else "climbing or descending flight"
    if not rho > 0:
        raise ValueError(f"no {name} trim cycle exists for these parameters: {where}.rho = {rho!r} "
                         f"means no air, hence no lift to carry the weight in {what}; rho must be > 0 [kg/m^3]")
    if not g > 0:
        raise ValueError(f"no {name} trim cycle exists for these parameters: {where}.g = {g!r} means no "
                         f"weight, and {what} is defined by lift balancing the weight (without it the "
                         f"trim degenerates: no flapping needed, no periodic orbit to solve for); g must be > 0 [m/s^2]")


def _is_default(name, params) -> bool:
    """Whether ``params`` are the defaults (the bird's amplitude, a solve unknown, aside)."""
    free = {"A_sx": 0.0}
    return trim_key(name, params, free) == trim_key(name, _default_params(name), free)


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
    grid :data:`GRID_STEPS`) and is the cycle ``name`` means, else a sentence saying what differs.

    ``bird_climb`` / ``bird_descend`` must be at their amplitude :data:`AMPLITUDE_CYCLES` for the
    default parameters (the shipped cycles) and climb at :func:`target_climb_rate` (within
    :data:`CLIMB_RATE_TOL`, computed from the cycle's states) for any other parameters."""
    if trim.params is None:
        return "the cycle records no parameters"
    have = trim_key(name, trim.params, trim.inputs)
    want = trim_key(name, params, trim.inputs)
    if have != want:
        diff = _diff(have, want)
        return "solved for other parameters: " + "; ".join(diff[:6]) + (" …" if len(diff) > 6 else "")
    if check_grid and trim.n_nodes != GRID_STEPS[name]:
        return f"solved on a grid of {trim.n_nodes} steps, the environment steps on {GRID_STEPS[name]}"
    if name in AMPLITUDE_CYCLES and _is_default(name, params):
        # the shipped cycle: the amplitude of the family that defines it
        want_A = math.radians(AMPLITUDE_CYCLES[name])
        if abs(float(trim.inputs["A_sx"]) - want_A) > 1e-12:
            return (f"a cycle at A_sx = {math.degrees(float(trim.inputs['A_sx'])):.4g} deg, "
                    f"{name} is the cycle at {AMPLITUDE_CYCLES[name]:g} deg")
    elif name in AMPLITUDE_CYCLES:  # other parameters: the climb rate that defines it
        rate, want = climb_rate(trim), target_climb_rate(name)
        if not abs(rate - want) <= CLIMB_RATE_TOL:
            return (f"a cycle climbing at {rate:+.4g} m/s, {name} is the cycle climbing at {want:+.4g} m/s "
                    f"(the rate of the shipped cycle)")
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

    ``bird_climb`` / ``bird_descend``: at the default parameters the cycle at the fixed amplitude
    :data:`AMPLITUDE_CYCLES` (the shipped file); for other parameters the cycle whose mean climb
    rate is :func:`target_climb_rate`, the amplitude solved for.

    Raises ValueError for parameters without such a cycle (naming the parameter), RuntimeError
    if the solver does not converge (the message says why).
    """
    _check_name(name)
    params = _default_params(name) if params is None else params
    _check_params(name, params)
    _check_solvable(name, params)
    if name == "hawkmoth":
        from flapenv.studies.hawkmoth import hover_trim_cycle

        return hover_trim_cycle(params, n_steps=GRID_STEPS["hawkmoth"])
    if name in AMPLITUDE_CYCLES:
        # continuation from the level cycle of the same parameters (shipped, cached or solved)
        level = trim_for("bird", params, verbose=False)
        if _is_default(name, params):
            from flapenv.studies.bird import bird_amplitude_cycle

            return bird_amplitude_cycle(AMPLITUDE_CYCLES[name], params, n_steps=GRID_STEPS[name],
                                        x_guess=level.x[0])
        return _climb_rate_cycle(name, params, level)
    from flapenv.studies.bird import bird_trim_cycle

    return bird_trim_cycle(params, n_steps=GRID_STEPS["bird"])


def _climb_rate_cycle(name, params, level: TrimCycle, tol: float = 1e-9) -> TrimCycle:
    """The bird cycle of the amplitude family climbing at :func:`target_climb_rate` (``name``):
    one shooting solve, unknowns the nodes and A_sx, extra equation W̄_ff = target (like the
    level-flight solve, paper eqs. 23–24, with another right-hand side), started from the level
    cycle ``level`` of the same parameters at its amplitude plus the shipped cycles' offset."""
    from analysis import MeanCondition, shoot
    from flapenv.models.protocol import FlierField
    from flapenv.studies import bird as sb

    target, n_steps = target_climb_rate(name), GRID_STEPS[name]
    offset = math.radians(AMPLITUDE_CYCLES[name]) - float(load_trim("bird").inputs["A_sx"])
    times = sb.shooting_times(params.period, 4, n_steps)
    field = FlierField()  # p = make_p(theta), a prepared model

    def make_p(theta):
        return sb.prepared_model(params.with_amplitude(math.degrees(float(theta[0]))), times=times)

    def wff(t, x):
        return x[..., 0] * np.sin(x[..., 3]) - x[..., 1] * np.cos(x[..., 3])

    def wff_grad(t, x):
        g = np.zeros(x.shape)
        g[..., 0], g[..., 1] = np.sin(x[..., 3]), -np.cos(x[..., 3])
        g[..., 3] = x[..., 0] * np.cos(x[..., 3]) + x[..., 1] * np.sin(x[..., 3])
        return g

    res = shoot(field.f, params.period, level.x[0], n_segments=4, n_steps=n_steps, dfdx=field.dfdx,
                theta0=[float(level.inputs["A_sx"]) + offset], make_p=make_p,
                conditions=[MeanCondition(wff, target, grad=wff_grad)], theta_scale=[0.1], tol=tol,
                lam0=1e-3, nu=sb.LM_NU, max_iter=50)
    if not res.success:
        raise RuntimeError(f"the {name} solve for a climb rate of {target:+.4g} m/s did not converge: {res.message}")
    A = float(res.theta[0])
    model = make_p(res.theta)
    sm = sb.cycle_summary(res, model)
    p = model.params
    meta = {
        "source": "flapenv.trimming (amplitude family: A_sx solved for the shipped cycle's climb rate)",
        "params": params_record(p), "A_sx_deg": math.degrees(A), "target_climb_rate": target,
        "mean_W_ff": sm["mean_W_ff"], "mean_U_ff": sm["mean_U_ff"], "path_angle_deg": sm["path_angle_deg"],
        "SM": p.SM, "r_sh_z": p.r_sh_z, "circulation": p.aero.circulation, "jacobian": p.aero.jacobian,
        "tol": tol, "lm_lam0": 1e-3, "lm_nu": sb.LM_NU, "x_guess": np.asarray(level.x[0], float).tolist(),
        "state": ["u [m/s]", "w [m/s]", "q [rad/s]", "theta [rad]"],
    }
    return TrimCycle.from_shooting("bird", res, {"A_sx": A, "r_sh_z": p.r_sh_z}, meta, n_nodes=n_steps)


def _read_cache(name, params, path) -> Optional[TrimCycle]:
    """The cached cycle at ``path`` if it is whole and fits ``params``; a damaged entry is
    discarded with a :class:`TrimCacheWarning` naming it."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as e:
        warnings.warn(f"flapenv: trim cache entry {path} is unreadable ({e}); solving anew",
                      TrimCacheWarning, stacklevel=3)
        return None
    try:
        cached = TrimCycle.from_bytes(data, source=path, regenerate=f"delete {path}")
    except TrimFileError as e:
        warnings.warn(f"flapenv: discarding the damaged trim cache entry {path} ({e.reason}); "
                      f"re-solving it", TrimCacheWarning, stacklevel=3)
        try:
            path.unlink()
        except OSError:
            pass  # gone already, or a read-only cache: the re-solve replaces it if it can
        return None
    return cached if mismatch(name, cached, params) is None else None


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
    cached = _read_cache(name, params, path)
    if cached is not None:
        return cached
    if not solve:
        raise ValueError(f"the shipped {name} trim cycle does not fit these parameters ({why}); "
                         f"pass solve=True (the default) to solve one, or use the default parameters")
    _check_solvable(name, params)
    if verbose:
        print(f"flapenv: solving the {name} trim cycle for non-default parameters ({why}) …",
              file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    try:
        tc = solve_trim(name, params)
    except (RuntimeError, ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        raise ValueError(f"no {name} trim cycle found for these parameters: the trim solve failed "
                         f"({e}); the parameters are probably outside the range in which this flier "
                         f"can fly the cycle") from None
    problem = mismatch(name, tc, params)
    if problem is not None:  # the solver must record what it solved for, and solve what was asked
        raise ValueError(f"the solved {name} trim cycle does not fit the parameters: {problem}")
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
