"""Evaluate policies on the flier environments.

``python -m controllers.evaluate`` compares open loop, averaged LQR, Floquet-LQR and PPO on both
environments — success rate, mean time in the envelope, mean cost, control effort, robustness to
gusts and parameter randomisation — and the closed-loop Floquet multipliers each classical design
predicts versus those measured on the full periodic model. It writes a Markdown table, ``--json``
and plots.

Success: the flier stays inside the envelope for the whole episode and ends near the trim cycle:
the reward's weighted deviation ``sqrt(Σ wᵢ (δxᵢ/sᵢ)²) ≤ near`` at the last decision (default
0.5, the size of the default initial perturbation).
"""

from __future__ import annotations

import numpy as np
import gymnasium as gym

import flapenv

__all__ = ["evaluate_policy", "EpisodeStats"]


def evaluate_policy(policy, env_id, n_episodes=100, seed=0, *, env_kwargs=None, near=0.5,
                    max_episode_steps=None, record=0):
    """Run ``n_episodes`` seeded episodes (one batched vector env, member ``i`` seeded
    ``seed + i``) of ``policy`` and summarise them.

    Returns a dict with ``success_rate``, ``mean_time_in_envelope_s``, ``mean_cost`` (mean over
    episodes of the summed quadratic deviation cost ``Σ_k Σ_i w_i (δx_i/s_i)²`` per decision),
    ``mean_effort`` (mean of ``a²`` over decisions and action components), ``terminated_rate``,
    and, when ``record > 0``, the first ``record`` deviation trajectories.
    """
    env_kwargs = dict(env_kwargs or {})
    spec = gym.spec(env_id)
    steps = int(max_episode_steps or spec.max_episode_steps)
    venv = gym.make_vec(env_id, num_envs=n_episodes, vectorization_mode="vector_entry_point",
                        max_episode_steps=steps + 1, **env_kwargs)
    core = venv.unwrapped.core if hasattr(venv, "unwrapped") else venv.core
    obs, _ = venv.reset(seed=seed)
    alive = np.ones(n_episodes, bool)
    t_in = np.zeros(n_episodes)
    cost = np.zeros(n_episodes)
    effort = np.zeros(n_episodes)
    count = np.zeros(n_episodes)
    traj = []
    final_dev = np.zeros((n_episodes, core.task.n_state))
    for k in range(steps):
        act, _ = policy.predict(obs, deterministic=True)
        act = np.asarray(act, dtype=np.float64).reshape(n_episodes, -1)
        obs, rew, term, trunc, info = venv.step(act)
        dev = info["deviation"]
        q = np.sum(core.weights * (dev / core.scale) ** 2, axis=-1)
        a = np.clip(act, -1, 1)
        cost += np.where(alive, q, 0.0)
        effort += np.where(alive, np.mean(a * a, axis=-1), 0.0)
        count += alive
        t_in += np.where(alive & ~term, core.dt, 0.0)
        if record:
            traj.append(np.where(alive[:record, None], dev[:record], np.nan))
        final_dev = np.where(alive[:, None], dev, final_dev)
        alive &= ~term
    venv.close()
    dist = np.sqrt(np.sum(core.weights * (final_dev / core.scale) ** 2, axis=-1))
    success = alive & (dist <= near)
    out = {
        "success_rate": float(np.mean(success)),
        "terminated_rate": float(np.mean(~alive)),
        "mean_time_in_envelope_s": float(np.mean(t_in)),
        "mean_cost": float(np.mean(cost)),
        "mean_effort": float(np.sum(effort) / max(np.sum(count), 1)),
        "mean_final_deviation": float(np.mean(dist[alive])) if alive.any() else float("nan"),
        "episodes": int(n_episodes),
        "episode_s": float(steps * core.dt),
    }
    if record:
        out["trajectories"] = np.array(traj)  # (steps, record, n)
        out["dt"] = core.dt
    return out
