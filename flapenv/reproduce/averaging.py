"""Averaging vs Floquet across flapping frequency (hawkmoth) and at the bird's own wingbeat.

``python -m flapenv.reproduce averaging-vs-floquet [--json PATH] [--figures DIR]``: the sweep of
:func:`flapenv.studies.frequency.frequency_sweep` (averaged eigenvalues — exact pullback average
and truncated series — beside the Floquet exponents of the full model, the relative error
against 1/ω with its fitted slope, the factors above which it stays under 5 % and 1 %, where
the Floquet stability changes, and the averaged LQR's predicted vs measured closed loop), and
:func:`flapenv.studies.frequency.bird_comparison`. One figure
(``averaging_vs_floquet.png``) and the comparison table; the known 1× and 10× exponents of the
hawkmoth reproduction are the checked rows.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from flapenv.studies import frequency as fq
from flapenv.studies import hawkmoth as ha

from .common import Row

__all__ = ["run", "BIRD_FACTORS"]

#: The hawkmoth's unstable Floquet multiplier at 1x (docs/reproduction.md, DOP853 reference).
HAWKMOTH_1X_MULTIPLIER = 1.041 + 1.245j
#: The bird's frequency factors (its level-flight amplitude re-trimmed at each).
BIRD_FACTORS = (0.8, 1.0, 1.25, 1.5, 2.0)


def _point(data, f):
    return next(q for q in data["points"] if abs(q["factor"] - f) < 1e-12)


def _rows(d, bird):
    rows = []
    add = rows.append
    lam = ha.unstable_pair(d["averaged"]["exact"]["eigenvalues"])
    q1 = _point(d, 1.0)
    mu1 = ha.unstable_pair(q1["multipliers"], discrete=True)
    add(Row("Floquet multiplier, unstable pair, 1x (DOP853)", HAWKMOTH_1X_MULTIPLIER, mu1,
            "the hawkmoth reproduction's value (±0.005)", mu1 is not None and abs(mu1 - HAWKMOTH_1X_MULTIPLIER) < 5e-3))
    for f in (1.0, 10.0):
        q = _point(d, f)
        e = ha.unstable_pair(q["exponents"])
        err = q["errors"]["exact"]["unstable_rel_error"]
        add(Row(f"Floquet exponent, unstable pair, {f:g}x [1/s]", lam, e, "vs the exact averaged eigenvalue"))
        add(Row(f"relative error vs exact average, {f:g}x", None, err,
                "< 2 % at 10x (spec §8.4)" if f == 10.0 else "", (err < 0.02) if f == 10.0 else None))
    add(Row("exact averaged eigenvalue, unstable pair [1/s]", None, lam, "frequency-invariant (n held)"))
    sl = d["slopes"]["exact/unstable_rel_error"]
    add(Row("slope of log(error) vs log(1/ω) (exact average)", 2.0, sl["slope"],
            f"fitted from {sl['fitted_from']:g}x ({sl['points']} points); second order in 1/ω",
            abs(sl["slope"] - 2.0) < 0.2))
    for kind, label in (("unstable_rel_error", "unstable pair"), ("max_rel_error", "whole spectrum")):
        th = d["thresholds"][f"exact/{kind}"]
        for lev in ("5%", "1%"):
            add(Row(f"factor above which the error < {lev} ({label})", None, th[lev],
                    "" if th[lev] is None else f"{th[lev] * d['f_hz_1x']:.3g} Hz"))
    for name, a in d["averaged"].items():
        if name.startswith("truncated"):
            e = [q["errors"][name]["unstable_rel_error"] for q in d["points"] if q["success"]]
            add(Row(f"{name}: error over the sweep (min)", None, min(e),
                    "trim converged" if a["success"] else "its trim did not converge"))
    add(Row("averaged model stable at some frequency", False, not d["averaged_unstable"], "never: frequency-invariant"))
    for c in d["stability_changes"]:
        add(Row("Floquet stability change: factor", None, c["factor"], f"{c['meaning']} ({c['f_hz']:.3g} Hz)"))
    q1 = _point(d, 1.0).get("closed_loop")
    if q1 is not None:
        add(Row("averaged LQR (hold T), 1x: predicted ρ", None, q1["predicted"], ""))
        add(Row("averaged LQR (hold T), 1x: measured ρ", q1["predicted"], q1["measured"], "full model, env grid"))
    for r in bird["rows"]:
        if r.get("success"):
            add(Row(f"bird {r['factor']:g}x ({r['f_hz']:.3g} Hz): averaged vs Floquet, unstable mode (rel.)", None,
                    r["unstable_rel_error"], f"A_sx* = {r['A_sx_deg']:.2f}°; whole spectrum {r['max_rel_error']:.3f}"))
    return rows


def _figure(figures_dir, d, bird):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures_dir = Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    ok = [q for q in d["points"] if q["success"]]
    f = np.array([q["factor"] for q in ok])
    w = 2 * math.pi * d["f_hz_1x"] * f
    lam = ha.unstable_pair(d["averaged"]["exact"]["eigenvalues"])
    fig, ax = plt.subplots(2, 3, figsize=(15, 8.5))
    # (a) the unstable exponents against the factor
    a = ax[0, 0]
    top = np.array([q["exponents"][np.argmax(q["exponents"].real)] for q in ok])
    a.plot(f, top.real, "o-", label="Floquet: largest Re (full model)")
    a.plot(f, np.abs(top.imag), "s-", ms=4, label="Floquet: its |Im|")
    a.axhline(lam.real, color="C0", ls=":", label=f"exact average Re = {lam.real:.2f}")
    a.axhline(lam.imag, color="C1", ls=":", label=f"exact average Im = {lam.imag:.2f}")
    a.axhline(0, color="k", lw=0.5)
    a.set_xscale("log")
    a.set_xlabel("frequency factor (× 26.3 Hz)")
    a.set_ylabel("[1/s]")
    a.set_title("most unstable exponent vs averaged eigenvalue")
    a.legend(fontsize=7)
    # (b) relative error vs 1/ω
    a = ax[0, 1]
    for name, st in (("exact", "o-"), ("truncated_U2=0_order2", "x--")):
        e = np.array([q["errors"][name]["unstable_rel_error"] for q in ok])
        a.loglog(1 / w, e, st, label=f"{name}: unstable pair")
    e = np.array([q["errors"]["exact"]["max_rel_error"] for q in ok])
    a.loglog(1 / w, e, "^:", ms=4, label="exact: whole spectrum (max)")
    sl = d["slopes"]["exact/unstable_rel_error"]
    m = f >= sl["fitted_from"]
    a.loglog(1 / w[m], np.exp(sl["intercept"]) * (1 / w[m]) ** sl["slope"], "k-", lw=0.8,
             label=f"fit: slope {sl['slope']:.2f}")
    for lev, c in ((0.05, "r"), (0.01, "m")):
        a.axhline(lev, color=c, ls=":", lw=0.8, label=f"{lev:.0%}")
    a.set_xlabel("1/ω [s]")
    a.set_ylabel("relative error")
    a.set_title("averaged vs Floquet: relative error")
    a.legend(fontsize=7)
    # (c) Floquet spectral radius (stability) vs the factor
    a = ax[0, 2]
    rho = np.array([q["spectral_radius"] for q in ok])
    a.semilogx(f, rho, "o-", label="Floquet: max |μ| (non-structural)")
    a.semilogx(f, np.exp(lam.real / (d["f_hz_1x"] * f)), ":", label="averaged: exp(Re λ̄ T)")
    a.axhline(1, color="k", lw=0.5)
    a.set_ylim(0.8, max(2.0, 1.1 * float(np.max(rho))))
    for c in d["stability_changes"]:
        a.axvline(c["factor"], color="r", ls="--", lw=0.8)
    a.set_xlabel("frequency factor")
    a.set_ylabel("spectral radius per wingbeat")
    a.set_title("open-loop stability (red: Floquet stability changes)")
    a.legend(fontsize=7)
    # (d) closed loop
    a = ax[1, 0]
    cl = [q["closed_loop"] for q in ok if "closed_loop" in q]
    fc = np.array([c["factor"] for c in cl])
    a.semilogx(fc, [c["predicted_exponent"] for c in cl], "o-", mfc="none", label="predicted (averaged model)")
    a.semilogx(fc, [c["measured_exponent"] for c in cl], "x-", label="measured (full model)")
    a.axhline(0, color="k", lw=0.5)
    a.set_xlabel("frequency factor")
    a.set_ylabel("log(ρ)/T [1/s]")
    a.set_title("averaged LQR, input held 1 wingbeat: closed loop")
    a.legend(fontsize=7)
    # (e) closed-loop prediction error
    a = ax[1, 1]
    a.loglog(fc, [abs(c["measured_exponent"] - c["predicted_exponent"]) / abs(c["predicted_exponent"]) for c in cl],
             "o-")
    a.set_xlabel("frequency factor")
    a.set_ylabel("|Δ(log ρ / T)| / |predicted|")
    a.set_title("closed loop: relative prediction error")
    # (f) the bird
    a = ax[1, 2]
    br = [r for r in bird["rows"] if r.get("success")]
    a.plot([r["factor"] for r in br], [r["unstable_rel_error"] for r in br], "o-", label="unstable real mode")
    a.plot([r["factor"] for r in br], [r["max_rel_error"] for r in br], "s--", label="whole spectrum (max)")
    a.set_xlabel("frequency factor (× 4 Hz)")
    a.set_ylabel("relative error")
    a.set_title("bird: phase average vs Floquet")
    a.legend(fontsize=7)
    for a in ax.ravel():
        a.grid(alpha=0.3, which="both")
    fig.suptitle(f"Averaging vs Floquet across flapping frequency (hawkmoth, n = {d['n']:.4g} s held)")
    fig.tight_layout()
    path = figures_dir / "averaging_vs_floquet.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [str(path)]


def run(figures_dir=None, progress=True, factors=fq.DEFAULT_FACTORS, bird_factors=BIRD_FACTORS):
    """Run the study; returns ``(rows, data)`` like the paper reproductions."""
    t0 = time.perf_counter()
    wrap = None
    if progress:
        from tqdm.auto import tqdm

        def wrap(it, desc="hawkmoth frequency sweep"):
            return tqdm(it, desc=desc, leave=False)

    d = fq.frequency_sweep(factors, progress=wrap)
    t_h = time.perf_counter() - t0
    bird = fq.bird_comparison(bird_factors, progress=(lambda it: wrap(it, "bird")) if wrap else None)
    rows = _rows(d, bird)
    data = dict(hawkmoth=d, bird=bird, timings=dict(hawkmoth=t_h, total=time.perf_counter() - t0))
    if figures_dir is not None:
        data["figures"] = _figure(figures_dir, d, bird)
    return rows, data
