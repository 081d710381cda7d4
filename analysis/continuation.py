"""Natural-parameter continuation of periodic orbits (secant predictor, shooting corrector)."""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np
from scipy.optimize import OptimizeResult

from .shooting import shoot

__all__ = ["ContinuationResult", "continue_orbits"]

#: Upper bound of ``max_halvings``.
MAX_HALVINGS = 60


class ContinuationResult(OptimizeResult):
    """Result of :func:`continue_orbits`.

    Attributes
    ----------
    s : ndarray
        Parameter values reached (requested values plus any inserted by step halving).
    solutions : list of ShootingResult
        One converged orbit per entry of ``s``.
    multipliers : ndarray, shape (len(s), n)
    success : bool
        Every requested value was reached.
    message : str
        Why the branch stopped, if it did.
    """


def continue_orbits(
    f: Callable,
    T,
    x_guess,
    s_values: Sequence[float],
    make_p: Callable,
    *,
    theta0=None,
    max_halvings: int = 3,
    progress: bool = False,
    desc: str = "continuation",
    **shoot_kwargs,
) -> ContinuationResult:
    """Follow a family of periodic orbits along a parameter ``s``.

    Parameters
    ----------
    f, T : as in :func:`analysis.shooting.shoot`.
    x_guess : array_like
        Guess of the orbit at the first ``s`` (a point or all node points).
    s_values : sequence of float
        Parameter values in the order to visit (monotone).
    make_p : callable
        ``make_p(s) -> p``; with free parameters (``theta0`` given) ``make_p(s, θ) -> p``.
    theta0 : array_like, optional
        Initial free parameters (solved together with the orbit at every ``s``; pass the
        matching ``conditions`` in ``shoot_kwargs``).
    max_halvings : int
        When the corrector fails, the step is halved up to this many times before the branch
        is declared lost; an integer in ``[0, MAX_HALVINGS]`` (60: a step of 2⁻⁶⁰ of the
        interval is below double-precision resolution of ``s`` anyway).
    progress : bool
        Show a progress bar (tqdm).
    **shoot_kwargs
        Passed to :func:`shoot` (``n_segments``, ``n_steps``, ``dfdx``, ``conditions``, ...).

    Returns
    -------
    ContinuationResult
        Stops cleanly, with ``success=False`` and a message, where the branch is lost (the
        corrector does not converge even after step halving — e.g. near a fold, or where
        periodic orbits cease to exist), or when no orbit is found at the first value (then
        ``s`` and ``solutions`` are empty). Raises only on bad input.
    """
    if isinstance(max_halvings, bool) or not isinstance(max_halvings, (int, np.integer)) or not (
        0 <= max_halvings <= MAX_HALVINGS
    ):
        raise ValueError(f"max_halvings must be an integer in [0, {MAX_HALVINGS}], got {max_halvings!r}")
    s_req = np.asarray(s_values, dtype=float)
    if s_req.ndim != 1 or s_req.size < 1 or not np.all(np.isfinite(s_req)):
        raise ValueError("s_values must be a non-empty finite 1-D sequence")
    d = np.diff(s_req)
    if d.size and not (np.all(d > 0) or np.all(d < 0)):
        raise ValueError("s_values must be strictly monotone")
    free = theta0 is not None

    def solve(s, guess, th):
        if free:
            return shoot(f, T, guess, theta0=th, make_p=lambda t, s=s: make_p(s, t), **shoot_kwargs)
        return shoot(f, T, guess, make_p(s), **shoot_kwargs)

    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=s_req.size, desc=desc)
    s_done, sols = [], []
    message = "all parameter values reached"
    ok = True
    guess = np.asarray(x_guess, dtype=float)
    th = None if not free else np.atleast_1d(np.asarray(theta0, dtype=float))
    h_full = None
    for target in s_req:
        # adaptive substeps towards each requested value: halve on failure, regrow on success
        h_cur = None
        while True:
            s_goal = target if h_cur is None or not s_done else (
                s_done[-1] + h_cur if abs(h_cur) < abs(target - s_done[-1]) else target
            )
            if len(sols) >= 2:
                w = (s_goal - s_done[-1]) / (s_done[-1] - s_done[-2])
                g = sols[-1].points + w * (sols[-1].points - sols[-2].points)
                tg = None if not free else sols[-1].theta + w * (sols[-1].theta - sols[-2].theta)
            elif sols:
                g, tg = sols[-1].points, (sols[-1].theta if free else None)
            else:
                g, tg = guess, th
            sol = solve(s_goal, g, tg)
            if sol.success:
                s_done.append(s_goal)
                sols.append(sol)
                if s_goal == target:
                    break
                h_cur = 2.0 * h_cur
                continue
            if not sols:
                ok = False
                message = f"no periodic orbit found at the first value s = {s_goal:.6g} ({sol.message})"
                break
            step = s_goal - s_done[-1]
            if h_full is None or abs(target - s_done[-1]) > abs(h_full):
                h_full = target - s_done[-1]
            if abs(step) <= abs(h_full) / 2.0**max_halvings * (1 + 1e-12):
                ok = False
                message = (
                    f"branch lost after s = {s_done[-1]:.6g}: shooting did not converge at s = "
                    f"{s_goal:.6g} ({sol.message}) even with the step halved {max_halvings} times"
                )
                break
            h_cur = 0.5 * step
        if not ok:
            break
        h_full = None
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    mult = np.array([s.multipliers for s in sols]) if sols else np.zeros((0, 0))
    return ContinuationResult(
        s=np.array(s_done), solutions=sols, multipliers=mult, success=ok, message=message
    )
