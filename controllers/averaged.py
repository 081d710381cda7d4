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

from analysis import linearize, trim

__all__ = ["AveragedModel", "hawkmoth_averaged", "bird_averaged", "AveragedSetting", "AVERAGED_DLQR_SETTINGS",
           "alias_of", "averaged_model", "averaged_design", "input_prediction_error", "averaged_gain_sweep",
           "plot_gain_sweep"]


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


#: the shipped settings (measured in the gain sweep, :func:`averaged_gain_sweep`)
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


def alias_of(task) -> str:
    """``"hawkmoth"`` or ``"bird"`` for a task (by its ``name``)."""
    names = {"HawkmothHover": "hawkmoth", "BirdFlight": "bird",  # and the tasks beyond regulation
             "HawkmothAltitude": "hawkmoth", "HawkmothGusts": "hawkmoth", "BirdClimb": "bird", "BirdGusts": "bird"}
    try:
        return names[task.name]
    except (AttributeError, KeyError):
        raise ValueError(f"no averaged model for task {getattr(task, 'name', task)!r}; known: {tuple(names)}") from None


def averaged_model(task) -> AveragedModel:
    """The averaged linear model of ``task``'s flier (:func:`hawkmoth_averaged` or :func:`bird_averaged`)."""
    return hawkmoth_averaged(task) if alias_of(task) == "hawkmoth" else bird_averaged(task)


def averaged_design(task, *, hold=None, r_scale=None, model=None, name="averaged LQR"):
    """The averaged LQR of ``task`` designed **from the averaged model only**: discrete LQR on
    the averaged linear model sampled with a zero-order hold of ``T/hold``
    (:func:`controllers.linear.averaged_dlqr`), reward-matched ``Q``, ``R = diag(r_scale/a²)``.

    Defaults from :data:`AVERAGED_DLQR_SETTINGS`. Returns a
    :class:`~controllers.linear.LinearDesign` with ``K`` of shape ``(hold, n_u, n)`` (use with
    :class:`controllers.policies.LinearPolicy`, which holds the action between the updates)
    and the predicted closed-loop multipliers per wingbeat ``eig(A_d − B_d K)^hold``.
    """
    from .linear import averaged_dlqr, task_weights

    st = AVERAGED_DLQR_SETTINGS[alias_of(task)]
    hold = st.hold if hold is None else int(hold)
    r = np.broadcast_to(np.asarray(st.r_scale if r_scale is None else r_scale, float), (task.n_action,))
    am = averaged_model(task) if model is None else model
    Q, R = task_weights(task)
    des = averaged_dlqr(am.A, am.B, Q, R * np.diag(r), hold, task.trim.period, name=name)
    des.notes.update(r_scale=tuple(float(v) for v in r), model=am.method)
    return des


def input_prediction_error(task, hold, model=None, maps=None):
    """How well averaging predicts each input when held ``T/hold`` from the phases ``j/hold``.

    Returns ``(hold, n_u)`` relative errors ``‖W (Γ_j[:, i] − B_d[:, i])‖ / ‖W Γ_j[:, i]‖`` of
    the averaged zero-order-hold input matrix ``B_d`` against the true interval maps ``Γ_j`` of
    the periodic model (``W = diag(√w / s)``, the reward's norm). A diagnostic for choosing the
    hold and the input weights — the design itself never sees ``Γ_j``.
    """
    from .linear import interval_maps, zoh_discretize

    am = averaged_model(task) if model is None else model
    maps = interval_maps(task, hold) if maps is None else maps
    _, Bd = zoh_discretize(am.A, am.B, task.trim.period / hold)
    W = (np.sqrt(task.reward_weights) / task.state_scale)[:, None]
    G = maps.Gamma * W[None]
    return np.linalg.norm(G - (Bd * W)[None], axis=1) / np.linalg.norm(G, axis=1)


def averaged_gain_sweep(task, *, holds=None, scales=(1e2, 1e1, 1.0, 1e-1, 1e-2, 1e-3), r_ratio=None,
                        model=None, episodes=0, seed=20_000, env_kwargs=None):
    """Predicted vs measured closed-loop spectral radius of the averaged LQR as the gain rises.

    For each hold ``D`` in ``holds`` (default: 1, 2, 4 for the hawkmoth; 1, 2 for the bird) and
    each multiplier ``sc`` in ``scales`` of the shipped input weights (``R_scale = sc``,
    ``r_scale = sc ×`` the shipped ``r_scale``, or ``sc × r_ratio``; smaller → higher gain), designs :func:`averaged_design` and measures its
    multipliers on the full periodic model (:func:`controllers.linear.closed_loop_monodromy`,
    no saturation). With ``episodes > 0`` also the success rate over that many seeded episodes
    of the env (``env_kwargs``, e.g. a gust scenario).

    Returns a list of dicts (one per row): ``hold``, ``R_scale``, ``r_scale`` (per input),
    ``predicted`` / ``measured`` spectral radius, ``rel_error`` = measured/predicted − 1,
    ``stable`` (measured < 1), ``success_rate`` (NaN without episodes), the multipliers.
    """
    from .linear import closed_loop_monodromy

    alias = alias_of(task)
    st = AVERAGED_DLQR_SETTINGS[alias]
    holds = ((1, 2, 4) if alias == "hawkmoth" else (1, 2)) if holds is None else holds
    ratio = np.asarray(st.r_scale if r_ratio is None else r_ratio, float)
    am = averaged_model(task) if model is None else model
    rows = []
    for D in holds:
        for sc in scales:
            r = ratio * sc
            des = averaged_design(task, hold=D, r_scale=r, model=am)
            mu, _, _ = closed_loop_monodromy(task, des.K, saturate=False)
            pr, me = float(np.max(np.abs(des.predicted_multipliers))), float(np.max(np.abs(mu)))
            row = {"hold": int(D), "R_scale": float(sc), "r_scale": tuple(float(v) for v in r),
                   "predicted": pr, "measured": me, "rel_error": me / pr - 1.0, "stable": me < 1.0,
                   "success_rate": float("nan"), "predicted_multipliers": des.predicted_multipliers,
                   "measured_multipliers": mu}
            if episodes and me < 1.0:
                from .policies import LinearPolicy

                import flapenv

                env_id = flapenv.HAWKMOTH_ID if alias == "hawkmoth" else flapenv.BIRD_ID
                row["success_rate"] = _evaluate(LinearPolicy.from_design(des, task), env_id, episodes, seed,
                                                env_kwargs)["success_rate"]
            elif episodes:
                row["success_rate"] = 0.0  # unstable closed loop: not run
            rows.append(row)
    return rows


def _evaluate(policy, env_id, episodes, seed, env_kwargs=None):
    from . import evaluate as ev

    fn = getattr(ev, "evaluate_controller", None) or getattr(ev, "evaluate_policy")
    return fn(policy, env_id, episodes, seed=seed, env_kwargs=env_kwargs)


def plot_gain_sweep(rows, *, title=None, ax=None):
    """Predicted (open markers) vs measured (filled) spectral radius against the R multiplier
    (rows of :func:`averaged_gain_sweep`), one colour per hold, the shipped setting dotted;
    returns the matplotlib figure."""
    import matplotlib.pyplot as plt

    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(5.5, 4))
    else:
        fig = ax.figure
    for c, D in enumerate(sorted({r["hold"] for r in rows})):
        rr = [r for r in rows if r["hold"] == D]
        x = [r["R_scale"] for r in rr]
        col = f"C{c}"
        ax.loglog(x, [r["predicted"] for r in rr], "o--", mfc="none", color=col, label=f"hold T/{D}: predicted")
        ax.loglog(x, [r["measured"] for r in rr], "s-", color=col, label=f"hold T/{D}: measured")
    ax.axhline(1, color="k", lw=0.8)
    ax.axvline(1, color="0.6", ls=":", lw=1, label="shipped setting")
    ax.invert_xaxis()
    ax.set_xlabel("R × shipped setting (→ higher gain)")
    ax.set_ylabel("closed-loop spectral radius per wingbeat")
    if title:
        ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
