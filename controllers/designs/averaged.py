"""Averaged linear models of the two fliers at trim, in the environments' input coordinates.

* Hawkmoth: the **variation-of-constants** average (exact pullback average, spec §8.3) of
  ``ẋ = Z(x) + Y(x) τ(t)`` with ``τ = U1 cos ωt + U2 sin ωt``; inputs ``(U1, U2)`` [N·m]
  (gauge ``U2 = 0``, the env's gauge).
* Bird: the **phase average** ``f̄(x, u) = (1/T) ∫ f(t, x, u) dt`` of the full vector field at a
  constant state (direct averaging: the bird's forcing is kinematic, not an additive input),
  inputs ``(A_sx [rad], r_sh_z [m])``, trimmed with the env's trim inputs.

Neutral modes. The hawkmoth's heave position ``z`` is ignorable (a zero eigenvalue, the
structural Floquet multiplier 1). It is stabilisable — controllable, in fact — because ``z``
integrates the heave velocity ``w``, which the torque amplitude drives through the lift; so the
LQR stabilises the hover *position*, not only the velocities. The bird has no neutral mode in
its 4-state model (the position is not a state).

The models are computed by :meth:`flapenv.envs.control.ControlModel.averaged_model`; this module
designs the sampled-data averaged LQR on them (:func:`averaged_design`). How well the averages
predict the real flier as the gain rises is measured by :mod:`controllers.benchmark.gain_sweep`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flapenv.envs.control import AveragedModel, as_control_model

from .linear import averaged_dlqr, task_weights, zoh_discretize

__all__ = ["AveragedModel", "hawkmoth_averaged", "bird_averaged", "AveragedSetting", "AVERAGED_DLQR_SETTINGS",
           "averaged_model", "averaged_design", "input_prediction_error"]


# ---------------------------------------------------------------------------------------------
# The sampled-data averaged LQR: discrete design on the zero-order-hold averaged model
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AveragedSetting:
    """How the averaged LQR is designed for one flier.

    Attributes
    ----------
    hold : int
        Input updates per wingbeat ``D`` (the input is held ``T/D``; updates at the phases
        ``j/D``, so ``D`` must divide the env's decisions per wingbeat).
    r_scale : tuple of float
        Multiplier of each input's weight in ``R = diag(1/a_max²)`` (reward-matched ``Q``).
    why : str
    """

    hold: int
    r_scale: tuple
    why: str = ""


#: the shipped settings (measured in the gain sweep, :func:`controllers.benchmark.gain_sweep.averaged_gain_sweep`)
AVERAGED_DLQR_SETTINGS = {
    # VOC averaging describes the stroboscopic map: the pullback coordinates coincide with the
    # physical state at t = kT (∫τ over a wingbeat vanishes), and an input held a whole beat
    # from phase 0 is what the averaged B means. Held half a beat, the U2 (sine) column of the
    # true interval map flips sign between the half-beats (its averaged effect is their mean),
    # so any hold < 1 beat destabilises the real flier. U2 weighs 10x U1: U2's averaged effect
    # is the one that needs the long hold, and the sweep breaks down first as U2's weight drops.
    "hawkmoth": AveragedSetting(1, (10.0, 100.0), "hold 1 wingbeat from phase 0 (stroboscopic); R x (10, 100)"),
    # phase averaging at the env's 2 decisions per beat: the amplitude input A_sx acts very
    # differently in the down- and upstroke (its averaged column is the mean of two different
    # half-beat effects) while the shoulder position r_sh_z is predicted well: A_sx weighs 10x
    "bird": AveragedSetting(2, (100.0, 10.0), "hold 1/2 wingbeat (the env's rate); R x (100, 10)"),
}


def averaged_model(model) -> AveragedModel:
    """The averaged linear model of ``model``'s flier (a ControlModel, or a task)."""
    return as_control_model(model).averaged_model()


def hawkmoth_averaged(model) -> AveragedModel:
    """The hawkmoth's averaged model (:func:`averaged_model`)."""
    return averaged_model(model)


def bird_averaged(model) -> AveragedModel:
    """The bird's averaged model (:func:`averaged_model`)."""
    return averaged_model(model)


def averaged_design(control_model, *, hold=None, r_scale=None, model=None, name="averaged LQR"):
    """The averaged LQR of ``control_model`` (a ControlModel, or a task) designed **from the
    averaged model only**: discrete LQR on the averaged linear model sampled with a zero-order
    hold of ``T/hold`` (:func:`controllers.designs.linear.averaged_dlqr`), reward-matched ``Q``,
    ``R = diag(r_scale/a²)``; ``model`` an averaged model to use instead of the control model's.

    Defaults from :data:`AVERAGED_DLQR_SETTINGS`. Returns a
    :class:`~controllers.designs.linear.LinearDesign` with ``K`` of shape ``(hold, n_u, n)``
    (use with :class:`controllers.policies.LinearPolicy`, which holds the action between the
    updates) and the predicted closed-loop multipliers per wingbeat ``eig(A_d − B_d K)^hold``.
    """
    task = as_control_model(control_model)
    st = AVERAGED_DLQR_SETTINGS[task.flier_name]
    hold = st.hold if hold is None else int(hold)
    r = np.broadcast_to(np.asarray(st.r_scale if r_scale is None else r_scale, float), (task.n_action,))
    am = task.averaged_model() if model is None else model
    Q, R = task_weights(task)
    des = averaged_dlqr(am.A, am.B, Q, R * np.diag(r), hold, task.trim.period, name=name)
    des.notes.update(r_scale=tuple(float(v) for v in r), model=am.method)
    return des


def input_prediction_error(control_model, hold, model=None, maps=None):
    """How well averaging predicts each input when held ``T/hold`` from the phases ``j/hold``.

    Returns ``(hold, n_u)`` relative errors ``‖W (Γ_j[:, i] − B_d[:, i])‖ / ‖W Γ_j[:, i]‖`` of
    the averaged zero-order-hold input matrix ``B_d`` against the true interval maps ``Γ_j`` of
    the periodic model (``W = diag(√w / s)``, the reward's norm). A diagnostic for choosing the
    hold and the input weights — the design itself never sees ``Γ_j``.
    """
    task = as_control_model(control_model)
    am = task.averaged_model() if model is None else model
    maps = task.interval_maps(decisions=hold) if maps is None else maps
    _, Bd = zoh_discretize(am.A, am.B, task.trim.period / hold)
    W = (np.sqrt(task.reward_weights) / task.state_scale)[:, None]
    G = maps.Gamma * W[None]
    return np.linalg.norm(G - (Bd * W)[None], axis=1) / np.linalg.norm(G, axis=1)


