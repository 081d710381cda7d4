"""Reproduction of Ducci et al. (2021), the flapping bird: ``python -m flapenv.reproduce bird``.

Experiments 1–3 of the paper (reference limit cycle and its Floquet stability, level flight and
the shoulder-amplitude sweep, the stability-margin sweep), the Jacobian-route comparison of its
App. A, time-step refinement, and the authors' code settings (parity mode) as a validation row.
Figures 10, 11, 12, 14, 15 and 16 with ``--figures DIR``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from flapenv.studies import bird as B

from .common import Row

__all__ = ["run", "AUTHORS_SECONDS"]

#: The authors' code timed on this project's machine: default single shooting
#: (M = 2, 70 steps) and the paper's M = 5 setting; the paper reports ~40 s per LM iteration.
AUTHORS_SECONDS = {"M=2, t_steps=70": 1140.0, "M=5": 4600.0}

SM_VALUES = tuple(np.round(np.linspace(-0.325, -0.175, 13), 6))
SM_PROBE = (-0.20, -0.1875, -0.175, -0.17, -0.16, -0.15, -0.14, -0.125, -0.10)
A_VALUES = tuple(np.round(np.arange(40.0, 46.01, 0.5), 6))


def _c(z):
    return complex(z)


def _sweep(data, key, fn, values, **kw):
    """Run a sweep; its points go to ``data[key]``, success/message/seconds to ``key_info``."""
    t0 = time.perf_counter()
    sw = fn(values, **kw)
    data[key] = sw["points"]
    data[key + "_info"] = {"success": sw["success"], "message": sw["message"],
                           "seconds": time.perf_counter() - t0}
    return sw["points"]


def run(figures_dir=None, progress: bool = True):
    """Run every experiment; returns ``(rows, data)`` (see :mod:`flapenv.reproduce`)."""
    rows, data = [], {}
    t_all = time.perf_counter()

    # ---------------------------------------------------------------- Experiment 1: reference
    ref = B.reference_cycle()
    s = ref.summary
    mu = s["multipliers"]
    e1 = s["eigvec_unstable"]
    tight = B.reference_cycle(tol=1e-13, max_iter=20)
    data["reference"] = {
        "settings": {"A_sx_deg": 42.0, "SM": -0.25, "n_segments": 4, "paper_M": 5,
                     "steps_per_period": int(ref.steps_per_period), "tol": B.PAPER_TOL,
                     "jacobian": "variational (semi-analytical, exact load derivatives)",
                     "circulation": "direct", "lm_lam0": B.LM_LAM0, "lm_nu": B.LM_NU,
                     "x_guess": B.PAPER_GUESS},
        "multipliers": mu, "multipliers_paper": B.TABLE3,
        "exponents": s["exponents"], "doubling_time": s["doubling_time"],
        "eigvec_unstable": e1, "eigvec_paper": B.EIGVEC_PAPER,
        "lc_initial_point": ref.x0, "iterations": int(ref.nit), "jacobian_evaluations": int(ref.njev),
        "error_history": ref.residual_history, "success": bool(ref.success),
        "mean_loads": s["mean_loads"],
        "mean_loads_note": "net force in the fixed frame (aerodynamic + weight; forward, up) / m g "
                           "and pitching moment / (m g c), cycle means (paper Fig. 12)",
        "mean_aero_loads_body_N": s["mean_aero_loads_body"],
        "seconds": ref.seconds, "seconds_per_lm_pass": ref.seconds / max(ref.njev, 1),
        "liouville_error": ref.floquet.liouville_error,
        "tighter_tol": {"tol": 1e-13, "iterations": int(tight.nit),
                        "error_history": tight.residual_history, "success": bool(tight.success),
                        "message": tight.message},
        "mean_U_ff": s["mean_U_ff"], "mean_W_ff": s["mean_W_ff"],
    }
    rows += [
        Row("Λ1 (Table 3)", 1.40, mu[0].real, "±0.015", abs(mu[0] - 1.40) <= 0.015),
        Row("Λ2,3 (Table 3)", 0.829 + 0.260j, _c(mu[1]), "re, im each ±0.01",
            abs(mu[1].real - 0.829) <= 0.01 and abs(abs(mu[1].imag) - 0.260) <= 0.01),
        Row("|Λ2,3|", 0.869, abs(mu[1]), ""),
        Row("Λ4 (Table 3)", 0.212, mu[3].real, "±0.02", abs(mu[3] - 0.212) <= 0.02),
        Row("e1 (u, w, q, θ)", "(−0.69, 0.68, 0.12, 0.16)",
            "(" + ", ".join(f"{v:.3f}" for v in e1) + ")",
            f"each ±0.02; max dev {np.max(np.abs(e1 - B.EIGVEC_PAPER)):.3f}",
            bool(np.all(np.abs(e1 - B.EIGVEC_PAPER) <= 0.02))),
        Row("Floquet exponent λ1 [1/s]", 1.34, s["exponents"][0].real, "ln Λ1 / T"),
        Row("doubling time [s]", 0.51, s["doubling_time"], "ln 2 / λ1"),
        Row("LM iterations to max|E| < 1e-5", 7, int(ref.nit),
            "≤ 12 (authors' code M=5: 10); λ0 = 1, ν = 10", ref.success and ref.nit <= 12),
        Row("max|E| at convergence", 1e-5, float(ref.residual_history[-1]), "< 1e-5",
            bool(ref.residual_history[-1] < 1e-5)),
        Row("max |cycle-mean net load| (normalised)", 0.0,
            float(np.max(np.abs(s["mean_loads"]))), "Fig. 12: vanish; < 1e-3",
            bool(np.max(np.abs(s["mean_loads"])) < 1e-3)),
        Row("reference solve [s] (M=5, 152 steps)", None, ref.seconds,
            f"goal ≤ 4 s; authors' code ≈ {AUTHORS_SECONDS['M=5']:.0f} s → "
            f"{AUTHORS_SECONDS['M=5'] / ref.seconds:.0f}× faster", ref.seconds <= 4.0),
    ]

    # ---------------------------------------------------------------- level flight
    lf = B.level_flight(x_guess=ref.points)
    data["level_flight"] = {
        "A_sx_deg": lf.A_sx_deg, "mean_W_ff": lf.mean_W_ff, "success": bool(lf.success),
        "iterations": int(lf.nit), "seconds": lf.seconds, "multipliers": lf.multipliers,
        "mean_U_ff": lf.summary["mean_U_ff"], "x0": lf.x0, "error_history": lf.residual_history,
        "method": "one shooting solve, unknowns (4 nodes, A_sx), extra equation mean W_ff = 0",
    }
    rows.append(Row("level flight A_sx* [deg]", 43.47, lf.A_sx_deg,
                    "±0.15 (authors' HEAD code ≈ 43.55, and so is parity mode: docs/bird.md)",
                    lf.success and abs(lf.A_sx_deg - 43.47) <= 0.15))
    rows.append(Row("W̄_ff at A_sx* [m/s]", 0.0, lf.mean_W_ff, "solved condition",
                    lf.success and abs(lf.mean_W_ff) < 1e-6))

    # ---------------------------------------------------------------- Experiment 2: A sweep
    ptsA = _sweep(data, "sweep_A", B.amplitude_sweep, A_VALUES, x_guess=ref.points,
                  progress=progress)
    swA = data["sweep_A_info"]
    A = np.array([p["A_sx_deg"] for p in ptsA])
    U = np.array([p["mean_U_ff"] for p in ptsA])
    W = np.array([p["mean_W_ff"] for p in ptsA])
    MA = np.array([p["multipliers"] for p in ptsA])
    i42, i44 = int(np.argmin(abs(A - 42))), int(np.argmin(abs(A - 44)))
    dev = float(np.max(np.abs(MA - MA[i42]))) if MA.size else float("nan")
    spread1 = float(np.ptp(MA[:, 0].real)) if MA.size else float("nan")
    rows += [
        Row("A_sx = 42°: W̄_ff [m/s]", "< 0 (descends)", W[i42], "", bool(W[i42] < 0)),
        Row("A_sx = 44°: W̄_ff [m/s]", "> 0 (climbs)", W[i44], "", bool(W[i44] > 0)),
        Row("Ū_ff increasing with A_sx", "yes", f"{U[0]:.2f} → {U[-1]:.2f} m/s", "40…46°",
            bool(swA["success"] and np.all(np.diff(U) > 0))),
        Row("max |Λ(A_sx) − Λ(42°)|, 40…46°", "< 0.02", dev, "marginally affected (Fig. 15)",
            bool(swA["success"] and dev < 0.02)),
        Row("spread of Λ1 over 40…46°", None, spread1,
            "max − min; the authors' HEAD code: 1.416 → 1.393 (spec §12)"),
    ]

    # ---------------------------------------------------------------- Experiment 3: SM sweep
    ptsS = _sweep(data, "sweep_SM", B.stability_margin_sweep, SM_VALUES, x_guess=ref.points,
                  progress=progress)
    swS = data["sweep_SM_info"]
    SM = np.array([p["SM"] for p in ptsS])
    L1 = np.array([abs(p["multipliers"][0]) for p in ptsS])
    stable = [bool(np.all(np.abs(p["multipliers"]) < 1)) for p in ptsS]
    cruise = SM <= -0.20 + 1e-9
    imin = int(np.argmin(L1))
    rows += [
        Row("SM sweep −32.5…−17.5 %: stable cycles", "none", sum(stable), "",
            bool(swS["success"] and not any(stable))),
        Row("Λ1 decreasing as SM → −17.5 %", "monotone",
            f"monotone to {100 * SM[imin]:.2f} % (min {L1[imin]:.4f}), then "
            f"{L1[-1]:.4f} at {100 * SM[-1]:.1f} %",
            f"monotone on −32.5…−20 %: {bool(np.all(np.diff(L1[cruise]) < 0))}",
            bool(np.all(np.diff(L1) < 0))),
        Row("Λ1 at SM = −32.5 % / −17.5 %", None, f"{L1[0]:.3f} / {L1[-1]:.3f}", ""),
    ]

    # ---------------------------------------------------------------- past −17.5 %
    t0 = time.perf_counter()
    probe = B.branch_probe(SM_PROBE, x_guess=ptsS[-1]["x0"] if ptsS else None,
                           sm_start=float(SM[-1]) if ptsS else None, progress=progress)
    data["sm_branch_probe"] = probe["points"]
    data["sm_branch_probe_info"] = {"success": probe["success"], "message": probe["message"],
                                    "seconds": time.perf_counter() - t0}
    lost_guess = [p["SM"] for p in probe["points"] if not p.get("from_guess_success", True)]
    rows.append(Row("limit cycles for SM > −17.5 %", "none found",
                    f"branch continues to {100 * probe['points'][-1]['SM']:.1f} %"
                    if probe["points"] else "—",
                    "continuation; from the paper's fixed guess first failure at "
                    + (f"{100 * min(lost_guess):.1f} %" if lost_guess else "none")
                    + " — see docs/bird.md"))

    # ---------------------------------------------------------------- numerics
    jr = B.jacobian_routes()
    data["jacobian_routes"] = {
        k: {"multipliers": jr[k].multipliers, "iterations": int(jr[k].nit), "seconds": jr[k].seconds,
            "error_history": jr[k].residual_history} for k in ("variational", "fd")}
    data["jacobian_routes"]["max_multiplier_diff"] = jr["max_multiplier_diff"]
    rows.append(Row("semi-analytical vs FD Jacobians: max |ΔΛ|", 0.0, jr["max_multiplier_diff"],
                    "App. A: same eigenvalues; < 1e-4", jr["max_multiplier_diff"] < 1e-4))
    sr = B.step_refinement()
    data["step_refinement"] = {"steps": sr["steps"], "multipliers": sr["multipliers"],
                               "changes": sr["changes"], "success": sr["success"],
                               "seconds": [r.seconds for r in sr["solutions"]]}
    rows.append(Row("max |ΔΛ| 152→300→600 steps", None,
                    " → ".join(f"{c:.1e}" for c in sr["changes"]), "< 1e-4 each",
                    sr["success"] and max(sr["changes"]) < 1e-4))

    # ---------------------------------------------------------------- authors' code settings
    av = B.authors_validation(("M=2, t_steps=70",))
    v = av["M=2, t_steps=70"]
    r2 = v["result"]
    data["authors_parity"] = {
        "settings": "BirdParams.authors_code(): parity circulation (tol 1e-3), the authors' "
                    "forward-difference stability matrix; M = 2 (n_segments = 1), 69 steps",
        "multipliers": r2.multipliers, "multipliers_rk2_jacobian": v["multipliers_rk2_jacobian"],
        "authors_multipliers": v["authors_multipliers"], "iterations": int(r2.nit),
        "authors_updates": v["authors_updates"], "seconds": r2.seconds,
        "max_diff": v["max_diff"], "max_diff_rk2_jacobian": v["max_diff_rk2_jacobian"],
        "lc_initial_point": r2.x0,
    }
    m2 = v["multipliers_rk2_jacobian"]
    rows += [
        Row("parity M=2, 70: Λ1 (authors' code)", 1.409, m2[0].real,
            f"authors' RK2 Jacobian; ours RK4: {r2.multipliers[0].real:.4f}",
            abs(m2[0] - 1.409) <= 6e-4),
        Row("parity M=2, 70: Λ2,3 (authors' code)", 0.823 + 0.263j, _c(m2[1]), "±6e-4",
            abs(m2[1].real - 0.823) <= 6e-4 and abs(abs(m2[1].imag) - 0.263) <= 6e-4),
        Row("parity M=2, 70: Λ4 (authors' code)", 0.199, m2[3].real, "±6e-4",
            abs(m2[3] - 0.199) <= 6e-4),
        Row("parity M=2, 70: LM updates", 7, int(r2.nit), "authors' LM always accepts"),
        Row("parity M=2, 70: time [s]", None, r2.seconds,
            f"authors' code ≈ {AUTHORS_SECONDS['M=2, t_steps=70']:.0f} s → "
            f"{AUTHORS_SECONDS['M=2, t_steps=70'] / r2.seconds:.0f}× faster"),
    ]

    data["seconds_analyses"] = time.perf_counter() - t_all
    if figures_dir is not None:
        write_figures(Path(figures_dir), ref, lf, ptsA, ptsS, probe["points"])
        data["figures"] = str(figures_dir)
    return rows, data


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------
def _unit_circle(ax):
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(np.cos(th), np.sin(th), "k-", lw=0.8)
    ax.axhline(0, color="0.8", lw=0.5)
    ax.axvline(0, color="0.8", lw=0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("Re Λ")
    ax.set_ylabel("Im Λ")


def _save(fig, path, title, files):
    import matplotlib.pyplot as plt

    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)


def _locus(ax, pts, cmap, title):
    """Multipliers of a sweep in the complex plane, coloured along the sweep."""
    _unit_circle(ax)
    for i, p in enumerate(pts):
        m = np.asarray(p["multipliers"])
        ax.plot(m.real, m.imag, "o", color=cmap(i / max(len(pts) - 1, 1)), ms=4)
    ax.set_title(title)


def write_figures(out: Path, ref, lf, ptsA, ptsS, probe) -> list:
    """Figs. 10, 11, 12, 14, 15, 16 of the paper as PNGs in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = []
    s = ref.summary
    T = float(ref.T)

    # Fig. 10: convergence and multipliers
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.2))
    h = ref.residual_history
    a.semilogy(np.arange(h.size), h, "ko-")
    a.axhline(1e-5, color="r", ls="--", lw=0.8, label="tol 1e-5")
    a.set_xlabel("LM iteration")
    a.set_ylabel("max |E|")
    a.legend()
    a.set_title("convergence (M = 5, 152 RK4 steps)")
    _unit_circle(b)
    b.plot(s["multipliers"].real, s["multipliers"].imag, "ro", label="ours")
    b.plot(B.TABLE3.real, B.TABLE3.imag, "kx", label="paper Table 3")
    b.legend()
    b.set_title("Floquet multipliers")
    _save(fig, out / "fig10_convergence_multipliers.png", "Fig. 10 — reference limit cycle, A_sx = 42°, SM = −25 %", files)

    # Fig. 11: states over one period + phase portrait coloured by θ
    t, x = s["t"] / T, s["x"]
    fig = plt.figure(figsize=(11, 5))
    names = ["u [m/s]", "w [m/s]", "q [rad/s]", "θ [rad]"]
    for k in range(4):
        ax = fig.add_subplot(4, 2, 2 * k + 1)
        ax.plot(t, x[:, k], "b-")
        ax.set_ylabel(names[k])
        if k == 3:
            ax.set_xlabel("t / T")
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    sc = ax.scatter(x[:, 0], x[:, 1], x[:, 2], c=x[:, 3], cmap="viridis", s=6)
    ax.plot(x[:, 0], x[:, 1], x[:, 2], "k-", lw=0.4)
    ax.set_xlabel("u")
    ax.set_ylabel("w")
    ax.set_zlabel("q")
    fig.colorbar(sc, ax=ax, shrink=0.6, label="θ [rad]")
    _save(fig, out / "fig11_limit_cycle.png", "Fig. 11 — reference limit cycle (t = 0: mid-downstroke)", files)

    # Fig. 12: dimensionless net loads in the fixed frame
    L = s["loads_fixed"]
    fig, ax = plt.subplots(figsize=(8, 4.2))
    lab = ["F_X / m g (forward)", "F_Z / m g (up, incl. weight)", "M / m g c̄ (nose-up)"]
    for k in range(3):
        ax.plot(t, L[:, k], label=f"{lab[k]}, mean {s['mean_loads'][k]:+.1e}")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel("t / T")
    ax.legend(fontsize=8)
    _save(fig, out / "fig12_loads.png",
          "Fig. 12 — net loads along the reference cycle (cycle means vanish)", files)

    # Fig. 14: means vs A_sx
    A = np.array([p["A_sx_deg"] for p in ptsA])
    fig, axs = plt.subplots(2, 2, figsize=(9, 6.5))
    for ax, key, lab in zip(axs.ravel(), ["mean_U_ff", "mean_W_ff", "mean_speed", "path_angle_deg"],
                            ["Ū_ff [m/s]", "W̄_ff [m/s]", "mean |V| [m/s]", "β [deg]"]):
        ax.plot(A, [p[key] for p in ptsA], "bo-", ms=3)
        ax.axvline(lf.A_sx_deg, color="g", ls="--", lw=0.8, label=f"A* = {lf.A_sx_deg:.2f}°")
        ax.axvline(43.47, color="k", ls=":", lw=0.8, label="paper A* = 43.47°")
        ax.set_xlabel("A_sx [deg]")
        ax.set_ylabel(lab)
    axs[0, 1].axhline(0, color="k", lw=0.5)
    axs[0, 1].legend(fontsize=8)
    _save(fig, out / "fig14_amplitude_sweep.png", "Fig. 14 — shoulder-amplitude sweep", files)

    # Fig. 15: multipliers vs A_sx
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4.5))
    _locus(a, ptsA, plt.get_cmap("coolwarm"), "multipliers, 40° (blue) … 46° (red)")
    b.plot(A, [abs(p["multipliers"][0]) for p in ptsA], "ro-", ms=3)
    b.set_xlabel("A_sx [deg]")
    b.set_ylabel("Λ1")
    b.set_title("zoom on the unstable multiplier")
    _save(fig, out / "fig15_amplitude_multipliers.png", "Fig. 15 — Floquet multipliers vs shoulder amplitude", files)

    # Fig. 16: multipliers vs SM (and past −17.5 %)
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.8))
    _locus(a, ptsS, plt.get_cmap("viridis"), "multipliers, SM −32.5 % (dark) … −17.5 % (yellow)")
    smS = [100 * p["SM"] for p in ptsS]
    b.plot(smS, [abs(p["multipliers"][0]) for p in ptsS], "ko-", ms=3, label="Λ1, paper range")
    if probe:
        b.plot([100 * p["SM"] for p in probe], [abs(p["multipliers"][0]) for p in probe], "r.--",
               label="Λ1, past −17.5 % (continuation)")
    b.axhline(1, color="k", lw=0.5)
    b.set_xlabel("SM [%]")
    b.set_ylabel("|Λ1|")
    b.legend(fontsize=8)
    _save(fig, out / "fig16_sm_multipliers.png", "Fig. 16 — Floquet multipliers vs stability margin", files)
    return files
