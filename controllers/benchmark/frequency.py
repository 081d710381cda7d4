"""The controllers across flapping frequency (hawkmoth envs, ``frequency_factor``).

* :func:`frequency_scenario` — the evaluator's ``frequency`` scenario: each classical controller
  re-designed on the env's :class:`~flapenv.envs.control.ControlModel` at each factor (its trim
  cycle, interval maps and averaged model are those of that frequency), a trained agent run as
  it is (trained at 1×: a test of generalisation), over seeded episodes at :data:`FACTORS`.
* :func:`averaged_lqr_across_frequency` — the shipped averaged LQR's predicted vs measured
  closed-loop spectral radius per factor, from :mod:`controllers.designs` (what
  :func:`flapenv.studies.frequency.closed_loop_point` redoes with scipy below the controllers
  layer; a test keeps the two equal).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from flapenv.envs.control import ControlModel

from ..designs.averaged import averaged_design
from ..designs.linear import closed_loop_monodromy
from .episodes import evaluate_controller

__all__ = ["FACTORS", "frequency_scenario", "averaged_lqr_across_frequency", "applies"]

#: the factors of the evaluator's frequency scenario (below, at 3x and at 10x the paper's 26.3 Hz;
#: 1x is the nominal scenario)
FACTORS = (0.5, 3.0, 10.0)


def applies(task_spec) -> bool:
    """Whether a task's flier has the ``frequency_factor`` argument."""
    return any(a.name == "frequency_factor" for a in task_spec.flier_spec.arguments)


def _model(env_id, factor):
    env = gym.make(env_id, frequency_factor=float(factor)).unwrapped
    try:
        return ControlModel.from_env(env)
    finally:
        env.close()


def frequency_scenario(env_id, episodes, seed, *, controller=None, policy=None, factors=FACTORS, num_threads=1):
    """Seeded episodes of one controller at each factor.

    ``controller``: a :class:`controllers.registry` entry (re-designed per factor); else
    ``policy`` is run unchanged. Returns ``{factor: evaluate_controller result}``.
    """
    out = {}
    for f in factors:
        kw = {"frequency_factor": float(f)}
        pol = controller.build(_model(env_id, f)) if controller is not None else policy
        out[float(f)] = evaluate_controller(pol, env_id, episodes, seed=seed, env_kwargs=kw, num_threads=num_threads)
    return out


def averaged_lqr_across_frequency(factors, env_id="flapenv/HawkmothHover-v0", hold=1):
    """Predicted (design) vs measured (full model) closed-loop spectral radius of the averaged
    LQR at each factor: list of dicts ``factor``, ``predicted``, ``measured``, ``K``."""
    rows = []
    for f in factors:
        model = _model(env_id, f)
        des = averaged_design(model, hold=hold)
        mu, _, _ = closed_loop_monodromy(model, des.K, saturate=False)
        rows.append(dict(factor=float(f), predicted=float(np.max(np.abs(des.predicted_multipliers))),
                         measured=float(np.max(np.abs(mu))), K=des.K[0]))
    return rows
