"""Integral action (LQI) about a trim cycle: averaged and Floquet variants with the integrator on
the cycle map, and the steady trim offset they remove.

Mass, inertia and wing-root randomisation move the trim: with the nominal trim inputs the
randomised flier settles at a constant deviation (the feedback must hold the missing lift or
moment), often beyond the success radius. An LQI design augments the sampled-data model with
discrete integrators of chosen outputs ``y = C δx``, updated at the design's decisions,

    ``ξ_{j+1} = ξ_j + h C δx_j``,   ``h = T/D``,

and designs LQR on the augmented state ``(δx, ξ)``: ``δu_j = −K_j (δx_j, ξ_j)``. A constant
offset is then rejected in ``y`` (at the decision phases): the integrators stop only where
``C δx = 0``.

* **Floquet LQI**: the integrators on the cycle map ``δx_{j+1} = Φ_j δx_j + Γ_j δu_j`` of the
  full periodic model (:meth:`flapenv.envs.control.ControlModel.interval_maps`), periodic
  Riccati gains.
* **Averaged LQI**: the integrators on the zero-order-hold averaged model at the averaged LQR's
  hold (:data:`controllers.designs.averaged.AVERAGED_DLQR_SETTINGS`), one gain (``control.dlqr``).

Outputs integrated (:data:`INTEGRATED_OUTPUTS`, justified there): hawkmoth heave ``z`` and
pitch ``θ`` (averaged variant: ``z`` only); bird forward velocity ``u`` and pitch ``θ``. Policies:
:class:`controllers.policies.LQIPolicy`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
from scipy.linalg import block_diag

from flapenv.envs.control import as_control_model

from .averaged import AVERAGED_DLQR_SETTINGS
from .linear import integrator_maps, periodic_dlqr, task_weights, zoh_discretize

__all__ = ["INTEGRATED_OUTPUTS", "INTEGRATOR_TAU_WINGBEATS", "LQIDesign", "output_matrix", "integrator_weights", "floquet_lqi",
           "averaged_lqi", "lqi_design"]

#: outputs integrated per env and design (state names); the integrator weights follow from a
#: time constant (:data:`INTEGRATOR_TAU_WINGBEATS`: an integrated deviation of one state scale
#: held that long costs what the deviation costs, :func:`integrator_weights`).
#:
#: * hawkmoth, Floquet ``(z, θ)``: the two inputs can hold two outputs at zero on the cycle map.
#:   ``z`` is the hover position — the heave mode is neutral, so the missing lift of a heavier
#:   animal appears as a steady ``z`` offset (1.2 success radii at ±10 % mass under the LQR)
#:   that the position gain must hold; ``θ`` carries the largest weight among the other body
#:   states and its mean shifts with the pitch inertia. The flap states are driven, not regulated.
#: * hawkmoth, averaged ``(z,)``: in the averaged model the sine harmonic U2 is a time shift of
#:   the drive (the averaged trim is a one-parameter family in U2), so a constant U2 has no
#:   steady effect: ``[[A, B], [C, 0]]`` loses rank with a θ integrator and the design keeps an
#:   uncontrollable integrator at multiplier exactly 1. U1 (the lift) is the one steady lever.
#: * bird ``(u, θ)``: forward speed and attitude. A heavier bird needs more angle of attack, so
#:   ``u``, ``w``, ``θ`` cannot all return to trim with two inputs; of the three pairs ``(u, θ)``
#:   gives the smallest steady offsets at ±10 % mass/inertia and ±5 mm root offset and the
#:   fastest integrator modes (``(w, θ)`` leaves the mass offset at 1 success radius, ``(u, w)``
#:   a slow mode at 0.98 per wingbeat); :func:`controllers.benchmark.evaluate.steady_state_deviation`
#:   measures them.
INTEGRATED_OUTPUTS = {
    "hawkmoth": {"floquet": ("z", "theta"), "averaged": ("z",)},
    "bird": {"floquet": ("u", "theta"), "averaged": ("u", "theta")},
}
#: integrator time constants [wingbeats]: 4 (well inside the 40-wingbeat episode), 8 for the
#: averaged hawkmoth design, whose one-wingbeat hold makes the loop slower — at 4 its gust
#: success drops to 89 % (100 % at 8; randomised 67 % vs 64 %).
INTEGRATOR_TAU_WINGBEATS = {"hawkmoth": {"floquet": 4.0, "averaged": 8.0}, "bird": {"floquet": 4.0, "averaged": 4.0}}


@dataclass
class LQIDesign:
    """An LQI design: gains on ``(δx, ξ)`` per decision and what the design predicts.

    ``K`` (D, n_u, n + n_i) with ``δu_j = −K_j [δx_j; ξ_j]``; integrators
    ``ξ_{j+1} = ξ_j + h C δx_j``.
    """

    name: str
    K: np.ndarray
    C: np.ndarray  # (n_i, n)
    h: float  # decision interval of the design [s]
    predicted_multipliers: np.ndarray  # of the augmented closed-loop wingbeat map
    Q: np.ndarray  # augmented state weight (n + n_i)
    R: np.ndarray
    outputs: tuple = ()
    notes: dict = field(default_factory=dict)

    @property
    def D(self) -> int:
        return self.K.shape[0]

    @property
    def n_state(self) -> int:
        return self.C.shape[1]

    @property
    def Kx(self) -> np.ndarray:
        return self.K[:, :, :self.n_state]

    @property
    def Ki(self) -> np.ndarray:
        return self.K[:, :, self.n_state:]


def output_matrix(model, outputs) -> np.ndarray:
    """``C`` selecting the named states (``model.state_names``; a ControlModel or a task)."""
    names = list(model.state_names)
    C = np.zeros((len(outputs), len(names)))
    for i, o in enumerate(outputs):
        if o not in names:
            raise ValueError(f"unknown output {o!r}; the states are {tuple(names)}")
        C[i, names.index(o)] = 1.0
    return C


def integrator_weights(model, C, tau):
    """``Q_i = diag(w_y / (s_y τ)²)``: an integrated output deviation of one state scale ``s_y``
    held for ``τ`` seconds costs what the deviation itself costs (reward weight ``w_y``)."""
    C = np.atleast_2d(C)
    s = np.abs(C) @ model.state_scale
    w = np.abs(C) @ model.reward_weights
    return np.diag(w / (s * float(tau)) ** 2)


def floquet_lqi(maps, Q, R, C, Qi, name="Floquet LQI", outputs=()) -> LQIDesign:
    """LQI on the cycle map: periodic Riccati on ``(Φ_j, Γ_j)`` augmented with
    ``ξ_{j+1} = ξ_j + h C δx_j`` (``h = T/D``). Prediction: ``eig(Π_j (Φ_a,j − Γ_a,j K_j))``."""
    C = np.atleast_2d(np.asarray(C, float))
    h = maps.period / maps.D
    Pa, Ga = integrator_maps(maps.Phi, maps.Gamma, C, h)
    Qa = block_diag(Q, Qi)
    K, P = periodic_dlqr(Pa, Ga, Qa, R)
    M = np.eye(Pa.shape[1])
    for A, B, Kj in zip(Pa, Ga, K):
        M = (A - B @ Kj) @ M
    pred = np.linalg.eigvals(M)
    return LQIDesign(name, K, C, h, pred[np.argsort(-np.abs(pred))], Qa, np.asarray(R), tuple(outputs),
                     {"P": P, "D": maps.D})


def averaged_lqi(A, B, Q, R, C, Qi, D, period, name="averaged LQI", outputs=()) -> LQIDesign:
    """LQI on the averaged model sampled with a zero-order hold over ``h = T/D``, integrators
    ``ξ_{k+1} = ξ_k + h C δx_k`` at the same ``D`` updates per wingbeat; one gain
    (``control.dlqr``) applied at each. Prediction per wingbeat: ``eig(A_a − B_a K)^D``."""
    C = np.atleast_2d(np.asarray(C, float))
    h = float(period) / D
    Ad, Bd = zoh_discretize(A, B, h)
    Pa, Ga = integrator_maps(Ad, Bd, C, h)
    Qa = block_diag(Q, Qi)
    K, S, E = control.dlqr(Pa[0], Ga[0], Qa, R)
    K, E = np.asarray(K), np.asarray(E)
    pred = E ** D
    return LQIDesign(name, np.broadcast_to(K, (D,) + K.shape).copy(), C, h, pred[np.argsort(-np.abs(pred))], Qa,
                     np.asarray(R), tuple(outputs), {"S": np.asarray(S), "hold": D})


def lqi_design(control_model, kind="floquet", *, D=None, outputs=None, tau_wingbeats=None, r_scale=None, maps=None,
               model=None):
    """The LQI design of ``control_model`` (a ControlModel, or a task): ``kind="floquet"`` (cycle
    map at ``D`` decisions per wingbeat, default the model's, reward-matched ``Q``, ``R``) or
    ``"averaged"`` (averaged model at the averaged LQR's hold and input weights,
    :data:`AVERAGED_DLQR_SETTINGS`). ``outputs`` and ``tau_wingbeats`` default to
    :data:`INTEGRATED_OUTPUTS` and :data:`INTEGRATOR_TAU_WINGBEATS`; ``r_scale`` multiplies the
    input weights; ``maps`` / ``model`` the cycle maps / averaged model to use."""
    task = as_control_model(control_model)
    flier = task.flier_name
    if kind not in ("floquet", "averaged"):
        raise ValueError(f"kind must be 'floquet' or 'averaged', got {kind!r}")
    outputs = INTEGRATED_OUTPUTS[flier][kind] if outputs is None else tuple(outputs)
    tau_b = INTEGRATOR_TAU_WINGBEATS[flier][kind] if tau_wingbeats is None else float(tau_wingbeats)
    C = output_matrix(task, outputs)
    Q, R = task_weights(task)
    T = task.trim.period
    Qi = integrator_weights(task, C, tau_b * T)
    if kind == "floquet":
        if maps is None:
            maps = task.interval_maps(decisions=D)
        if r_scale is not None:
            R = R * np.diag(np.broadcast_to(r_scale, (task.n_action,)))
        return floquet_lqi(maps, Q, R, C, Qi, outputs=outputs)
    st = AVERAGED_DLQR_SETTINGS[flier]
    hold = st.hold if D is None else int(D)
    R = R * np.diag(np.broadcast_to(st.r_scale if r_scale is None else r_scale, (task.n_action,)))
    am = task.averaged_model() if model is None else model
    return averaged_lqi(am.A, am.B, Q, R, C, Qi, hold, T, outputs=outputs)
