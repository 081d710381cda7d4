"""The averaged LQR's gain sweep: predicted (averaged model) vs measured (full periodic model)
closed-loop spectral radius as the gain rises, per input hold, and optionally the success rate
of each stable design over seeded episodes. Where averaging breaks down is what this shows."""

from __future__ import annotations

import numpy as np

from flapenv.registry import TASKS
from flapenv.registry import task as task_spec
from flapenv.envs.control import as_control_model

from ..designs.averaged import AVERAGED_DLQR_SETTINGS, averaged_design
from ..designs.linear import closed_loop_monodromy
from ..policies import LinearPolicy
from .episodes import evaluate_controller

__all__ = ["averaged_gain_sweep", "plot_gain_sweep", "DEFAULT_HOLDS"]

#: the holds swept per flier (input updates per wingbeat)
DEFAULT_HOLDS = {"hawkmoth": (1, 2, 4), "bird": (1, 2)}


def averaged_gain_sweep(control_model, *, holds=None, scales=(1e2, 1e1, 1.0, 1e-1, 1e-2, 1e-3), r_ratio=None,
                        model=None, episodes=0, seed=20_000, env_kwargs=None, env_id=None):
    """Predicted vs measured closed-loop spectral radius of the averaged LQR as the gain rises.

    For each hold ``D`` in ``holds`` (default: 1, 2, 4 for the hawkmoth; 1, 2 for the bird) and
    each multiplier ``sc`` in ``scales`` of the shipped input weights (``R_scale = sc``,
    ``r_scale = sc ×`` the shipped ``r_scale``, or ``sc × r_ratio``; smaller → higher gain),
    designs :func:`~controllers.designs.averaged.averaged_design` on ``control_model`` (a
    ControlModel, or a task; ``model`` an averaged model to use instead of its own) and measures
    its multipliers on the full periodic model
    (:func:`~controllers.designs.linear.closed_loop_monodromy`, no saturation). With
    ``episodes > 0`` also the success rate over that many seeded episodes of ``env_id`` (default
    the model's task, else its flier's first task; ``env_kwargs``, e.g. a gust scenario).

    Returns a list of dicts (one per row): ``hold``, ``R_scale``, ``r_scale`` (per input),
    ``predicted`` / ``measured`` spectral radius, ``rel_error`` = measured/predicted − 1,
    ``stable`` (measured < 1), ``success_rate`` (NaN without episodes), the multipliers.
    """
    task = as_control_model(control_model)
    flier = task.flier_name
    st = AVERAGED_DLQR_SETTINGS[flier]
    holds = DEFAULT_HOLDS[flier] if holds is None else holds
    ratio = np.asarray(st.r_scale if r_ratio is None else r_ratio, float)
    am = task.averaged_model() if model is None else model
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
                row["success_rate"] = evaluate_controller(LinearPolicy.from_design(des, task), _env_of(task, env_id),
                                                          episodes, seed=seed, env_kwargs=env_kwargs)["success_rate"]
            elif episodes:
                row["success_rate"] = 0.0  # unstable closed loop: not run
            rows.append(row)
    return rows


def _env_of(model, env_id):
    if env_id is not None:
        return env_id
    if model.task_alias is not None:
        return task_spec(model.task_alias).id
    return next(s.id for s in TASKS.values() if s.flier == model.flier_name)


def plot_gain_sweep(rows, *, title=None, ax=None):
    """Predicted (open markers) vs measured (filled) spectral radius against the R multiplier
    (rows of :func:`averaged_gain_sweep`), one colour per hold, the shipped setting dotted;
    returns the matplotlib figure."""
    import matplotlib.pyplot as plt  # optional, heavy: only for the figure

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
