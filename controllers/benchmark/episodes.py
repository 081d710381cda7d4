"""Seeded batched episodes of a policy and their statistics: success, time in the envelope,
cost, effort, constraint violations, each with a 95 % interval (:func:`evaluate_controller`),
pooled over training runs (:func:`pool_runs`), and the steady offset of fliers with changed
parameters (:func:`steady_state_deviation`)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from scipy.stats import binomtest
from scipy.stats import t as student_t

import flapenv  # noqa: F401  (registers the ids)
from flapenv.envs.control import ControlModel

__all__ = ["PolicyError", "policy_actions", "evaluate_controller", "wilson_interval", "t_interval", "pool_runs", "POOLED", "CONSTRAINT_KEYS",
           "steady_state_deviation"]


class PolicyError(ValueError):
    """A policy that failed while acting: its ``predict`` raised, or returned actions that are
    not finite or not of the action shape. The message names the policy and what it returned."""


def _show(v, most=60):
    text = repr(v)
    return text if len(text) <= most else text[:most] + "..."


def policy_actions(policy, obs, n_action, *, name=None):
    """The actions of ``policy.predict(obs, deterministic=True)`` for a batch of ``n =
    len(obs)`` observations, as a float64 ``(n, n_action)`` array, checked: ``predict`` must
    return ``(actions, state)`` with finite actions of shape ``(n, n_action)`` (or
    ``(n_action,)`` when ``n`` is 1). Raises :class:`PolicyError` naming the policy (``name``,
    else its ``name`` attribute or class) and what it returned; an exception ``predict``
    raises becomes one too."""
    who = name or getattr(policy, "name", None) or type(policy).__name__
    n = len(obs)
    try:
        out = policy.predict(obs, deterministic=True)
    except Exception as exc:  # the policy's own code: report it as the policy's failure
        raise PolicyError(f"{who}: predict() raised {type(exc).__name__}: {exc}") from exc
    if not (isinstance(out, tuple) and len(out) == 2):
        raise PolicyError(f"{who}: predict() must return (actions, state), got {type(out).__name__} {_show(out)}")
    try:
        a = np.asarray(out[0], dtype=np.float64)
    except (TypeError, ValueError):
        raise PolicyError(f"{who}: predict() returned actions that are not numbers: {_show(out[0])}") from None
    if a.shape != (n, n_action) and not (n == 1 and a.shape == (n_action,)):
        raise PolicyError(f"{who}: predict() returned actions of shape {a.shape} for {n} observation(s); expected "
                          f"({n}, {n_action}): one action of {n_action} components per observation")
    bad = ~np.isfinite(a)
    if bad.any():
        raise PolicyError(f"{who}: predict() returned non-finite actions ({int(bad.sum())} of {a.size} components "
                          f"NaN or inf, e.g. {a[bad].flat[0]!r}); actions must be finite numbers in [-1, 1]")
    return a.reshape(n, n_action)


def wilson_interval(successes, n, confidence=0.95):
    """Wilson score interval ``(lo, hi)`` for a binomial proportion (NaNs for ``n = 0``)."""
    if n <= 0:
        return (float("nan"), float("nan"))
    ci = binomtest(int(successes), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def t_interval(values, confidence=0.95):
    """Student's t interval ``(lo, hi)`` for the mean of the finite ``values`` (NaNs for fewer
    than 2; the mean itself, twice, when they are all equal)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return (float("nan"), float("nan"))
    m, se = float(np.mean(v)), float(np.std(v, ddof=1) / math.sqrt(v.size))
    if se == 0.0:
        return (m, m)
    lo, hi = student_t.interval(confidence, v.size - 1, loc=m, scale=se)
    return (float(lo), float(hi))


def evaluate_controller(policy, env_id, n_episodes=100, seed=0, *, env_kwargs=None, near=0.5,
                        max_episode_steps=None, record=0, name=None, num_threads=1):
    """Run ``n_episodes`` seeded episodes (one batched vector env, member ``i`` seeded
    ``seed + i``) of ``policy`` (any object with ``predict(obs, deterministic=True)``
    returning ``(actions, state)`` for a batch of observations) and summarise them.

    Returns a dict with ``success_rate``, ``mean_time_in_envelope_s``, ``mean_cost`` (mean over
    episodes of the summed quadratic deviation cost ``Σ_k Σ_i w_i (δx_i/s_i)²`` per decision),
    ``mean_effort`` (mean of ``a²`` over decisions and action components), ``terminated_rate``,
    ``violation_rate`` (share of decisions at which a constraint — the envelope of a state or
    the bound of an action — was violated, ``info["constraint_violation"]``), the worst
    constraint margin per episode (``mean_worst_margin``, ``min_worst_margin``; negative =
    violated),
    95 % intervals ``success_rate_ci95`` (Wilson), ``mean_cost_ci95`` and
    ``mean_time_in_envelope_ci95`` (t), and, when ``record > 0``, the first ``record`` deviation
    trajectories. ``mean_final_deviation`` is NaN when every episode terminated (``null`` in the
    JSON files). (Not SB3's ``evaluate_policy``, which returns the mean and std of the return.)

    A policy with a ``check_compatible(observation_space, action_space, env_id)`` method (e.g.
    :class:`controllers.agents.policy.SB3Policy`) is checked against the environment first: a model
    trained on another environment is refused with a ValueError naming the mismatch. A policy
    whose ``predict`` raises or returns non-finite or wrongly shaped actions ends the
    evaluation with a :class:`PolicyError` naming it (``name``) and what it returned
    (:func:`policy_actions`).

    The deviation cost and the decision interval are those of the env's
    :class:`~flapenv.envs.control.ControlModel`. ``num_threads``: the vector env's (the
    physics split over threads; the results do not depend on it).
    """
    env_kwargs = dict(env_kwargs or {})
    spec = gym.spec(env_id)
    steps = int(max_episode_steps or spec.max_episode_steps)
    venv = gym.make_vec(env_id, num_envs=n_episodes, vectorization_mode="vector_entry_point",
                        max_episode_steps=steps + 1, num_threads=num_threads, **env_kwargs)
    check = getattr(policy, "check_compatible", None)
    if check is not None:
        try:
            check(venv.single_observation_space, venv.single_action_space, env_id)
        except ValueError:
            venv.close()
            raise
    model = ControlModel.from_env(venv.unwrapped)
    weights, scale, dt = model.reward_weights, model.state_scale, model.decision_interval
    obs, _ = venv.reset(seed=seed)
    alive = np.ones(n_episodes, bool)
    t_in = np.zeros(n_episodes)
    cost = np.zeros(n_episodes)
    effort = np.zeros(n_episodes)
    count = np.zeros(n_episodes)
    violations = np.zeros(n_episodes)
    worst = np.full(n_episodes, np.inf)
    traj = []
    final_dev = np.zeros((n_episodes, model.n_state))
    own = None  # success against each member's own cycle at its last step (envs that report it)
    try:
        for k in range(steps):
            act = policy_actions(policy, obs, model.n_action, name=name)
            obs, rew, term, trunc, info = venv.step(act)
            dev = info["deviation"]
            if "final_info" in info:  # same-step autoreset: a finished member's info is the new episode's
                done = info["_final_info"]
                dev = np.where(done[:, None], info["final_info"]["deviation"], dev)
            margin = info["constraint_margin"]  # stepped keys belong to the step just taken
            worst = np.where(alive, np.minimum(worst, margin.min(axis=-1)), worst)
            violations += np.where(alive, info["constraint_violation"], 0.0)
            q = np.sum(weights * (dev / scale) ** 2, axis=-1)
            a = np.clip(act, -1, 1)
            cost += np.where(alive, q, 0.0)
            effort += np.where(alive, np.mean(a * a, axis=-1), 0.0)
            count += alive
            t_in += np.where(alive & ~term, dt, 0.0)
            if record:
                traj.append(np.where(alive[:record, None], dev[:record], np.nan))
            final_dev = np.where(alive[:, None], dev, final_dev)
            if "is_success_own_cycle" in info:
                so = info["is_success_own_cycle"]
                if "final_info" in info:
                    so = np.where(info["_final_info"], info["final_info"]["is_success_own_cycle"], so)
                own = np.where(alive, so, False if own is None else own)
            alive &= ~term
    finally:
        venv.close()
    dist = np.sqrt(np.sum(weights * (final_dev / scale) ** 2, axis=-1))
    success = alive & (dist <= near)
    out = {
        "success_rate": float(np.mean(success)),
        "success_rate_ci95": wilson_interval(int(np.sum(success)), n_episodes),
        "terminated_rate": float(np.mean(~alive)),
        "mean_time_in_envelope_s": float(np.mean(t_in)),
        "mean_time_in_envelope_ci95": t_interval(t_in),
        "mean_cost": float(np.mean(cost)),
        "mean_cost_ci95": t_interval(cost),
        "mean_effort": float(np.sum(effort) / max(np.sum(count), 1)),
        # constraints (envelope per state, action bounds per input): share of decisions with a
        # violated one, and the worst margin of each episode (mean and minimum over episodes)
        "violation_rate": float(np.sum(violations) / max(np.sum(count), 1)),
        "mean_worst_margin": float(np.mean(worst)),
        "min_worst_margin": float(np.min(worst)),
        "mean_final_deviation": float(np.mean(dist[alive])) if alive.any() else float("nan"),
        "episodes": int(n_episodes),
        "episode_s": float(steps * dt),
    }
    if own is not None:  # the env's success radius, at the episode's last step
        own = alive & own
        out["success_rate_own_cycle"] = float(np.mean(own))
        out["success_rate_own_cycle_ci95"] = wilson_interval(int(np.sum(own)), n_episodes)
    if record:
        out["trajectories"] = np.array(traj)  # (steps, record, n)
        out["dt"] = dt
    return out


#: the metrics pooled over training runs by :func:`pool_runs`, with the key of their interval
POOLED = {"success_rate": "success_rate_ci95", "mean_time_in_envelope_s": "mean_time_in_envelope_ci95",
          "mean_cost": "mean_cost_ci95", "mean_effort": "mean_effort_ci95", "terminated_rate": "terminated_rate_ci95"}


#: success against each randomised animal's own trim cycle (``info["is_success_own_cycle"]``)
OWN_KEYS = ("success_rate_own_cycle", "success_rate_own_cycle_ci95")
#: constraint metrics kept per scenario (the JSON and the summary table)
CONSTRAINT_KEYS = ("violation_rate", "mean_worst_margin", "min_worst_margin")


def pool_runs(results):
    """Pool the :func:`evaluate_controller` results of several training runs (seeds) of one
    agent: each metric's mean over the runs with a t interval over the runs (``<metric>_ci95``;
    the success rate's interval clipped to [0, 1]), the constraint metrics (mean violation rate and
    worst margin over the runs, the smallest minimum margin), and ``runs`` = their number."""
    if len(results) == 1:
        return dict(results[0], runs=1)
    out = {"runs": len(results), "episodes": results[0]["episodes"], "episode_s": results[0]["episode_s"]}
    for k, ci in POOLED.items():
        v = [r[k] for r in results]
        out[k] = float(np.mean(v))
        lo, hi = t_interval(v)
        if k.endswith("rate"):
            lo, hi = max(0.0, lo), min(1.0, hi)
        out[ci] = (lo, hi)
    fd = [r["mean_final_deviation"] for r in results if np.isfinite(r["mean_final_deviation"])]
    out["mean_final_deviation"] = float(np.mean(fd)) if fd else float("nan")
    # constraints (when every run has them): the violation rate and mean worst margin averaged
    # over the runs, the minimum margin the worst of them
    for k, agg in (("violation_rate", np.mean), ("mean_worst_margin", np.mean), ("min_worst_margin", np.min)):
        if all(k in r for r in results):
            out[k] = float(agg([r[k] for r in results]))
    return out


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
    ms, ins = np.broadcast_arrays(np.atleast_1d(np.asarray(mass_scale, float)),
                                  np.atleast_1d(np.asarray(inertia_scale, float)))
    probe = gym.make(env_id).unwrapped
    model = ControlModel.from_env(probe)
    D, nu = model.decisions_per_wingbeat, model.n_action
    probe.close()
    off = np.zeros((1, nu)) if input_offset is None else np.atleast_2d(np.asarray(input_offset, float))
    n_cases = max(ms.size, off.shape[0])
    ms, ins = np.broadcast_to(ms, (n_cases,)).copy(), np.broadcast_to(ins, (n_cases,)).copy()
    off = np.broadcast_to(off, (n_cases, nu)).copy()
    steps = int(n_wingbeats * D)
    venv = gym.make_vec(env_id, num_envs=n_cases, vectorization_mode="vector_entry_point",
                        max_episode_steps=steps + 1, perturbation=0.0)
    # the body parameters set where the env's randomize option sets them (no public setter)
    core = venv.unwrapped.core
    obs, _ = venv.reset(seed=0, options={"phase": 0.0})
    core.mass_scale[:], core.inertia_scale[:], core.u_offset[:] = ms, ins, off
    if hasattr(policy, "reset"):
        policy.reset()
    alive = np.ones(n_cases, bool)
    acc = np.zeros((n_cases, D, model.n_state))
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
    wdist = lambda d: np.sqrt(np.sum(model.reward_weights * (d / model.state_scale) ** 2, axis=-1))  # noqa: E731
    return {"deviation": np.where(alive[:, None], mean, np.nan),
            "phase_deviation": np.where(alive[:, None, None], per_phase, np.nan),
            "distance": np.where(alive, wdist(mean), np.inf),
            "phase_distance": np.where(alive, wdist(per_phase).max(axis=1), np.inf),
            "terminated": ~alive, "mass_scale": ms, "inertia_scale": ins, "input_offset": off}
