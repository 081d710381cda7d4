"""Averaged linear models of the two fliers at trim, in the environments' input coordinates.

* Hawkmoth: the **variation-of-constants** average (exact pullback average, spec §8.3) of
  ``ẋ = Z(x) + Y(x) τ(t)`` with ``τ = U1 cos ωt + U2 sin ωt``; inputs ``(U1, U2)`` [N·m]
  (:func:`flapenv.analyses.hawkmoth.averaged_analysis`, gauge ``U2 = 0``, the env's gauge).
* Bird: the **phase average** ``f̄(x, u) = (1/T) ∫ f(t, x, u) dt`` of the full vector field at a
  constant state (direct averaging: the bird's forcing is kinematic, not an additive input),
  inputs ``(A_sx [rad], r_sh_z [m])``, trimmed with the env's trim inputs.

Neutral modes. The hawkmoth's heave position ``z`` is ignorable (a zero eigenvalue, the
structural Floquet multiplier 1). It is stabilisable — controllable, in fact — because ``z``
integrates the heave velocity ``w``, which the torque amplitude drives through the lift; so the
LQR stabilises the hover *position*, not only the velocities. The bird has no neutral mode in
its 4-state model (the position is not a state).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis import direct_average, linearize, trim

__all__ = ["AveragedModel", "hawkmoth_averaged", "bird_averaged"]


@dataclass
class AveragedModel:
    """``δẋ̄ = A δx̄ + B δu`` at the averaged trim ``x̄`` with inputs ``u`` (env units)."""

    A: np.ndarray
    B: np.ndarray
    x_bar: np.ndarray
    u_trim: np.ndarray
    eigenvalues: np.ndarray
    method: str
    success: bool
    message: str


def hawkmoth_averaged(task) -> AveragedModel:
    from flapenv.analyses.hawkmoth import averaged_analysis

    a = averaged_analysis(task.params, method="exact", gauge="U2=0")
    return AveragedModel(a.A, a.B, a.x, np.array([a.U1, a.U2]), a.eigenvalues,
                         "VOC (exact pullback average)", a.success, a.message)


def bird_averaged(task, n_samples: int = 160) -> AveragedModel:
    """Phase-averaged bird dynamics; ``n_samples`` equal phases (the env's RK4 grid)."""
    T = task.trim.period
    t0 = task.trim.t[0]
    u0 = np.asarray(task.u_trim, float)

    def fbar(x, u):
        x = np.asarray(x, float)
        u = np.broadcast_to(np.asarray(u, float), x.shape[:-1] + (2,))
        f = lambda t, xx, uu: task.rhs(t, xx, uu)
        ts = t0 + T * np.arange(n_samples) / n_samples
        X = np.broadcast_to(x, (n_samples,) + x.shape)
        U = np.broadcast_to(u, (n_samples,) + u.shape)
        tt = ts.reshape((-1,) + (1,) * (x.ndim - 1))
        return np.mean(f(np.broadcast_to(tt, X.shape[:-1]), X, U), axis=0)

    xg = task.trim.x[:-1].mean(axis=0)
    sol = trim(fbar, xg, u0, free_states=[0, 1, 2, 3], free_inputs=[], x_scale=[1.0, 1.0, 1.0, 0.1])
    A, B = linearize(fbar, sol.x, u0, eps=np.array([1e-5, 1e-5, 1e-5, 1e-6, 1e-4, 1e-6]))
    ev = np.linalg.eigvals(A)
    return AveragedModel(A, B, np.asarray(sol.x), u0, ev[np.argsort(-ev.real)], "direct phase average",
                         bool(sol.success), str(sol.message))
