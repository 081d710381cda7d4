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
    ``mean_final_deviation`` is NaN when every episode terminated (``null`` in the JSON files).

    A policy with a ``check_compatible(observation_space, action_space, env_id)`` method (e.g.
    :class:`controllers.ppo.SB3Policy`) is checked against the environment first: a model
    trained on another environment is refused with a ValueError naming the mismatch.
    """
    env_kwargs = dict(env_kwargs or {})
    spec = gym.spec(env_id)
    steps = int(max_episode_steps or spec.max_episode_steps)
    venv = gym.make_vec(env_id, num_envs=n_episodes, vectorization_mode="vector_entry_point",
                        max_episode_steps=steps + 1, **env_kwargs)
    check = getattr(policy, "check_compatible", None)
    if check is not None:
        try:
            check(venv.single_observation_space, venv.single_action_space, env_id)
        except ValueError:
            venv.close()
            raise
    core = venv.unwrapped.core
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
        if "final_info" in info:  # same-step autoreset: a finished member's info is the new episode's
            done = info["_final_info"]
            dev = np.where(done[:, None], info["final_info"]["deviation"], dev)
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


# ---------------------------------------------------------------------------------------------
# the comparison command
# ---------------------------------------------------------------------------------------------
ALIASES = {"hawkmoth": flapenv.HAWKMOTH_ID, "bird": flapenv.BIRD_ID}

#: disturbance scenarios: (env kwargs per env alias)
SCENARIOS = {
    "nominal": {"hawkmoth": {}, "bird": {}},
    "gust": {
        # 1 − cos vertical gusts, onset at a random time early in the episode: hawkmoth 0.5 m/s
        # over 4 wingbeats (about half its hover induced velocity, sqrt(mg / 2ρπR²) ≈ 0.9 m/s);
        # bird 2 m/s over 2 wingbeats (about 10 % of its 19 m/s airspeed)
        "hawkmoth": {"gust": {"amplitude": 0.5, "duration": 0.152, "start_range": (0.0, 0.4)}},
        "bird": {"gust": {"amplitude": 2.0, "duration": 0.5, "start_range": (0.0, 2.5)}},
    },
    "randomized": {
        "hawkmoth": {"randomize": {"mass": 0.1, "inertia": 0.1}},
        "bird": {"randomize": {"mass": 0.1, "inertia": 0.1, "root_offset": 0.005}},
    },
}


def lqr_weights(task):
    """LQR weights matching the env's reward: ``Q = diag(w/s²)``, ``R = diag(1/a_max²)``."""
    Q = np.diag(task.reward_weights / task.state_scale ** 2)
    R = np.diag(1.0 / task.action_scale ** 2)
    return Q, R


#: Averaged-LQR settings per env: (input updates per wingbeat, R multiplier). The averaged model
#: holds only for inputs that vary slowly against the wingbeat and for low gain: the hawkmoth's
#: averaged B is dominated by the U2 (phase-like) column, whose averaged effect needs the input
#: held over at least half a wingbeat; at the env's 4 updates per beat, or at R × 1, the design
#: destabilises the real flier (see the gain sweep). The bird works at the env's settings.
AVERAGED_LQR_SETTINGS = {"hawkmoth": (2, 1000.0), "bird": (2, 1.0)}


def classical_designs(alias, task, D, r_scale=None):
    """Averaged LQR and Floquet-LQR for one env, with predicted and measured multipliers.

    ``r_scale`` multiplies the averaged design's R (default: :data:`AVERAGED_LQR_SETTINGS`).
    """
    from .averaged import bird_averaged, hawkmoth_averaged
    from .linear import averaged_lqr, closed_loop_monodromy, floquet_lqr, interval_maps

    Q, R = lqr_weights(task)
    D_avg, r_default = AVERAGED_LQR_SETTINGS[alias]
    r_scale = r_default if r_scale is None else r_scale
    am = hawkmoth_averaged(task) if alias == "hawkmoth" else bird_averaged(task)
    maps = interval_maps(task, D)
    out = {"averaged_model": am, "maps": maps, "designs": {}}
    for des in (averaged_lqr(am.A, am.B, Q, R * r_scale, D_avg, task.trim.period), floquet_lqr(maps, Q, R)):
        mu, _, resid = closed_loop_monodromy(task, des.K, saturate=False)
        out["designs"][des.name] = (des, mu, resid)
    return out


def _ppo_policy(alias, ppo_dir):
    """The PPO policy saved by ``train.py`` in ``<ppo_dir>/<alias>/`` (None when there is no
    ``model.zip``). Refuses (FileNotFoundError / ValueError) a model without its
    ``vecnormalize.pkl``, statistics of another model, or a model of another environment."""
    from pathlib import Path

    from .ppo import SB3Policy

    d = Path(ppo_dir) / alias
    if not (d / "model.zip").exists():
        return None
    return SB3Policy.from_run(d, env_id=ALIASES[alias])


def main(argv=None):
    import argparse
    import json
    from pathlib import Path

    from flapenv.reproduce.common import jsonable

    from .policies import LinearPolicy, ZeroPolicy

    ap = argparse.ArgumentParser(prog="python -m controllers.evaluate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", nargs="+", default=["hawkmoth", "bird"], choices=list(ALIASES))
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=20_000)
    ap.add_argument("--ppo-dir", type=Path, default=Path("runs"), help="where train.py saved runs/<env>/model.zip")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--figures", type=Path, default=None)
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=list(SCENARIOS))
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    ppo_policies = {}
    for alias in args.env:  # before the (slow) designs: refuse a bad run directory at once
        try:
            ppo_policies[alias] = _ppo_policy(alias, args.ppo_dir)
        except (FileNotFoundError, ValueError) as exc:
            ap.error(f"PPO for {alias}: {exc}")
        if ppo_policies[alias] is None:
            print(f"(no PPO for {alias}: {args.ppo_dir / alias / 'model.zip'} not found; run train.py first)")

    results, multipliers, lines = {}, {}, []
    for alias in args.env:
        env_id = ALIASES[alias]
        env = gym.make(env_id).unwrapped
        task, D = env.task, env.core.cfg.decisions_per_wingbeat
        cd = classical_designs(alias, task, D)
        am = cd["averaged_model"]
        T = task.trim.period
        pols = {"open loop": ZeroPolicy(task.n_action)}
        mult = {"open_loop": {"floquet": task.trim.multipliers, "floquet_exponents": task.trim.exponents,
                              "averaged_eigenvalues": am.eigenvalues,
                              "averaged_predicted_multipliers": np.exp(am.eigenvalues * T)}}
        for name, (des, mu, resid) in cd["designs"].items():
            pols[name] = LinearPolicy.from_design(des, task)
            mult[name] = {"predicted": des.predicted_multipliers, "measured": mu,
                          "predicted_spectral_radius": float(np.max(np.abs(des.predicted_multipliers))),
                          "measured_spectral_radius": float(np.max(np.abs(mu))), "fixed_point_residual": resid}
        ppo = ppo_policies[alias]
        if ppo is not None:
            pols["PPO"] = ppo
        # where averaging mispredicts: higher gain (smaller R)
        sweep = []
        from .linear import averaged_lqr, closed_loop_monodromy

        Q, R = lqr_weights(task)
        D_avg = AVERAGED_LQR_SETTINGS[alias][0]
        for r_scale in (1e4, 1e3, 1e2, 1e1, 1.0, 1e-1):
            des = averaged_lqr(am.A, am.B, Q, R * r_scale, D_avg, T)
            mu, _, _ = closed_loop_monodromy(task, des.K, saturate=False)
            sweep.append({"R_scale": r_scale, "predicted_spectral_radius": float(np.max(np.abs(des.predicted_multipliers))),
                          "measured_spectral_radius": float(np.max(np.abs(mu))),
                          "predicted": des.predicted_multipliers, "measured": mu})
        mult["averaged_LQR_gain_sweep"] = sweep
        multipliers[env_id] = mult
        res_env = {}
        for pname, pol in pols.items():
            key = pname.replace(" ", "_")
            res_env[key] = {}
            for sc in args.scenarios:
                r = evaluate_policy(pol, env_id, args.episodes, seed=args.seed, env_kwargs=SCENARIOS[sc][alias],
                                    record=1 if sc == "nominal" else 0)
                traj = r.pop("trajectories", None)
                if sc == "nominal":
                    res_env[key].update({k: v for k, v in r.items() if k != "dt"})
                    res_env[key]["_trajectory"] = traj
                else:
                    res_env[key][sc] = {k: r[k] for k in ("success_rate", "mean_time_in_envelope_s", "mean_cost", "mean_effort")}
                lines.append((env_id, pname, sc, r))
        results[env_id] = res_env
        if args.figures:
            _figures(args.figures, alias, task, mult, res_env)

    print("| env | controller | scenario | success | time in envelope [s] | mean cost | mean effort |")
    print("|---|---|---|---|---|---|---|")
    for env_id, pname, sc, r in lines:
        print(f"| {env_id} | {pname} | {sc} | {r['success_rate']:.0%} | {r['mean_time_in_envelope_s']:.2f} / "
              f"{r['episode_s']:.2f} | {r['mean_cost']:.2f} | {r['mean_effort']:.4f} |")
    print("\nClosed-loop Floquet multipliers (spectral radius): predicted by the design vs measured on the full model")
    print("| env | controller | predicted | measured |")
    print("|---|---|---|---|")
    for env_id, mult in multipliers.items():
        ol = mult["open_loop"]
        print(f"| {env_id} | open loop (averaged vs Floquet) | {np.max(np.abs(ol['averaged_predicted_multipliers'])):.4f} | "
              f"{np.max(np.abs(ol['floquet'])):.4f} |")
        for name in ("averaged LQR", "Floquet LQR"):
            m = mult[name]
            print(f"| {env_id} | {name} | {m['predicted_spectral_radius']:.4f} | {m['measured_spectral_radius']:.4f} |")
        for s in mult["averaged_LQR_gain_sweep"]:
            print(f"| {env_id} | averaged LQR, R × {s['R_scale']:g} | {s['predicted_spectral_radius']:.4f} | "
                  f"{s['measured_spectral_radius']:.4f} |")
    if args.json:
        clean = {e: {c: {k: v for k, v in d.items() if not k.startswith("_")} for c, d in r.items()} for e, r in results.items()}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(jsonable({"results": clean, "multipliers": multipliers,
                                                  "episodes": args.episodes, "seed": args.seed}), indent=1))
        print(f"\nwrote {args.json}")
    return 0


def _figures(out, alias, task, mult, res_env):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(11, 5))
    th = np.linspace(0, 2 * np.pi, 200)
    for a in ax:
        a.plot(np.cos(th), np.sin(th), "k-", lw=0.8)
        a.set_aspect("equal")
        a.axhline(0, color="0.85", lw=0.5)
        a.axvline(0, color="0.85", lw=0.5)
        a.set_xlabel("Re μ")
        a.set_ylabel("Im μ")
    ol = mult["open_loop"]
    ax[0].plot(ol["floquet"].real, ol["floquet"].imag, "ko", label="Floquet (full model)")
    ax[0].plot(ol["averaged_predicted_multipliers"].real, ol["averaged_predicted_multipliers"].imag, "rx", ms=9,
               label="exp(λ_avg T) (averaged)")
    ax[0].set_title(f"{alias}: open loop")
    for name, mk in (("averaged LQR", "s"), ("Floquet LQR", "^")):
        m = mult[name]
        ax[1].plot(m["predicted"].real, m["predicted"].imag, mk, mfc="none", ms=9, label=f"{name}: predicted")
        ax[1].plot(m["measured"].real, m["measured"].imag, mk, ms=5, label=f"{name}: measured")
    ax[1].set_title(f"{alias}: closed loop")
    for a in ax:
        a.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(out / f"{alias}_multipliers.png", dpi=120)
    plt.close(fig)

    fig, axs = plt.subplots(task.n_state, 1, figsize=(8, 1.8 * task.n_state), sharex=True)
    for name, r in res_env.items():
        tr = r.get("_trajectory")
        if tr is None:
            continue
        t = np.arange(tr.shape[0]) * r["episode_s"] / tr.shape[0]
        for i, a in enumerate(axs):
            a.plot(t, tr[:, 0, i], label=name.replace("_", " "))
    for i, a in enumerate(axs):
        a.axhline(0, color="k", lw=0.8)
        a.set_ylabel(f"δ{task.state_names[i]}")
    axs[0].legend(fontsize=8, ncol=4)
    axs[0].set_title(f"{alias}: deviation from the trim cycle (one seeded episode)")
    axs[-1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out / f"{alias}_trajectories.png", dpi=120)
    plt.close(fig)

    sw = mult["averaged_LQR_gain_sweep"]
    fig, a = plt.subplots(figsize=(5, 3.5))
    rs = [s["R_scale"] for s in sw]
    a.semilogx(rs, [s["predicted_spectral_radius"] for s in sw], "o-", label="predicted exp(λ(A−BK)T)")
    a.semilogx(rs, [s["measured_spectral_radius"] for s in sw], "s-", label="measured (full model)")
    a.axhline(1, color="k", lw=0.8)
    a.invert_xaxis()
    a.set_xlabel("R scale (→ higher gain)")
    a.set_ylabel("closed-loop spectral radius")
    a.set_title(f"{alias}: averaged LQR")
    a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / f"{alias}_gain_sweep.png", dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    import sys

    sys.exit(main())
