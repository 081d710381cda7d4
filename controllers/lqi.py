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
  full periodic model (:func:`controllers.linear.interval_maps`), periodic Riccati gains.
* **Averaged LQI**: the integrators on the zero-order-hold averaged model at the averaged LQR's
  hold (:data:`controllers.averaged.AVERAGED_DLQR_SETTINGS`), one gain (``control.dlqr``).

Outputs integrated (:data:`INTEGRATED_OUTPUTS`, justified there): hawkmoth heave ``z`` and
pitch ``θ`` (averaged variant: ``z`` only); bird forward velocity ``u`` and pitch ``θ``. Policies:
:class:`controllers.policies.LQIPolicy`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
from scipy.linalg import block_diag

from .linear import integrator_maps, periodic_dlqr, task_weights, zoh_discretize

__all__ = ["INTEGRATED_OUTPUTS", "INTEGRATOR_TAU_WINGBEATS", "LQIDesign", "output_matrix", "integrator_weights", "floquet_lqi",
           "averaged_lqi", "lqi_design", "steady_state_deviation"]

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
#:   a slow mode at 0.98 per wingbeat); :func:`steady_state_deviation` measures them.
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


def output_matrix(task, outputs) -> np.ndarray:
    """``C`` selecting the named states (``task.state_names``)."""
    names = list(task.state_names)
    C = np.zeros((len(outputs), len(names)))
    for i, o in enumerate(outputs):
        if o not in names:
            raise ValueError(f"unknown output {o!r}; the states are {tuple(names)}")
        C[i, names.index(o)] = 1.0
    return C


def integrator_weights(task, C, tau):
    """``Q_i = diag(w_y / (s_y τ)²)``: an integrated output deviation of one state scale ``s_y``
    held for ``τ`` seconds costs what the deviation itself costs (reward weight ``w_y``)."""
    C = np.atleast_2d(C)
    s = np.abs(C) @ task.state_scale
    w = np.abs(C) @ task.reward_weights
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


def lqi_design(task, kind="floquet", *, D=None, outputs=None, tau_wingbeats=None, r_scale=None, maps=None,
               model=None):
    """The LQI design of ``task``: ``kind="floquet"`` (cycle map at ``D`` decisions per
    wingbeat, default the env's 4 / 2, reward-matched ``Q``, ``R``) or ``"averaged"`` (averaged
    model at the averaged LQR's hold and input weights, :data:`AVERAGED_DLQR_SETTINGS`).
    ``outputs`` and ``tau_wingbeats`` default to :data:`INTEGRATED_OUTPUTS` and
    :data:`INTEGRATOR_TAU_WINGBEATS`; ``r_scale`` multiplies the input weights."""
    from .averaged import AVERAGED_DLQR_SETTINGS, alias_of, averaged_model
    from .linear import interval_maps

    alias = alias_of(task)
    if kind not in ("floquet", "averaged"):
        raise ValueError(f"kind must be 'floquet' or 'averaged', got {kind!r}")
    outputs = INTEGRATED_OUTPUTS[alias][kind] if outputs is None else tuple(outputs)
    tau_b = INTEGRATOR_TAU_WINGBEATS[alias][kind] if tau_wingbeats is None else float(tau_wingbeats)
    C = output_matrix(task, outputs)
    Q, R = task_weights(task)
    T = task.trim.period
    Qi = integrator_weights(task, C, tau_b * T)
    if kind == "floquet":
        if maps is None:
            maps = interval_maps(task, D or {"hawkmoth": 4, "bird": 2}[alias])
        if r_scale is not None:
            R = R * np.diag(np.broadcast_to(r_scale, (task.n_action,)))
        return floquet_lqi(maps, Q, R, C, Qi, outputs=outputs)
    if kind == "averaged":
        st = AVERAGED_DLQR_SETTINGS[alias]
        hold = st.hold if D is None else int(D)
        R = R * np.diag(np.broadcast_to(st.r_scale if r_scale is None else r_scale, (task.n_action,)))
        am = averaged_model(task) if model is None else model
        return averaged_lqi(am.A, am.B, Q, R, C, Qi, hold, T, outputs=outputs)


def steady_state_deviation(policy, env_id, *, mass_scale=1.0, inertia_scale=1.0, input_offset=None,
                           n_wingbeats=40, average_wingbeats=4):
    """Steady deviation from trim of fliers with changed parameters under ``policy``.

    Runs a vector env of ``env_id`` with one member per case (``mass_scale``,
    ``inertia_scale`` and ``input_offset`` (n_cases, n_u) broadcast to a common number of
    cases), each started on the trim cycle (perturbation 0) with its body parameters set
    exactly as the env's ``randomize`` option sets them for an episode, for ``n_wingbeats``;
    returns a dict with

    * ``deviation`` (n_cases, n): the mean deviation δx over the last ``average_wingbeats``
      (at the decisions) — the offset of the mean;
    * ``phase_deviation`` (n_cases, D, n): the deviation at each decision phase of the wingbeat,
      averaged over the last ``average_wingbeats`` — what the success criterion sees at the end
      of an episode (the mean offset plus the change of the cycle's shape within the wingbeat);
    * ``distance`` (n_cases,): the weighted norm ``sqrt(Σ w (δx/s)²)`` of ``deviation``;
      ``phase_distance`` (n_cases,): the largest over the phases of that of ``phase_deviation``;
    * ``terminated`` (n_cases,).
    """
    import gymnasium as gym

    ms, ins = np.broadcast_arrays(np.atleast_1d(np.asarray(mass_scale, float)),
                                  np.atleast_1d(np.asarray(inertia_scale, float)))
    probe = gym.make(env_id).unwrapped
    D = probe.core.cfg.decisions_per_wingbeat
    nu = probe.task.n_action
    probe.close()
    off = np.zeros((1, nu)) if input_offset is None else np.atleast_2d(np.asarray(input_offset, float))
    n_cases = max(ms.size, off.shape[0])
    ms, ins = np.broadcast_to(ms, (n_cases,)).copy(), np.broadcast_to(ins, (n_cases,)).copy()
    off = np.broadcast_to(off, (n_cases, nu)).copy()
    steps = int(n_wingbeats * D)
    venv = gym.make_vec(env_id, num_envs=n_cases, vectorization_mode="vector_entry_point",
                        max_episode_steps=steps + 1, perturbation=0.0)
    core = venv.unwrapped.core
    obs, _ = venv.reset(seed=0, options={"phase": 0.0})
    core.mass_scale[:], core.inertia_scale[:], core.u_offset[:] = ms, ins, off
    if hasattr(policy, "reset"):
        policy.reset()
    alive = np.ones(n_cases, bool)
    acc = np.zeros((n_cases, D, core.task.n_state))
    n_avg = int(average_wingbeats * D)
    for k in range(steps):
        act, _ = policy.predict(obs, deterministic=True)
        obs, _, term, _, info = venv.step(np.asarray(act, float).reshape(n_cases, -1))
        dev = info["deviation"]
        if "final_info" in info:
            dev = np.where(info["_final_info"][:, None], info["final_info"]["deviation"], dev)
        alive &= ~term
        if k >= steps - n_avg:
            acc[:, (k + 1) % D] += dev  # the state after decision k is at phase (k + 1)/D
    venv.close()
    per_phase = acc / (n_avg // D)
    mean = per_phase.mean(axis=1)
    wdist = lambda d: np.sqrt(np.sum(core.weights * (d / core.scale) ** 2, axis=-1))
    return {"deviation": np.where(alive[:, None], mean, np.nan),
            "phase_deviation": np.where(alive[:, None, None], per_phase, np.nan),
            "distance": np.where(alive, wdist(mean), np.inf),
            "phase_distance": np.where(alive, wdist(per_phase).max(axis=1), np.inf),
            "terminated": ~alive, "mass_scale": ms, "inertia_scale": ins, "input_offset": off}
