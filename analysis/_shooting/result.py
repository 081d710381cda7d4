"""The result of :func:`analysis.shoot` and the cycle data computed from a solved problem."""

from __future__ import annotations

import numpy as np
from scipy.optimize import OptimizeResult

from ..floquet import floquet


class ShootingResult(OptimizeResult):
    """Result of :func:`analysis.shoot` (an :class:`scipy.optimize.OptimizeResult`).

    Attributes
    ----------
    success : bool
        ``max |E| < tol`` was reached.
    status : int
        0 converged, 1 iteration limit, 2 no step could reduce the residual, 3 non-finite
        (at the initial guess, or while filling the nodes from an ``(n,)`` guess).
    message : str
    nit, njev : int
        Accepted LM steps and Jacobian evaluations.
    residual_history : ndarray
        ``max |E|`` (scaled) at the start and after every accepted step.
    lam_history : ndarray
        Damping λ used for each accepted step.
    points : ndarray, shape (S, n)
        Node states; ``x0 = points[0]`` is the orbit at ``t0``.
    theta : ndarray or None
        Free parameters; ``p`` the parameter object they give.
    t_nodes : ndarray, shape (S,)
    t, x : ndarray
        The cycle on the RK4 grid, shapes ``(S m + 1,)`` and ``(S m + 1, n)``.
    stm : ndarray, shape (S m + 1, n, n)
        ``Φ(t, t0)`` along the cycle (for transporting Floquet vectors).
    segment_jacobians : ndarray, shape (S, n, n)
    monodromy : ndarray, shape (n, n)
        ``J_{S−1} ⋯ J_0`` (Ducci et al. 2021, eq. 19).
    floquet : FloquetResult
        Multipliers, exponents, eigenvectors, doubling times, Liouville diagnostic.
    multipliers : ndarray
    condition_values : ndarray
        Values of the extra conditions (means, fixed components) on the final cycle.
    steps_per_period : int
        Total RK4 steps over the period actually used (``S · m``).
    linear_solver : str
        ``"dense"`` or ``"sparse"``: how the Jacobian was assembled and the LM steps solved.
    """


def _common(problem, condition_values):
    return dict(t_nodes=problem.t_nodes, T=problem.T, condition_values=condition_values,
                steps_per_period=problem.S * problem.m, n_segments=problem.S, jac=problem.jac,
                linear_solver=problem.linear_solver)


def fill_failure(problem, points, message) -> ShootingResult:
    """Status 3: the vector field turned non-finite while the nodes were filled from a guess."""
    return ShootingResult(
        success=False, status=3, message=message, nit=0, njev=0,
        residual_history=np.array([np.inf]), lam_history=np.zeros(0), points=points,
        x0=points[0].copy(), theta=problem.theta0.copy() if problem.free else None, p=problem.p0,
        **_common(problem, np.full(len(problem.conditions), np.nan)),
    )


def shooting_result(problem, outcome) -> ShootingResult:
    """The result of a finished iteration, with the cycle data unless it ended non-finite."""
    points, theta = outcome.iterate
    ev = outcome.evaluation
    res = ShootingResult(
        success=outcome.status == 0, status=outcome.status, message=outcome.message,
        nit=outcome.nit, njev=outcome.njev, residual_history=np.array(outcome.residual_history),
        lam_history=np.array(outcome.lam_history), points=points, x0=points[0].copy(),
        theta=theta if problem.free else None, p=problem.params(theta),
        **_common(problem, ev.condition_values),
    )
    if outcome.status != 3:
        _add_cycle(res, problem, ev.flow)
    return res


def _add_cycle(res, problem, fl):
    """Monodromy, Floquet data and the cycle with ``Φ(t, t0)`` on the RK4 grid."""
    S, n = problem.S, problem.n
    segJ = fl.stm
    mono = np.eye(n)
    cum = [np.eye(n)]
    for s in range(S):
        mono = segJ[s] @ mono
        cum.append(mono)
    tr = float(np.sum(fl.trace_integral)) if fl.trace_integral is not None else None
    res.segment_jacobians = segJ
    res.monodromy = mono
    res.floquet = floquet(mono, problem.T, trace_integral=tr)
    res.multipliers = res.floquet.multipliers
    ts = np.concatenate([fl.t[:-1, s] for s in range(S)] + [np.array([problem.t0 + problem.T])])
    xs = np.concatenate([fl.xs[:-1, s] for s in range(S)] + [fl.x[-1:]])
    stms = np.concatenate([fl.stms[:-1, s] @ cum[s] for s in range(S)] + [mono[None]])
    res.t, res.x, res.stm = ts, xs, stms
