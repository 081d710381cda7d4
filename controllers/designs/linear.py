"""Linear feedback about a trim cycle: averaged LQR on the zero-order-hold sampled averaged model
(:func:`averaged_dlqr`), Floquet-LQR on the cycle map (:func:`floquet_lqr`), and the closed-loop
Floquet multipliers they predict versus those of the full periodic model (with or without output
integrators, :mod:`controllers.designs.lqi`).

The functions take matrices or a :class:`~flapenv.envs.control.ControlModel` (a task is
accepted too, as the model at its flier's decisions per wingbeat) and return design objects.

Conventions. ``δx`` is the deviation of the state from the trim cycle at the current phase,
``δu`` the deviation of the physical inputs from trim. A controller acts at the environment's
``D`` control decisions per wingbeat and holds its input in between (sample and hold), exactly
as the environments do; the gains live in physical units and the policies convert to and from
the environments' normalised observations and actions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
from scipy.linalg import expm

from flapenv.checks import integer
from flapenv.envs.control import IntervalMaps, as_control_model

__all__ = [
    "IntervalMaps",
    "interval_maps",
    "periodic_dlqr",
    "floquet_lqr",
    "closed_loop_monodromy",
    "LinearDesign",
    "zoh_discretize",
    "averaged_dlqr",
    "integrator_maps",
    "task_weights",
]


def interval_maps(model, D=None, *, eps_x=None, eps_u=None) -> IntervalMaps:
    """The cycle maps of ``model`` (a ControlModel, or a task) over ``D`` control intervals per
    wingbeat (default the model's): :meth:`~flapenv.envs.control.ControlModel.interval_maps`."""
    return as_control_model(model).interval_maps(eps_x, eps_u, decisions=D)


def periodic_dlqr(Phi, Gamma, Q, R, *, tol=1e-12, max_sweeps=10000):
    """Stationary solution of the periodic discrete Riccati equation (period ``D``).

    Minimises ``Σ_k δx_kᵀ Q δx_k + δu_kᵀ R δu_k`` for ``δx_{k+1} = Φ_{k mod D} δx_k +
    Γ_{k mod D} δu_k`` by backward Riccati sweeps over the period until the cost matrices repeat.
    For ``D = 1`` this is ``control.dlqr`` (tested). Returns gains ``K`` (D, n_u, n) with
    ``δu_j = −K_j δx_j`` and the periodic cost matrices ``P`` (D, n, n).
    """
    Phi, Gamma = np.asarray(Phi, float), np.asarray(Gamma, float)
    D, n, _ = Phi.shape
    Q, R = np.asarray(Q, float), np.asarray(R, float)
    P_next = Q.copy()
    K = np.zeros((D, Gamma.shape[2], n))
    Ps = np.zeros((D, n, n))
    for sweep in range(max_sweeps):
        P_start = P_next.copy()
        for j in range(D - 1, -1, -1):
            A, B = Phi[j], Gamma[j]
            S = R + B.T @ P_next @ B
            K[j] = np.linalg.solve(S, B.T @ P_next @ A)
            Pj = Q + A.T @ P_next @ (A - B @ K[j])
            Ps[j] = 0.5 * (Pj + Pj.T)
            P_next = Ps[j]
        if np.max(np.abs(P_next - P_start)) <= tol * max(1.0, np.max(np.abs(P_next))):
            return K, Ps
    raise RuntimeError(f"periodic Riccati iteration did not converge in {max_sweeps} sweeps "
                       "(is the pair stabilisable and (Q, Φ) detectable?)")


def task_weights(model):
    """LQR weights matching the env's reward, in physical units: ``Q = diag(w/s²)``,
    ``R = diag(1/a_max²)`` (``w`` reward weights, ``s`` state scales, ``a_max`` action scales;
    ``model`` a ControlModel or a task)."""
    return np.diag(model.reward_weights / model.state_scale ** 2), np.diag(1.0 / model.action_scale ** 2)


@dataclass
class LinearDesign:
    """A linear feedback design: gains per control interval and what the design predicts."""

    name: str
    K: np.ndarray  # (D, n_u, n): δu = −K_j δx at decision j
    predicted_multipliers: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    notes: dict = field(default_factory=dict)


def floquet_lqr(maps: IntervalMaps, Q, R, name="Floquet LQR") -> LinearDesign:
    """Discrete LQR on the cycle map with periodic gains, one per control interval.

    With one decision per wingbeat this is ``control.dlqr(Φ, Γ, Q, R)`` on
    ``δx_{k+1} = Φ δx_k + Γ δu_k`` (Φ the monodromy, Γ = ∂x(T)/∂u); with ``D`` decisions per
    wingbeat the periodic Riccati equation gives ``D`` gains. Prediction:
    ``eig(Π_j (Φ_j − Γ_j K_j))``.
    """
    if maps.D == 1:
        K, S, E = control.dlqr(maps.Phi[0], maps.Gamma[0], Q, R)
        K = np.asarray(K)[None]
    else:
        K, _ = periodic_dlqr(maps.Phi, maps.Gamma, Q, R)
    M = np.eye(maps.Phi.shape[1])
    for P, G, Kj in zip(maps.Phi, maps.Gamma, K):
        M = (P - G @ Kj) @ M
    pred = np.linalg.eigvals(M)
    pred = pred[np.argsort(-np.abs(pred))]
    return LinearDesign(name, K, pred, np.asarray(Q), np.asarray(R), {"D": maps.D})


def closed_loop_monodromy(model, K, *, saturate=True, eps=None, integrator=None):
    """Closed-loop multipliers on the **full nonlinear periodic model**.

    The sampled-data loop ``δu_j = −K_j δx_j`` (inputs held over each interval, clipped to the
    environment's action range when ``saturate``) maps the state at the start of a wingbeat to
    the state one wingbeat later. The trim cycle is a fixed point of that map (zero feedback on
    it); the map's Jacobian there, by central differences with all columns batched, is the
    closed-loop monodromy. Returns ``(multipliers, monodromy, fixed_point_residual)``.

    ``integrator=(C, h)``: the loop carries integrators ``ξ_{j+1} = ξ_j + h C δx_j`` of the
    outputs ``C δx`` (``C`` (n_i, n), ``h`` the decision interval [s]), ``K`` has shape
    ``(D, n_u, n + n_i)`` acting on ``(δx, ξ)`` (:mod:`controllers.designs.lqi`), and the monodromy is
    that of the augmented state ``(δx, ξ)``. ``model``: a ControlModel (or a task).
    """
    task = as_control_model(model)
    tr = task.trim
    K = np.asarray(K, float)
    D = K.shape[0]
    nodes = tr.n_nodes
    m = nodes // D
    h = tr.period / nodes
    n = task.n_state
    ex = 1e-6 * task.state_scale if eps is None else np.broadcast_to(eps, (n,))
    if integrator is not None:
        C, h_int = np.atleast_2d(np.asarray(integrator[0], float)), float(integrator[1])
        ni = C.shape[0]
        # perturb ξ by what an output deviation of 1e-6 scales held over one decision would give
        exi = 1e-6 * h_int * np.abs(C) @ task.state_scale
    else:
        C, h_int, ni, exi = np.zeros((0, n)), 0.0, 0, np.zeros(0)
    if K.shape[2] != n + ni:
        raise ValueError(f"K must have shape (D, {task.n_action}, {n + ni}), got {K.shape}")
    e = np.concatenate([ex, exi])
    N = n + ni
    Z0 = np.concatenate([tr.x[0], np.zeros(ni)])
    Z = np.concatenate([Z0[None], Z0 + np.diag(e), Z0 - np.diag(e)])
    X, Xi = Z[:, :n].copy(), Z[:, n:].copy()
    for j in range(D):
        k = j * m
        dx = X - tr.x[k]
        du = -np.concatenate([dx, Xi], axis=1) @ K[j].T
        if saturate:
            du = np.clip(du, -task.action_scale, task.action_scale)
        Xi = Xi + h_int * dx @ C.T
        X = task.advance(np.full(X.shape[0], tr.t[k]), X, task.u_trim + du, h, m)
    resid = float(np.max(np.abs((X[0] - tr.x[-1]) / task.state_scale)))
    Zend = np.concatenate([X, Xi], axis=1)
    M = ((Zend[1:N + 1] - Zend[N + 1:]) / (2 * e[:, None])).T
    mu = np.linalg.eigvals(M)
    return mu[np.argsort(-np.abs(mu))], M, resid


def zoh_discretize(A, B, h):
    """Zero-order-hold discretisation of ``ẋ = A x + B u`` over ``h``: ``(A_d, B_d)`` from the
    exponential of the augmented matrix ``[[A, B], [0, 0]] h`` (an input held over the interval,
    as the environments hold their actions)."""
    A, B = np.atleast_2d(np.asarray(A, float)), np.asarray(B, float).reshape(len(A), -1)
    n, nu = B.shape
    M = np.zeros((n + nu, n + nu))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * float(h))
    return E[:n, :n], E[:n, n:]


def averaged_dlqr(A, B, Q, R, D: int, period: float, name="averaged LQR") -> LinearDesign:
    """Discrete LQR on the **sampled-and-held averaged model**: ``(A, B)`` discretised with a
    zero-order hold over ``h = T/D`` (:func:`zoh_discretize`), gain by ``control.dlqr``, applied
    at the ``D`` phases ``j/D`` of the wingbeat (the same gain at each).

    The design knows the hold; it still knows nothing of the periodic model. Prediction: closed-loop multipliers per wingbeat ``eig(A_d − B_d K)^D``.
    """
    D = integer("D", D, lo=1)
    h = float(period) / D
    Ad, Bd = zoh_discretize(A, B, h)
    K, S, E = control.dlqr(Ad, Bd, Q, R)
    K, E = np.asarray(K), np.asarray(E)
    pred = E ** D
    order = np.argsort(-np.abs(pred))
    return LinearDesign(name, np.broadcast_to(K, (D,) + K.shape).copy(), pred[order], np.asarray(Q), np.asarray(R),
                        {"hold": D, "h": h, "A_d": Ad, "B_d": Bd, "S": np.asarray(S),
                         "closed_loop_eigenvalues_per_hold": E[order],
                         # continuous-time equivalents log(μ)/h: left half-plane iff |μ| < 1
                         "closed_loop_eigenvalues": np.log(E[order].astype(complex)) / h,
                         "open_loop_eigenvalues": np.linalg.eigvals(A)})


def integrator_maps(Phi, Gamma, C, h):
    """The cycle map augmented with output integrators ``ξ_{j+1} = ξ_j + h C δx_j``:
    ``(Φ_a, Γ_a)`` of shapes (D, n + n_i, n + n_i) and (D, n + n_i, n_u) for the state
    ``(δx, ξ)`` (the integrator of an LQI design, :mod:`controllers.designs.lqi`)."""
    Phi, Gamma = np.asarray(Phi, float), np.asarray(Gamma, float)
    if Phi.ndim == 2:
        Phi, Gamma = Phi[None], Gamma[None]
    C = np.atleast_2d(np.asarray(C, float))
    D, n, _ = Phi.shape
    ni, nu = C.shape[0], Gamma.shape[2]
    Pa = np.zeros((D, n + ni, n + ni))
    Pa[:, :n, :n] = Phi
    Pa[:, n:, :n] = h * C
    Pa[:, n:, n:] = np.eye(ni)
    Ga = np.zeros((D, n + ni, nu))
    Ga[:, :n] = Gamma
    return Pa, Ga
