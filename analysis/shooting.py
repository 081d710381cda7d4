"""Multiple shooting for periodic orbits of T-periodic non-autonomous systems.

The periodic orbit ``x(t + T) = x(t)`` of ``ẋ = f(t, x, p)`` is split at ``S`` equally spaced
nodes ``t_k = t0 + kT/S``; the unknowns are the node states ``x_0 … x_{S−1}`` and optionally a
few free parameters ``θ`` (with ``p = make_p(θ)``), the equations are the continuity conditions
``φ_k(x_k) − x_{k+1} = 0`` (``x_S ≡ x_0``) plus as many extra scalar conditions as there are
free parameters (a cycle mean equals a target, a component is fixed at a node, …). This is the
scheme of Ducci et al. (2021), eq. 16, with the duplicated end point eliminated: the paper's
"M points" are ``S = M − 1`` segments here.

The system is solved by Levenberg–Marquardt with Marquardt's diagonal scaling and an adaptive
damping ``λ`` (the paper's eq. 18 / Algorithm 1). All segments, and all finite-difference
columns, are integrated in one batched call per RK4 stage.

This module is the front end (argument checks, then dispatch), as ``least_squares`` is in
scipy: the problem (residual and Jacobian) is :class:`analysis._shooting.problem.ShootingProblem`,
the iteration :func:`analysis._shooting.lm.levenberg_marquardt`, the result
:class:`ShootingResult`.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np

from ._shooting.lm import levenberg_marquardt
from ._shooting.problem import DENSE_MAX_UNKNOWNS, FixedCondition, Iterate, MeanCondition, ShootingProblem
from ._shooting.result import ShootingResult, fill_failure, shooting_result
from .floquet import check_period
from .integrate import check_state, check_steps

__all__ = ["MeanCondition", "FixedCondition", "ShootingResult", "shoot"]


def _check_solver_options(tol, lam0, nu, jac, dfdx, linear_solver):
    if not (tol > 0):
        raise ValueError(f"tol must be > 0, got {tol}")
    if not (lam0 >= 0) or not (nu > 1):
        raise ValueError(f"lam0 must be >= 0 and nu > 1, got lam0={lam0}, nu={nu}")
    if jac is None:
        jac = "variational" if dfdx is not None else "fd"
    if jac not in ("variational", "fd"):
        raise ValueError(f"jac must be 'variational' or 'fd', got {jac!r}")
    if jac == "variational" and dfdx is None:
        raise ValueError("jac='variational' needs dfdx")
    if linear_solver not in ("auto", "dense", "sparse"):
        raise ValueError(f"linear_solver must be 'auto', 'dense' or 'sparse', got {linear_solver!r}")
    return jac


def _check_unknowns(theta0, make_p, conditions):
    """Free parameters and extra conditions: returns ``(k, conditions)`` (``k`` free)."""
    k = 0
    if theta0 is not None:
        if make_p is None:
            raise ValueError("make_p is required with theta0")
        th0 = np.atleast_1d(np.asarray(theta0, dtype=float))
        if th0.ndim != 1 or not np.all(np.isfinite(th0)):
            raise ValueError("theta0 must be a finite 1-D array")
        k = th0.size
    conditions = tuple(conditions)
    for c in conditions:
        if not isinstance(c, (MeanCondition, FixedCondition)):
            raise TypeError(f"conditions must be MeanCondition or FixedCondition, got {type(c).__name__}")
    if len(conditions) < k:
        raise ValueError(f"{k} free parameter(s) need at least {k} extra condition(s), got {len(conditions)}")
    return k, conditions


def _check_shapes(conditions, n, S, scale):
    for c in conditions:
        if isinstance(c, FixedCondition) and not (0 <= c.index < n and 0 <= c.node < S):
            raise ValueError(f"FixedCondition index must be in [0, {n}) and node in [0, {S})")
        if isinstance(c, MeanCondition) and isinstance(c.g, (int, np.integer)) and not 0 <= c.g < n:
            raise ValueError(f"MeanCondition index must be in [0, {n})")
    if scale is not None and not np.all(np.broadcast_to(np.asarray(scale, float), (n,)) > 0):
        raise ValueError("scale must be positive")


def shoot(
    f: Callable,
    T,
    x_guess,
    p=None,
    *,
    n_segments: int = 4,
    n_steps: int = 200,
    dfdx: Optional[Callable] = None,
    jac: Optional[str] = None,
    theta0=None,
    make_p: Optional[Callable] = None,
    conditions: Sequence = (),
    scale=None,
    theta_scale=None,
    tol: float = 1e-8,
    max_iter: int = 50,
    lam0: float = 1e-3,
    nu: float = 10.0,
    t0: float = 0.0,
    eps=None,
    theta_eps=None,
    batched_theta: bool = False,
    callback: Optional[Callable] = None,
    linear_solver: str = "auto",
) -> ShootingResult:
    """Find a T-periodic orbit by multiple shooting and Levenberg–Marquardt.

    Parameters
    ----------
    f : callable
        Batched vector field ``f(t, x, p)``.
    T : float
        Period of the forcing, and of the orbit sought.
    x_guess : array_like, shape (n,) or (S, n)
        A guess of the orbit at ``t0`` (the other nodes are then filled by integrating it, as in
        Ducci et al. 2021), or guesses at every node.
    p : object
        Parameters when there are no free parameters.
    n_segments : int
        Number of shooting segments ``S >= 1`` (``S = 1``: single shooting).
    n_steps : int
        RK4 steps per period; each segment takes ``ceil(n_steps / S)``.
    dfdx : callable, optional
        Jacobian ``∂f/∂x``; enables the variational ("semi-analytical") route.
    jac : {"variational", "fd"}, optional
        Default ``"variational"`` when ``dfdx`` is given, else ``"fd"`` (central differences of
        the flow, all columns batched).
    theta0, make_p : array_like and callable, optional
        Free parameters and the map ``θ -> p``. Their sensitivities are taken by central
        differences of the flow. Needs ``len(conditions) == len(theta0)`` for a square system
        (more conditions give a least-squares problem).
    conditions : sequence of MeanCondition / FixedCondition
    scale : array_like, shape (n,), optional
        Typical size of each state component; residuals and the tolerance are measured in it.
    theta_scale : array_like, optional
        Typical size of each free parameter (only for step sizes).
    tol : float
        Convergence when ``max |E| < tol`` (``E`` scaled).
    max_iter : int
        Maximum number of accepted LM steps.
    lam0, nu : float
        Initial damping and its adaptation factor.
    t0 : float
        Time of the first node.
    eps, theta_eps : optional
        Finite-difference steps for the state (``jac="fd"``) and the free parameters.
    batched_theta : bool
        Declare that ``make_p`` accepts ``θ`` of shape ``(..., k)`` and that ``f`` broadcasts the
        resulting parameters against the batch. With ``jac="fd"`` the state and parameter
        columns are then integrated together in one batched call (the free parameters ride
        along as constant extra states) instead of two extra integrations per parameter.
    callback : callable, optional
        ``callback(iteration, points, theta, max_abs_residual)`` after each accepted step.
    linear_solver : {"auto", "dense", "sparse"}
        How the Jacobian is held and the Levenberg–Marquardt step solved (both come from the
        one assembly of its blocks, so they hold the same entries). ``"dense"``: an array, and
        least squares on the stacked ``[J; √λ D]``, O((S n)³) per step; ``"sparse"``: a CSR
        matrix (S diagonal blocks ``Φ_k``, S identity blocks on the cyclic super-diagonal,
        plus the condition rows and parameter columns) and the step solved from the sparse
        augmented system, O(S) per step (``n_segments = 1000`` in well under a second per
        iteration on a 2-state field). ``"auto"`` (default): dense up to
        :data:`DENSE_MAX_UNKNOWNS` unknowns ``S·n + k``, sparse above; the two steps agree to
        round-off.

    Returns
    -------
    ShootingResult
        Never raises on non-convergence: check ``success`` and ``message``.
    """
    T = check_period(T)
    S = check_steps(n_segments, "n_segments")
    n_steps = check_steps(n_steps)
    max_iter = check_steps(max_iter, "max_iter")
    jac = _check_solver_options(tol, lam0, nu, jac, dfdx, linear_solver)
    k, conditions = _check_unknowns(theta0, make_p, conditions)
    n = check_state(x_guess, "x_guess").shape[-1]
    _check_shapes(conditions, n, S, scale)
    sparse = linear_solver == "sparse" or (linear_solver == "auto" and S * n + k > DENSE_MAX_UNKNOWNS)
    problem = ShootingProblem(
        f, T, n, n_segments=S, n_steps=n_steps, t0=t0, p=p, dfdx=dfdx, jac=jac, theta0=theta0,
        make_p=make_p, conditions=conditions, scale=scale, theta_scale=theta_scale, eps=eps,
        theta_eps=theta_eps, batched_theta=batched_theta, sparse=sparse,
    )
    points, fill_message = problem.initial_points(x_guess)
    if fill_message is not None:
        return fill_failure(problem, points, fill_message)
    report = None
    if callback is not None:
        def report(nit, it, max_abs):
            callback(nit, it.points, it.theta if problem.free else None, max_abs)
    outcome = levenberg_marquardt(problem, Iterate(points, problem.theta0.copy()), tol=tol,
                                  max_iter=max_iter, lam0=lam0, nu=nu, callback=report)
    return shooting_result(problem, outcome)
