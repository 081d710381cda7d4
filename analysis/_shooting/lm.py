"""Levenberg–Marquardt with Marquardt's diagonal scaling and adaptive damping.

The iteration of Ducci et al. (2021), eq. 18 / Algorithm 1: a step is accepted only if it
lowers the residual norm, otherwise the damping ``λ`` grows by ``nu`` and the step is recomputed
with the same Jacobian; after an accepted step ``λ`` shrinks by ``nu``.

Why not :func:`scipy.optimize.least_squares`: its ``"lm"`` method (MINPACK) takes no sparse
Jacobian, and ``"trf"``/``"dogbox"`` are trust-region methods with a different step and a
different acceptance test, so the iterates (and the orbits every caller has stored) would
change. It also evaluates ``fun`` and ``jac`` separately, where one batched integration here
gives the residual and the Jacobian together, and it stops on ``ftol``/``xtol``/``gtol``, not on
the scaled ``max |E| < tol`` the shooting is specified with.
"""

from __future__ import annotations

import math
from typing import Callable, List, NamedTuple, Optional

import numpy as np
import scipy.sparse as sps
from scipy.sparse.linalg import splu

#: Rejected steps (each multiplying λ by ``nu``) before the solver gives up on an iteration.
MAX_REJECTIONS = 30


def step_dense(J, R, lam, dscale):
    """Damped Gauss–Newton step ``min |J dz + R|² + λ |D dz|²`` by dense least squares."""
    A = np.vstack([J, math.sqrt(lam) * np.diag(dscale)])
    b = np.concatenate([-R, np.zeros(J.shape[1])])
    return np.linalg.lstsq(A, b, rcond=None)[0]


def step_sparse(J, R, lam, dscale):
    """The same step from the sparse augmented (KKT) system

    ``[[I, −J], [Jᵀ, λ D²]] [r; dz] = [R; 0]``  (``r = J dz + R``, ``Jᵀ r + λ D² dz = 0``),

    factorised by SuperLU. It keeps the conditioning of ``J`` (the normal equations would square
    it) and the block-bidiagonal (cyclic) sparsity of the multiple-shooting Jacobian, so a step
    costs O(S) instead of the O(S³) of the dense QR.
    """
    M, K = J.shape
    A = sps.bmat([[sps.identity(M, format="csc"), -J], [J.T, sps.diags(lam * dscale**2)]], format="csc")
    rhs = np.concatenate([R, np.zeros(K)])
    try:
        sol = splu(A).solve(rhs)
    except RuntimeError:  # exactly singular (λ = 0 with a rank-deficient J)
        return np.full(K, np.nan)
    return sol[M:]


def marquardt_scale(J):
    """Marquardt's scaling ``D = sqrt(diag(JᵀJ))``, floored so that no column has scale 0."""
    djj = np.asarray(J.multiply(J).sum(axis=0)).ravel() if sps.issparse(J) else np.diag(J.T @ J)
    return np.sqrt(np.maximum(djj, 1e-30 * max(1.0, np.max(djj))))


class Outcome(NamedTuple):
    """What :func:`levenberg_marquardt` ends with.

    ``status`` 0 converged, 1 iteration limit, 2 no step reduces the residual, 3 non-finite at
    the initial guess; ``evaluation`` is the last accepted one (residual, flow, Jacobian).
    """

    status: int
    message: str
    iterate: object
    evaluation: object
    nit: int
    njev: int
    residual_history: List[float]
    lam_history: List[float]


def levenberg_marquardt(problem, iterate, *, tol: float, max_iter: int, lam0: float, nu: float,
                        callback: Optional[Callable] = None) -> Outcome:
    """Solve ``E(z) = 0`` (least squares) for a problem with ``evaluate`` and ``advance``.

    Parameters
    ----------
    problem
        ``problem.evaluate(iterate) -> Evaluation`` (``residual``, ``jacobian`` dense or
        sparse, ``is_finite()``) and ``problem.advance(iterate, dz) -> iterate``.
    iterate
        Starting point.
    tol : float
        Convergence when ``max |E| < tol``.
    max_iter : int
        Maximum number of accepted steps.
    lam0, nu : float
        Initial damping and its adaptation factor (> 1).
    callback : callable, optional
        ``callback(nit, iterate, max_abs_residual)`` after each accepted step.

    Returns
    -------
    Outcome
        Never raises on non-convergence.
    """
    lam = float(lam0)
    status, message = 1, f"iteration limit ({max_iter}) reached"
    ev = problem.evaluate(iterate)
    if not ev.is_finite():
        status, message = 3, "non-finite residual or Jacobian at the initial guess"
    hist = [float(np.max(np.abs(ev.residual)))]
    lams = []
    nit, njev = 0, 1
    while status != 3:
        if hist[-1] < tol:
            status, message = 0, f"converged: max|E| = {hist[-1]:.3e} < tol = {tol:.1e}"
            break
        if nit >= max_iter:
            break
        J, R = ev.jacobian, ev.residual
        step = step_sparse if sps.issparse(J) else step_dense
        dscale = marquardt_scale(J)
        norm0 = np.linalg.norm(R)
        accepted = False
        for _ in range(MAX_REJECTIONS):
            dz = step(J, R, lam, dscale)
            trial = problem.advance(iterate, dz)
            try:
                ok = bool(np.all(np.isfinite(dz)))
                if ok:
                    njev += 1
                    ev_trial = problem.evaluate(trial)
                    ok = ev_trial.is_finite()
            except (FloatingPointError, ValueError, np.linalg.LinAlgError):
                ok = False
            if ok and np.linalg.norm(ev_trial.residual) < norm0:
                lams.append(lam)
                lam = lam / nu
                accepted = True
                break
            lam = max(lam * nu, 1e-12)
        if not accepted:
            status, message = 2, f"no Levenberg–Marquardt step reduces the residual (λ = {lam:.1e})"
            break
        iterate, ev = trial, ev_trial
        nit += 1
        hist.append(float(np.max(np.abs(ev.residual))))
        if callback is not None:
            callback(nit, iterate, hist[-1])
    return Outcome(status, message, iterate, ev, nit, njev, hist, lams)
