"""Reproduction of Hassan & Taha (2019) §4 for the three-DOF hawkmoth (both θ-row variants).

``python -m flapenv.reproduce hawkmoth [--json PATH] [--figures DIR]``. The analyses live in
:mod:`flapenv.studies.hawkmoth`; this module runs them, compares with the paper's numbers
(spec §10) and draws the paper's Fig. 7 (hover orbit) and Fig. 8 (averaged eigenvalues vs
Floquet exponents).
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

from flapenv.studies import hawkmoth as ha
from flapenv.models.hawkmoth import HawkmothParams

from .common import Row, rel_diff

__all__ = ["run", "analyse_variant", "analyse_paper_as_printed", "sensitivity_markdown",
           "attribution_markdown", "PAPER", "SPEC"]

#: The paper's numbers (spec §10; paper eqs. 25, 26, 29, 30, 31 and §§4.2–4.5).
PAPER = dict(
    avg_trim=dict(U1=0.97, U2=0.24, phi_bar_deg=7.12, U_R=1.0),
    A_rows456=np.array([
        [0, -0.19, 4.7, -4.05, 0.0002, 0.1],
        [0, -19, -621.98, -0.85, -9.55, 0.005],
        [0, 6093, -72.96, 269.22, -5.42, -1.54],
    ]),
    avg_eigs=dict(unstable=28.31 + 30.8j, stable=-33.85 + 31.9j, heave=-4.05, structural=0.0),
    A63=-72.96,
    shoot=dict(U1=1.02, U2=0.07, U_R=1.0225, phi0=-1.1, theta0=0.11, w0=-0.01, phid0=-0.74, thetad0=5.29),
    multipliers=dict(unstable=0.69 + 1.99j, stable=0.11 + 0.22j, heave=0.87, structural=1.0),
    exponents=dict(unstable=19.6 + 32.5j, stable=-36.9 + 29.1j, heave=-3.66),
    hf=dict(U_R=1.00032, unstable=1.1055 + 0.1297j, stable=0.8745 + 0.1074j, heave=0.9849,
            exp_unstable=28.2 + 30.7j, exp_stable=-33.3 + 32.1j, exp_heave=-4.0),
    single_body=np.array([[0, 0, 1], [0.01, -0.15, 0], [0, -0.03, -0.88]]),
)

#: Spec §6 values (exact given the spec's choices; the paper does not print them).
SPEC = dict(C_L_alpha=3.2614, k_L=6.6308e-4, U_dagger=4.3529e-3)


def _stable_pair(values, discrete=False):
    v = np.asarray(values, dtype=complex)
    c = v[v.imag > 1e-9]
    if c.size < 2:
        return None
    key = np.abs(c) if discrete else c.real
    return complex(c[np.argmin(key)])


def _modes_str(m):
    return (f"{m['unstable_oscillatory_pairs']} unst. pair, {m['stable_oscillatory_pairs']} st. pair, "
            f"{m['stable_real']} st. real, {m['unstable_real']} unst. real, {m['structural']} structural")


def _modes_ok(m):
    return (m["unstable_oscillatory_pairs"] == 1 and m["stable_oscillatory_pairs"] == 1
            and m["stable_real"] == 1 and m["structural"] == 1 and m["unstable_real"] == 0)


def _orbit_dict(r, p):
    fl = r.floquet
    return dict(
        success=bool(r.success), message=r.message, nit=int(r.nit), n_steps=int(r.steps_per_period),
        U1=r.U1, U2=r.U2, U1_over_U_dagger=r.U1 / p.U_dagger, U2_over_U_dagger=r.U2 / p.U_dagger,
        U_R_over_U_dagger=r.U_R_over_U_dagger, x0=r.x0, multipliers=fl.multipliers,
        exponents=fl.exponents, structural_error=float(np.min(np.abs(fl.multipliers - 1.0))),
        modes=ha.mode_structure(fl.multipliers, discrete=True),
        residual=float(r.residual_history[-1]),
    )


def _ref_dict(r):
    return dict(success=bool(r.success), message=r.message, rtol=r.rtol, nit=int(r.nit),
                nfev=int(r.nfev), U1=r.U1, U2=r.U2, U_R_over_U_dagger=r.U_R_over_U_dagger,
                x0=r.x0, multipliers=r.multipliers, exponents=r.exponents,
                modes=ha.mode_structure(r.multipliers, discrete=True))


def analyse_variant(name, progress_update=None, fast=False):
    """All analyses for one θ-row variant (``"paper"`` or ``"consistent"``).

    Returns ``(data, objects)``: the JSON-able dict of ``variants.<name>`` and the analysis
    objects (``p``, ``ex``, ``tr`` — :class:`~flapenv.studies.hawkmoth.AveragedAnalysis`;
    ``orb``, ``orb0``, ``hf`` — shooting results; ``ref`` — DOP853 reference). ``fast`` skips the
    RK4 step-convergence study.
    """
    if progress_update is None:
        progress_update = lambda: None  # noqa: E731
    p = HawkmothParams(theta_row=name)
    Ud = p.U_dagger
    out = dict(U_dagger=Ud, C_L_alpha=p.C_La, k_L=p.k_L, I_F=p.I_F, m_w=p.m_w, m_v=p.m_v, n=p.n,
               I_mn={f"I{m}{n}": p.I_mn(m, n) for m in range(4) for n in range(1, 4) if not (m == 3 and n > 1)})
    objs = dict(p=p)
    # ---- averaging
    ex = ha.averaged_analysis(p, "exact", "U2=0")
    ex_pg = ha.averaged_analysis(p, "exact", "paper")
    ex_u2 = ha.averaged_analysis(p, "exact", "U2", U2=0.07 * Ud)
    tr = ha.averaged_analysis(p, "truncated", "U2=0")
    guess = dict(x_guess=[0, math.radians(7.12), 0, 0, 0, 0], U_guess=[0.97 * Ud, 0.24 * Ud])
    tr_pg = ha.averaged_analysis(p, "truncated", "paper", **guess)
    tr_pg31 = ha.averaged_analysis(p, "truncated", "paper", k3=31.0, **guess)
    x_paper = np.array([0, math.radians(7.12), 0, 0, 0, 0.0])
    F_tr_at_paper = ha.averaged_field_truncated(x_paper, 0.97 * Ud, 0.24 * Ud, p, k3=31.0)
    F_ex_at_paper = ha.averaged_field_exact(x_paper, 0.97 * Ud, 0.24 * Ud, p)
    progress_update()
    # truncated series vs n (the exact average does not move)
    n_study = []
    for n_val in (p.n, 1.0, 0.1, 0.0117):
        q = dataclasses.replace(p, n_smooth=n_val)
        t_ = ha.averaged_analysis(q, "truncated", "U2=0")
        e_ = ha.averaged_analysis(q, "exact", "U2=0")
        n_study.append(dict(n=n_val, truncated_A44=float(t_.A[3, 3]), truncated_A63=t_.A63,
                            truncated_eigenvalues=t_.eigenvalues, exact_A44=float(e_.A[3, 3]),
                            exact_A63=e_.A63, exact_eigenvalues=e_.eigenvalues))
    # limits of A63 (paper §4.3)
    lim_mw = []
    for fr in (0.114, 0.0114, 0.00114):
        q = dataclasses.replace(p, wing_mass_fraction=fr)
        lim_mw.append(dict(wing_mass_fraction=fr, A63_retrimmed=ha.averaged_analysis(q).A63))
    lim_cla = []
    for a0 in (2 * math.pi, 0.6, 0.06):
        q = dataclasses.replace(p, a0=a0)
        lim_cla.append(dict(C_L_alpha=q.C_La, A63_fixed_torque=ha.A63_at(q, np.zeros(6), ex.U1, 0.0),
                            A63_retrimmed=ha.averaged_analysis(q).A63))
    progress_update()
    out["averaged"] = dict(
        exact=ex.as_dict(), exact_paper_gauge=ex_pg.as_dict(), exact_U2_007=ex_u2.as_dict(),
        truncated=tr.as_dict(), truncated_paper_gauge=tr_pg.as_dict(),
        truncated_paper_gauge_k3_31=tr_pg31.as_dict(),
        truncated_residual_at_paper_trim_k3_31=F_tr_at_paper, exact_residual_at_paper_trim=F_ex_at_paper,
        A63=ex.A63, Ad63=ex.Ad63, Ac63=ex.Ac63, truncated_A63=tr.A63,
        gauge_eigenvalue_difference=float(np.max(np.abs(np.sort_complex(ex.eigenvalues) - np.sort_complex(ex_u2.eigenvalues)))),
        truncated_vs_n=n_study, A63_limit_wing_mass=lim_mw, A63_limit_C_L_alpha=lim_cla,
    )
    objs.update(ex=ex, tr=tr)
    # ---- shooting + Floquet
    t0 = time.perf_counter()
    orb = ha.hover_orbit(p, U2=0.07 * Ud)  # the paper's gauge (eq. 29)
    t_shoot = time.perf_counter() - t0
    xg0, U1g0 = ha.orbit_time_shift(orb, p, 0.0)
    orb0 = ha.hover_orbit(p, U2=0.0, x_guess=xg0, U1_guess=U1g0)
    progress_update()
    ref = ha.hover_orbit_reference(p, U2=0.07 * Ud, x_guess=orb.x0, U1_guess=orb.U1, rtol=1e-11)
    ref0 = ha.hover_orbit_reference(p, U2=0.0, x_guess=orb0.x0, U1_guess=orb0.U1, rtol=1e-11)
    # grid-aligned gauge: the same RK4 orbit shifted by 7 grid steps (discrete time-shift symmetry)
    psi = math.atan2(orb.U2, orb.U1) - 2 * math.pi * 7 / orb.steps_per_period
    UR = math.hypot(orb.U1, orb.U2)
    xg, U1g = ha.orbit_time_shift(orb, p, UR * math.sin(psi))
    orb_al = ha.hover_orbit(p, U2=UR * math.sin(psi), x_guess=xg, U1_guess=U1g)
    progress_update()
    hf = ha.hover_orbit(ha.high_frequency_params(p), U2=0.0)
    conv = [] if (fast or name != "paper") else ha.rk4_convergence(p, steps=(240, 960, 1920), U2=0.0, base=orb0)
    conv.insert(1 if conv else 0, dict(n_steps=480, success=bool(orb0.success), nit=int(orb0.nit),
                                       U_R_over_U_dagger=orb0.U_R_over_U_dagger, multipliers=orb0.multipliers))
    progress_update()
    sh = _orbit_dict(orb, p)
    sh.update(
        seconds_shooting_floquet=t_shoot,
        U2_zero=_orbit_dict(orb0, p), reference=_ref_dict(ref), reference_U2_zero=_ref_dict(ref0),
        gauge=dict(
            reference_U_R_difference=abs(ref.U_R_over_U_dagger - ref0.U_R_over_U_dagger),
            reference_multiplier_difference=float(np.max(np.abs(ref.multipliers - ref0.multipliers))),
            rk4_U_R_difference=abs(orb.U_R_over_U_dagger - orb0.U_R_over_U_dagger),
            rk4_multiplier_difference=float(np.max(np.abs(orb.multipliers - orb0.multipliers))),
            rk4_aligned_U2=orb_al.U2, rk4_aligned_U_R_difference=abs(orb.U_R_over_U_dagger - orb_al.U_R_over_U_dagger),
            rk4_aligned_multiplier_difference=float(np.max(np.abs(orb.multipliers - orb_al.multipliers))),
        ),
        high_frequency=_orbit_dict(hf, ha.high_frequency_params(p)),
        rk4_convergence=conv,
    )
    out["shooting"] = sh
    objs.update(orb=orb, orb0=orb0, orb_aligned=orb_al, ref=ref, ref0=ref0, hf=hf)
    # ---- single body
    out["single_body"] = dict(A=ha.single_body_jacobian(p), x_sb=["theta", "w", "theta_dot"])
    return out, objs


#: The matched numbers of the attribution table: (key, label, paper value).
_ATTRIBUTED = (
    ("avg_unstable", "avg λ unstable", PAPER["avg_eigs"]["unstable"]),
    ("avg_stable", "avg λ stable", PAPER["avg_eigs"]["stable"]),
    ("avg_heave", "avg λ heave", PAPER["avg_eigs"]["heave"]),
    ("A53", "A53", PAPER["A_rows456"][1, 2]),
    ("A62", "A62", PAPER["A_rows456"][2, 1]),
    ("A63", "A63", PAPER["A63"]),
    ("A64", "A64", PAPER["A_rows456"][2, 3]),
    ("U_R", "U_R/U† 1×", PAPER["shoot"]["U_R"]),
    ("mu_unstable", "μ unstable 1×", PAPER["multipliers"]["unstable"]),
    ("mu_heave", "μ heave 1×", PAPER["multipliers"]["heave"]),
    ("hf_U_R", "U_R/U† 10×", PAPER["hf"]["U_R"]),
    ("hf_mu_unstable", "μ unstable 10×", PAPER["hf"]["unstable"]),
    ("hf_mu_heave", "μ heave 10×", PAPER["hf"]["heave"]),
)


def _attributed(summary):
    av = summary["averaged"]
    vals = dict(avg_unstable=summary["avg_unstable"], avg_stable=_stable_pair(av.eigenvalues),
                avg_heave=summary["avg_heave"], A53=float(av.A[4, 2]), A62=float(av.A[5, 1]),
                A63=av.A63, A64=float(av.A[5, 3]))
    for k in ("U_R", "mu_unstable", "mu_heave", "hf_U_R", "hf_mu_unstable", "hf_mu_heave"):
        vals[k] = summary[k]
    return {k: dict(value=vals[k], rel_diff=rel_diff(vals[k], paper)) for k, _, paper in _ATTRIBUTED}


def analyse_paper_as_printed(progress_update=None):
    """The third column: :meth:`HawkmothParams.paper_as_printed` (paper θ-row) averaged at the
    paper's printed point (:func:`~flapenv.studies.hawkmoth.paper_point`) and shot at 1× and 10×,
    and the attribution of each matched number to the six settings (each switched off in turn).

    Returns ``(data, objects)`` like :func:`analyse_variant`.
    """
    full, ablations = ha.paper_as_printed_study("paper")
    if progress_update is not None:
        progress_update()
    p = HawkmothParams.paper_as_printed()
    x, (U1, U2) = ha.paper_point(p)
    av, orb, hf, ref = full["averaged"], full["orbit"], full["high_frequency"], full["reference"]
    truncated = ha.paper_printed_analysis(p, "truncated")
    default_at_point = ha.paper_printed_analysis(HawkmothParams())
    # κ_θ = 2 acts through Q_θ / I_yb: halving I_yb instead (κ_θ = 1) doubles the same entries
    half_Iyb = ha.paper_printed_analysis(dataclasses.replace(p, kappa_theta=1.0, I_yb=p.I_yb / 2))
    data = dict(
        parameters=dataclasses.asdict(p), items=[dict(label=lb, field=fd) for lb, fd in ha.PAPER_AS_PRINTED_ITEMS],
        point=dict(x=x, U1=U1, U2=U2, U1_over_U_dagger=U1 / p.U_dagger, U2_over_U_dagger=U2 / p.U_dagger,
                   phi_bar_deg=math.degrees(x[1]), phi_dot_bar=x[4]),
        U_dagger=p.U_dagger, averaged=av.as_dict(), truncated_at_point=truncated.as_dict(),
        default_params_at_point=default_at_point.as_dict(),
        kappa_theta_1_half_I_yb_at_point=half_Iyb.as_dict(),
        shooting=_orbit_dict(orb, p), reference=_ref_dict(ref),
        high_frequency=_orbit_dict(hf, ha.high_frequency_params(p)),
        matched=_attributed(full),
        attribution=[dict(label=r["label"], field=r["field"], default=getattr(HawkmothParams(), r["field"]),
                          numbers=_attributed(r)) for r in ablations],
    )
    return data, dict(p=p, av=av, orb=orb, hf=hf, ref=ref)


def attribution_markdown(data) -> str:
    """The attribution table (each setting of the paper-as-printed set switched off in turn) as
    Markdown: relative difference from the paper's value of each matched number."""
    pa = data["paper_as_printed"]
    head = "| set | " + " | ".join(lb for _, lb, _ in _ATTRIBUTED) + " |"
    out = [head, "|---|" + "---|" * len(_ATTRIBUTED)]

    def cells(nums):
        c = []
        for k, _, _ in _ATTRIBUTED:
            r = nums[k]["rel_diff"]
            c.append("—" if r is None else f"{r:.1%}")
        return " | ".join(c)

    out.append(f"| all six | {cells(pa['matched'])} |")
    for r in pa["attribution"]:
        out.append(f"| without {r['label']} | {cells(r['numbers'])} |")
    return "\n".join(out)


def _rows(data, objs):
    v = data["variants"]["paper"]
    vc = data["variants"]["consistent"]
    P = PAPER
    ex, tr = objs["paper"]["ex"], objs["paper"]["tr"]
    exc = objs["consistent"]["ex"]
    pp = objs.get("paper_as_printed")
    pd = data.get("paper_as_printed")
    rows = []

    def add(row, printed=None):
        row.printed = printed if pp is not None else None
        rows.append(row)

    pav = pp["av"] if pp else None
    add(Row("C_Lα [1/rad] (spec §4.6)", SPEC["C_L_alpha"], v["C_L_alpha"], "Helmbold, AR = R²/S; paper: not printed",
            abs(v["C_L_alpha"] / SPEC["C_L_alpha"] - 1) < 5e-5))
    add(Row("k_L [m] (spec §6)", SPEC["k_L"], v["k_L"], "", abs(v["k_L"] / SPEC["k_L"] - 1) < 5e-5))
    add(Row("U† [N m] (spec §6)", SPEC["U_dagger"], v["U_dagger"], "", abs(v["U_dagger"] / SPEC["U_dagger"] - 1) < 5e-5))
    # averaged trim
    add(Row("avg trim U_R/U† (exact average)", P["avg_trim"]["U_R"], ex.U_R_over_U_dagger,
            "paper: truncated series, U_R = U† by its lift balance"))
    add(Row("avg trim U_R/U† (truncated, k3 = 3)", P["avg_trim"]["U_R"], tr.U_R_over_U_dagger,
            "lift balance of ad²Z alone (spec §8.3)", abs(tr.U_R_over_U_dagger - 1) < 1e-9))
    tpg = data["variants"]["paper"]["averaged"]["truncated_paper_gauge"]["trim"]
    add(Row("avg trim φ̄ [deg], paper convention", P["avg_trim"]["phi_bar_deg"], tpg["phi_bar_deg"],
            "truncated series from the paper's guess; symmetric trim (method-dependent, spec §8.4)"))
    add(Row("avg trim U2/U†, paper convention", P["avg_trim"]["U2"], tpg["U2"] / v["U_dagger"], "gauge/method-dependent"))
    # A rows 4–6
    names = ["z", "φ", "θ", "w", "φ̇", "θ̇"]
    for i, r in enumerate((3, 4, 5)):
        for j in range(1, 6):
            add(Row(f"A{r + 1}{j + 1} (∂{names[r]}̇/∂{names[j]}, exact avg)", P["A_rows456"][i, j], float(ex.A[r, j]), ""),
                pav and float(pav.A[r, j]))
    add(Row("A63 pitch stiffness [1/s²]", P["A63"], ex.A63, "±30 % and negative",
            ex.A63 < 0 and abs(ex.A63 / P["A63"] - 1) <= 0.30), pav and pav.A63)
    add(Row("A63 (truncated series)", P["A63"], tr.A63, "negative", tr.A63 < 0))
    add(Row("A_d63 (= ∂Z/∂x at trim)", 0.0, ex.Ad63, "exactly 0 in the paper variant", abs(ex.Ad63) < 1e-9))
    lm = v["averaged"]["A63_limit_wing_mass"]
    add(Row("A63(m_w/100)/A63 (m_w → 0)", 0.0, lm[-1]["A63_retrimmed"] / lm[0]["A63_retrimmed"], "∝ m_w → 0",
            abs(lm[-1]["A63_retrimmed"] / lm[0]["A63_retrimmed"]) < 0.02))
    lc = v["averaged"]["A63_limit_C_L_alpha"]
    add(Row("A63(C_Lα/55)/A63 at fixed torque (C_Lα → 0)", 0.0, lc[-1]["A63_fixed_torque"] / lc[0]["A63_fixed_torque"],
            "∝ C_Lα at fixed U; re-trimmed A63 stays (U† ∝ C_Lα^−½)", abs(lc[-1]["A63_fixed_torque"] / lc[0]["A63_fixed_torque"]) < 0.03))
    add(Row("avg eigenvalue, unstable pair", P["avg_eigs"]["unstable"], ha.unstable_pair(ex.eigenvalues), "not reachable (spec §10)"),
        pav and ha.unstable_pair(pav.eigenvalues))
    add(Row("avg eigenvalue, stable pair", P["avg_eigs"]["stable"], _stable_pair(ex.eigenvalues), ""),
        pav and _stable_pair(pav.eigenvalues))
    hv = ha.heave_mode(ex.eigenvalues)
    add(Row("avg eigenvalue, heave subsidence", P["avg_eigs"]["heave"], hv, "±10 %", hv is not None and abs(hv / -4.05 - 1) <= 0.10),
        pav and ha.heave_mode(pav.eigenvalues))
    add(Row("avg mode structure (paper variant)", "1 unst. pair, 1 st. pair, 1 st. real, eigenvalue 0", _modes_str(ex.modes), "", _modes_ok(ex.modes)),
        pav and _modes_str(pav.modes))
    add(Row("avg mode structure (consistent)", "1 unst. pair, 1 st. pair, 1 st. real, eigenvalue 0", _modes_str(exc.modes), "", _modes_ok(exc.modes)))
    add(Row("avg unstable pair (consistent)", P["avg_eigs"]["unstable"], ha.unstable_pair(exc.eigenvalues), ""))
    add(Row("avg A63 (consistent)", P["A63"], exc.A63, "wing inertia/weight in the θ-row (spec §3.6)"))
    # shooting
    s = v["shooting"]
    ref = s["reference"]
    add(Row("shooting U_R/U† (RK4 480, U2 = 0.07 U†)", P["shoot"]["U_R"], s["U_R_over_U_dagger"],
            "in [1.00, 1.12] and above the exact-averaged value",
            1.0 <= s["U_R_over_U_dagger"] <= 1.12 and s["U_R_over_U_dagger"] > ex.U_R_over_U_dagger),
        pd and pd["shooting"]["U_R_over_U_dagger"])
    add(Row("shooting U_R/U† (DOP853 reference)", P["shoot"]["U_R"], ref["U_R_over_U_dagger"], ""),
        pd and pd["reference"]["U_R_over_U_dagger"])
    add(Row("shooting U1/U† at U2 = 0.07 U†", P["shoot"]["U1"], s["U1_over_U_dagger"], "gauge-dependent"),
        pd and pd["shooting"]["U1_over_U_dagger"])
    for k, i in (("phi0", 1), ("theta0", 2), ("w0", 3), ("phid0", 4), ("thetad0", 5)):
        add(Row(f"orbit point {k} (eq. 29 gauge)", P["shoot"][k], float(s["x0"][i]), "gauge-dependent"),
            pd and float(pd["shooting"]["x0"][i]))
    mu_ref = ref["multipliers"]
    pmu_ref = pd and pd["reference"]["multipliers"]
    pmu4 = pd and pd["shooting"]["multipliers"]
    add(Row("multiplier, unstable pair (DOP853)", P["multipliers"]["unstable"], ha.unstable_pair(mu_ref, True), "not reachable (spec §10)"),
        pd and ha.unstable_pair(pmu_ref, True))
    add(Row("multiplier, unstable pair (RK4 480)", P["multipliers"]["unstable"], ha.unstable_pair(s["multipliers"], True), ""),
        pd and ha.unstable_pair(pmu4, True))
    add(Row("multiplier, stable pair (DOP853)", P["multipliers"]["stable"], _stable_pair(mu_ref, True), ""),
        pd and _stable_pair(pmu_ref, True))
    hm_ = ha.heave_mode(mu_ref, True)
    add(Row("multiplier, heave (DOP853)", P["multipliers"]["heave"], hm_, "0.87 ± 0.02", hm_ is not None and abs(hm_ - 0.87) <= 0.02),
        pd and ha.heave_mode(pmu_ref, True))
    hm4 = ha.heave_mode(s["multipliers"], True)
    add(Row("multiplier, heave (RK4 480)", P["multipliers"]["heave"], hm4, "0.87 ± 0.02", hm4 is not None and abs(hm4 - 0.87) <= 0.02),
        pd and ha.heave_mode(pmu4, True))
    add(Row("structural multiplier, abs(μ − 1)", 0.0, s["structural_error"], "< 1e-6 (paper lists exponent 0)", s["structural_error"] < 1e-6))
    ex_ref = ref["exponents"]
    pex = pd and pd["reference"]["exponents"]
    phm = pd and ha.heave_mode(pmu_ref, True)
    add(Row("exponent, unstable pair [1/s]", P["exponents"]["unstable"], complex(ex_ref[np.argmax(np.abs(mu_ref))]), ""),
        pd and complex(pex[np.argmax(np.abs(pmu_ref))]))
    add(Row("exponent, heave [1/s]", P["exponents"]["heave"], math.log(hm_) / (1 / 26.3), ""),
        pd and phm is not None and math.log(phm) / (1 / 26.3) or None)
    g = s["gauge"]
    add(Row("gauge: ΔU_R/U† (DOP853, U2 = 0 vs 0.07 U†)", 0.0, g["reference_U_R_difference"], "< 1e-6", g["reference_U_R_difference"] < 1e-6))
    add(Row("gauge: Δμ (DOP853)", 0.0, g["reference_multiplier_difference"], "< 1e-6", g["reference_multiplier_difference"] < 1e-6))
    add(Row("gauge: Δμ (RK4 480, grid-aligned shift)", 0.0, g["rk4_aligned_multiplier_difference"], "< 1e-6", g["rk4_aligned_multiplier_difference"] < 1e-6))
    add(Row("gauge: Δμ (RK4 480, arbitrary shift)", 0.0, g["rk4_multiplier_difference"], "RK4 grid effect, not a gauge effect"))
    add(Row("Floquet mode structure (paper variant)", "1 unst. pair, 1 st. pair, 1 st. real, multiplier \"0\"", _modes_str(ref["modes"]), "", _modes_ok(ref["modes"])),
        pd and _modes_str(pd["reference"]["modes"]))
    rc = vc["shooting"]["reference"]
    add(Row("Floquet mode structure (consistent)", "1 unst. pair, 1 st. pair, 1 st. real, multiplier \"0\"", _modes_str(rc["modes"]), "", _modes_ok(rc["modes"])))
    add(Row("multiplier, unstable pair (consistent, DOP853)", P["multipliers"]["unstable"], ha.unstable_pair(rc["multipliers"], True), ""))
    add(Row("shooting U_R/U† (consistent, RK4 480)", P["shoot"]["U_R"], vc["shooting"]["U_R_over_U_dagger"], "",
            1.0 <= vc["shooting"]["U_R_over_U_dagger"] <= 1.12 and vc["shooting"]["U_R_over_U_dagger"] > exc.U_R_over_U_dagger))
    # 10x
    h = s["high_frequency"]
    ph = pd and pd["high_frequency"]
    add(Row("10 f: U_R/U†", P["hf"]["U_R"], h["U_R_over_U_dagger"], f"exact average: {ex.U_R_over_U_dagger:.4f}"),
        ph and ph["U_R_over_U_dagger"])
    mh = h["multipliers"]
    add(Row("10 f: multiplier, unstable pair", P["hf"]["unstable"], ha.unstable_pair(mh, True), ""),
        ph and ha.unstable_pair(ph["multipliers"], True))
    add(Row("10 f: multiplier, heave", P["hf"]["heave"], ha.heave_mode(mh, True), ""),
        ph and ha.heave_mode(ph["multipliers"], True))
    eh = h["exponents"]
    add(Row("10 f: exponent, unstable pair", P["hf"]["exp_unstable"], complex(eh[np.argmax(np.abs(mh))]),
            f"exact averaged eigenvalue {ha.unstable_pair(ex.eigenvalues):.4g}"),
        ph and complex(ph["exponents"][np.argmax(np.abs(ph["multipliers"]))]))
    rel = abs(complex(eh[np.argmax(np.abs(mh))]) - ha.unstable_pair(ex.eigenvalues)) / abs(ha.unstable_pair(ex.eigenvalues))
    add(Row("10 f exponent vs exact averaged eigenvalue (rel.)", 0.0, rel, "< 2 % (spec §8.4)", rel < 0.02))
    # single body
    A = np.asarray(v["single_body"]["A"])
    add(Row("single body A(3,1) pitch stiffness", 0.0, float(A[2, 0]), "exactly 0", A[2, 0] == 0.0))
    add(Row("single body A(2,2) heave damping", P["single_body"][1, 1], float(A[1, 1]), "paper inconsistent (spec §8.5)"))
    add(Row("single body A(3,3) pitch damping", P["single_body"][2, 2], float(A[2, 2]), ""))
    return rows


def _fmt_c(z, digits=4):
    if z is None:
        return "—"
    z = complex(*z) if isinstance(z, (list, tuple)) else complex(z)
    return f"{z.real:.{digits}g} ± {abs(z.imag):.{digits}g}i"


def sensitivity_markdown(data) -> str:
    """The [CHOICE] sensitivity table (both variants) as Markdown, from ``run``'s data."""
    out = ["| θ-row | choice | C_Lα | avg unstable pair λ [1/s] | avg A63 | Floquet unstable μ (DOP853) | |μ| | exponent [1/s] | heave μ | U_R/U† (orbit) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for name, rows in data.get("sensitivity", {}).items():
        for r in rows:
            mu = r["floq_unstable"]
            mu = complex(*mu) if isinstance(mu, (list, tuple)) else mu
            out.append(
                f"| {name} | {r['choice']} | {r['C_L_alpha']:.3f} | {_fmt_c(r['avg_unstable'])} | {r['A63']:.1f} | "
                f"{_fmt_c(mu)} | {abs(complex(mu)):.4f} | {_fmt_c(r['floq_exponent'])} | "
                f"{'—' if r['floq_heave'] is None else format(r['floq_heave'], '.4f')} | {r['U_R']:.4f} |")
    return "\n".join(out)


def _sens_table_rows(data):
    rows = []
    for name, tab in data.get("sensitivity", {}).items():
        for r in tab:
            mu = r["floq_unstable"]
            rows.append(Row(f"[CHOICE] {r['choice']} ({name}): avg unstable λ", PAPER["avg_eigs"]["unstable"],
                            r["avg_unstable"], f"Floquet μ = {_fmt_c(mu)} (|μ| = {abs(complex(mu)):.3f}), "
                            f"U_R/U† = {r['U_R']:.4f}, A63 = {r['A63']:.1f}"))
    return rows


def _sens_rows(name, progress_update):
    p = HawkmothParams(theta_row=name)
    rows = ha.sensitivity(p)
    progress_update()
    return rows


def _figures(figures_dir, data, objs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures_dir = Path(figures_dir)
    figures_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    # Fig. 7: the hover orbit (paper gauge), both variants
    fig, axes = plt.subplots(3, 2, figsize=(9, 8), sharex=True)
    labels = ["z [mm]", "φ [rad]", "θ [deg]", "w [m/s]", "φ̇ [rad/s]", "θ̇ [rad/s]"]
    scale = [1e3, 1, 180 / math.pi, 1, 1, 1]
    for name, ls in (("paper", "-"), ("consistent", "--")):
        r = objs[name]["orb"]
        T = r.T
        for i, ax in enumerate(axes.T.ravel()):
            ax.plot(r.t / T, r.x[:, i] * scale[i], ls, label=f"{name} θ-row")
            ax.set_ylabel(labels[i])
    for ax in axes[-1]:
        ax.set_xlabel("t / T")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 7 — hover periodic orbit, U2 = 0.07 U† gauge (RK4, 480 steps/period)")
    fig.tight_layout()
    p7 = figures_dir / "hawkmoth_fig7_orbit.png"
    fig.savefig(p7, dpi=120)
    plt.close(fig)
    paths.append(p7)
    # Fig. 8: eigenvalues vs exponents
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, name in zip(axes, ("paper", "consistent")):
        v = data["variants"][name]
        ev = np.asarray(objs[name]["ex"].eigenvalues)
        ax.plot(ev.real, ev.imag, "o", mfc="none", ms=9, label="exact average: eigenvalues")
        e1 = np.asarray(v["shooting"]["reference"]["exponents"])
        ax.plot(e1.real, e1.imag, "x", ms=8, label="Floquet exponents, f (DOP853)")
        e10 = np.asarray(v["shooting"]["high_frequency"]["exponents"])
        ax.plot(e10.real, e10.imag, "+", ms=10, label="Floquet exponents, 10 f")
        pa = PAPER["avg_eigs"]
        pv = np.array([pa["unstable"], np.conj(pa["unstable"]), pa["stable"], np.conj(pa["stable"]), pa["heave"], 0])
        ax.plot(pv.real, pv.imag, "s", color="grey", alpha=0.5, label="paper: averaging")
        pe = PAPER["exponents"]
        pf = np.array([pe["unstable"], np.conj(pe["unstable"]), pe["stable"], np.conj(pe["stable"]), pe["heave"], 0])
        ax.plot(pf.real, pf.imag, "^", color="grey", alpha=0.5, label="paper: Floquet")
        ax.axvline(0, color="k", lw=0.5)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("Re [1/s]")
        ax.set_ylabel("Im [1/s]")
        ax.set_title(f"{name} θ-row")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Fig. 8 — averaged eigenvalues vs Floquet exponents (hawkmoth)")
    fig.tight_layout()
    p8 = figures_dir / "hawkmoth_fig8_eigenvalues.png"
    fig.savefig(p8, dpi=120)
    plt.close(fig)
    paths.append(p8)
    return [str(x) for x in paths]


def run(figures_dir=None, progress=True, fast=False):
    """Run the hawkmoth reproduction.

    Parameters
    ----------
    figures_dir : path or None
        Write Fig. 7 and Fig. 8 there (PNG).
    progress : bool
        tqdm progress bar.
    fast : bool
        Skip the RK4 step-convergence study and the sensitivity tables.

    Returns
    -------
    rows : list of Row
    data : dict
        ``variants.<paper|consistent>.{U_dagger, C_L_alpha, k_L, averaged, shooting,
        single_body}``, ``sensitivity.<variant>``, ``paper_as_printed`` (the third column and
        its attribution, :func:`analyse_paper_as_printed`), timings.
    """
    t_start = time.perf_counter()
    total = 2 * 5 + (0 if fast else 2) + 1 + (1 if figures_dir else 0)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc="hawkmoth", leave=False)

    def step():
        if bar is not None:
            bar.update(1)

    data = dict(variants={}, paper=PAPER, spec=SPEC)
    objs = {}
    timings = {}
    for name in ("paper", "consistent"):
        t0 = time.perf_counter()
        data["variants"][name], objs[name] = analyse_variant(name, step, fast=fast)
        timings[name] = time.perf_counter() - t0
    if not fast:
        t0 = time.perf_counter()
        data["sensitivity"] = {name: _sens_rows(name, step) for name in ("paper", "consistent")}
        timings["sensitivity"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    data["paper_as_printed"], objs["paper_as_printed"] = analyse_paper_as_printed(step)
    timings["paper_as_printed"] = time.perf_counter() - t0
    rows = _rows(data, objs) + _sens_table_rows(data)
    if figures_dir is not None:
        data["figures"] = _figures(figures_dir, data, objs)
        step()
    if bar is not None:
        bar.close()
    timings["total"] = time.perf_counter() - t_start
    data["timings"] = timings
    data["parameters"] = dataclasses.asdict(HawkmothParams())
    return rows, data
