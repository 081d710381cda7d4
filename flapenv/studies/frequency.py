"""Where averaging can be trusted: the hawkmoth's averaged model against Floquet across frequency.

The hawkmoth (Hassan & Taha 2019) is flown at ``factor`` × its 26.3 Hz with the smoothing constant
n held at its 1× value (:func:`flapenv.studies.hawkmoth.high_frequency_params`; n is set by the
flap-velocity range, which at fixed U/U† does not move with ω). Then the averaged field is
**exactly frequency-invariant** — the VOC coefficients are powers of U/ω and U† ∝ ω — so the
averaged eigenvalues are one set of numbers, and the Floquet exponents of the full time-periodic
model converge to them as ω → ∞. This module measures how fast, and what that means for a
controller designed on the average.

* :func:`averaged_reference` — the averaged eigenvalues: the exact pullback average and the
  truncated series (paper eq. 24) of order 2 and 3, in the env's gauge U2 = 0 (where the odd
  coefficients c1, c3 vanish, so orders 2 and 3 coincide) and in the paper's U2 = 0.07 U† gauge
  (where they differ). Order 1 has no hover trim (the lift is the c2 term).
* :func:`floquet_point` — the hover orbit at one factor (RK4 shooting, then the adaptive DOP853
  Newton reference) and its Floquet exponents, matched mode by mode to the averaged eigenvalues.
* :func:`closed_loop_point` — the averaged LQR (discrete LQR on the averaged model held one
  wingbeat from phase 0, reward-matched Q, R × (10, 100): the design of
  :mod:`controllers.designs.averaged`, redone here with scipy because this layer may not import
  the controllers; a test checks both agree) and its closed-loop spectral radius predicted
  (``eig(A_d − B_d K)``) and measured on the full model (the sampled loop's monodromy on the
  environment's RK4 grid and trim cycle).
* :func:`frequency_sweep` — all of it over a list of factors, with the fitted slope of the
  relative error against 1/ω, the factors above which the error stays under 5 % and 1 %, and the
  factors where the Floquet stability changes (located by bisection) beside the averaged
  prediction (unstable at every frequency).
* :func:`bird_comparison` — the bird's averaged model (phase average, the design model of its
  averaged LQR) against its Floquet exponents at its own 4 Hz and at a few frequency factors.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional, Sequence

import numpy as np
from scipy.linalg import expm, solve_discrete_are
from scipy.optimize import linear_sum_assignment

from analysis import linearize as _linearize
from analysis import averaged_equilibrium as _trim
from flapenv import registry
from flapenv.models.hawkmoth import HawkmothFlier, HawkmothParams

from . import hawkmoth as ha

__all__ = ["DEFAULT_FACTORS", "AVERAGED_R_SCALE", "averaged_reference", "floquet_point", "match_modes",
           "closed_loop_point", "frequency_sweep", "fit_slope", "threshold_factor", "stability_changes",
           "bird_comparison"]

#: Frequency factors of the sweep: dense below 0.5x, where the Floquet stability changes.
DEFAULT_FACTORS = (0.25, 0.275, 0.3, 0.325, 0.35, 0.375, 0.4, 0.45, 0.5, 0.6, 0.7, 0.85, 1.0, 1.25,
                   1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0)
#: R multipliers of the averaged LQR for (U1, U2) (the shipped setting of
#: ``controllers.designs.averaged.AVERAGED_DLQR_SETTINGS["hawkmoth"]``; a test keeps them equal).
AVERAGED_R_SCALE = (10.0, 100.0)
#: Factors at and above which the error is fitted (the asymptotic regime).
FIT_FROM = 2.0


def _exponents(mu, period):
    mu = np.asarray(mu, complex)
    return (np.log(np.abs(mu)) + 1j * np.angle(mu)) / period


def _nonstructural(values, discrete):
    v = np.asarray(values, complex)
    key = np.abs(v - 1) if discrete else np.abs(v)
    return np.delete(v, int(np.argmin(key)))


def match_modes(floquet_exponents, averaged_eigenvalues) -> dict:
    """Floquet exponents matched one-to-one to averaged eigenvalues (both without the structural
    zero of the ignorable z), by least total distance.

    Returns ``pairs`` (list of (averaged, floquet)), ``rel_errors`` per mode ``|λ_F − λ̄|/|λ̄|``,
    ``max_rel_error`` and the unstable pair's ``unstable_rel_error`` (that of the averaged
    eigenvalue with the largest real part).
    """
    a = _nonstructural(averaged_eigenvalues, False)
    f = _nonstructural(floquet_exponents, False)
    cost = np.abs(a[:, None] - f[None, :])
    ia, jf = linear_sum_assignment(cost)
    rel = np.abs(f[jf] - a[ia]) / np.abs(a[ia])
    k_unst = int(np.argmax(a[ia].real + 1e-9 * a[ia].imag))
    return dict(pairs=[(complex(a[i]), complex(f[j])) for i, j in zip(ia, jf)], rel_errors=rel,
                max_rel_error=float(np.max(rel)), unstable_rel_error=float(rel[k_unst]))


# =============================================================================================
# the averaged eigenvalues (frequency-invariant)
# =============================================================================================


def _truncated_order(p, order, U2):
    """Trim and eigenvalues of the truncated series of ``order`` with U2 fixed (gauge)."""
    Ud = p.U_dagger
    fbar = lambda x, u: ha.averaged_field_truncated(x, u[..., 0], u[..., 1], p, order=order)  # noqa: E731
    rs = np.array([0.01, 1.0, 1.0, 1.0, 100.0, 100.0])
    sol = _trim(fbar, np.zeros(6), np.array([Ud, U2]), fixed={0: 0.0}, free_inputs=[0],
                x_scale=[0.1, 0.1, 0.01, 1.0, 1.0, Ud], residual_scale=rs, residual_tol=1e-8, tol=1e-13)
    xt, ut = np.asarray(sol.x, float), np.asarray(sol.u, float)
    A, _ = _linearize(fbar, xt, ut, eps=np.concatenate([ha.FD_STEPS, [1e-6 * Ud, 1e-6 * Ud]]))
    ev = np.linalg.eigvals(A).astype(complex)
    return dict(success=bool(sol.success), U_R_over_U_dagger=float(np.hypot(*ut) / Ud),
                eigenvalues=ev[np.lexsort((-ev.imag, -ev.real))])


def averaged_reference(p: Optional[HawkmothParams] = None, truncated: bool = True) -> dict:
    """The averaged eigenvalues of ``p`` (any frequency: they do not depend on it).

    Returns ``{"exact": {...}, "truncated_U2=0_order2": ..., "truncated_U2=0_order3": ...,
    "truncated_U2=0.07_order2": ..., "truncated_U2=0.07_order3": ...}``, each with
    ``eigenvalues``, ``U_R_over_U_dagger``, ``success``; ``"exact"`` also ``A``, ``B`` (inputs
    (U1, U2) [N m], gauge U2 = 0) and the trim ``U1``.
    """
    p = HawkmothParams() if p is None else p
    ex = ha.averaged_analysis(p, "exact", "U2=0")
    out = {"exact": dict(success=bool(ex.success), U_R_over_U_dagger=ex.U_R_over_U_dagger, eigenvalues=ex.eigenvalues,
                         A=ex.A, B=ex.B, U1=ex.U1)}
    if truncated:
        for label, U2 in (("U2=0", 0.0), ("U2=0.07", 0.07 * p.U_dagger)):
            for order in (2, 3):
                out[f"truncated_{label}_order{order}"] = _truncated_order(p, order, U2)
    return out


# =============================================================================================
# Floquet exponents at one frequency factor
# =============================================================================================


def floquet_point(factor: float, p: Optional[HawkmothParams] = None, guess=None) -> dict:
    """The hover orbit at ``factor`` × the flapping frequency (n held) and its Floquet data.

    RK4 shooting (480 steps per period, gauge U2 = 0; ``guess`` = ``(x0, U1/U†)`` of a nearby
    factor for continuation), refined by the adaptive DOP853 Newton reference
    (:func:`flapenv.studies.hawkmoth.hover_orbit_reference`, rtol 1e-10).

    Returns a dict with ``factor``, ``success``, ``U_R_over_U_dagger``, ``multipliers``,
    ``exponents`` (1/s), ``spectral_radius`` and ``x0``/``U1_over_U_dagger`` (the next guess).
    """
    base = HawkmothParams() if p is None else p
    q = ha.high_frequency_params(base, factor)
    Ud = q.U_dagger
    orb = None
    if guess is not None:
        orb = ha.hover_orbit(q, U2=0.0, x_guess=guess[0], U1_guess=guess[1] * Ud)
    if orb is None or not orb.success:
        orb = ha.hover_orbit(q, U2=0.0)
    if not orb.success:  # no orbit (near the fold of the orbit family, docs/reproduction.md)
        return dict(factor=float(factor), f_hz=q.f_hz, success=False, message=str(orb.message),
                    U_R_over_U_dagger=float("nan"), multipliers=np.full(6, np.nan), exponents=np.full(6, np.nan),
                    spectral_radius=float("nan"), x0=np.asarray(orb.x0), U1_over_U_dagger=float(orb.U1 / Ud))
    ref = ha.hover_orbit_reference(q, U2=0.0, x_guess=orb.x0, U1_guess=orb.U1, rtol=1e-10, tol=1e-9)
    ok = bool(orb.success and ref.success)
    mu = ref.multipliers if ref.success else orb.floquet.multipliers
    return dict(factor=float(factor), f_hz=q.f_hz, success=ok, U_R_over_U_dagger=float(ref.U_R_over_U_dagger),
                multipliers=np.asarray(mu), exponents=_exponents(mu, q.period),
                spectral_radius=float(np.max(np.abs(_nonstructural(mu, True)))),
                x0=np.asarray(ref.x0 if ref.success else orb.x0), U1_over_U_dagger=float((ref.U1 if ref.success else orb.U1) / Ud))


# =============================================================================================
# closed loop: the averaged LQR, predicted vs measured
# =============================================================================================


def _weights(p):
    """Reward-matched Q = diag(w/s²) and R = diag(r_scale/a²), a = action_fraction · U† (the
    hawkmoth declaration's defaults; :func:`controllers.designs.linear.task_weights`)."""
    spec = registry.FLIERS["hawkmoth"]
    af = {a.name: a for a in spec.arguments}["action_fraction"].default
    a = np.full(2, af * p.U_dagger)
    Q = np.diag(np.asarray(spec.reward_weights) / np.asarray(spec.state_scale) ** 2)
    R = np.diag(np.asarray(AVERAGED_R_SCALE) / a ** 2)
    return Q, R, np.asarray(spec.state_scale, float)


def closed_loop_point(factor: float, A, B, p: Optional[HawkmothParams] = None, trim=None) -> dict:
    """The averaged LQR at ``factor``: designed on the averaged ``(A, B)`` held one wingbeat from
    phase 0 (zero-order hold over T), and its closed-loop spectral radius per wingbeat predicted
    by the design and measured on the full model.

    ``A`` and ``B`` are the averaged model at 1× (B scales as 1/ω: the averaged field depends on
    the torque through U/ω). The measurement is the central-difference Jacobian of the sampled
    loop over one wingbeat on the environment's trim cycle (``trim``, default
    :func:`flapenv.trimming.trim_for` at this factor: RK4 on the env grid, U2 = 0).

    Returns ``predicted``, ``measured`` (spectral radii per wingbeat), their exponents per second
    ``log(ρ)/T``, ``K`` (2, 6), the multipliers and the loop's fixed-point residual.
    """
    from flapenv.trimming import trim_for  # the trimming layer imports this package lazily too

    base = HawkmothParams() if p is None else p
    q = ha.high_frequency_params(base, factor)
    T = q.period
    Bq = np.asarray(B, float) / factor
    n, nu = Bq.shape
    M = np.zeros((n + nu, n + nu))
    M[:n, :n], M[:n, n:] = A, Bq
    E = expm(M * T)
    Ad, Bd = E[:n, :n], E[:n, n:]
    Q, R, scale = _weights(q)
    S = solve_discrete_are(Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
    pred = np.linalg.eigvals(Ad - Bd @ K)
    tr = trim_for("hawkmoth", q, verbose=False) if trim is None else trim
    flier = HawkmothFlier(q)
    u_trim = np.array([tr.inputs["U1"], tr.inputs["U2"]], float)
    e = 1e-6 * scale
    X0 = np.concatenate([tr.x[0][None], tr.x[0] + np.diag(e), tr.x[0] - np.diag(e)])
    U = u_trim - (X0 - tr.x[0]) @ K.T
    h = tr.period / tr.n_nodes
    XT = flier.advance(np.full(len(X0), tr.t[0]), X0, U, h, tr.n_nodes).x
    Mcl = ((XT[1:n + 1] - XT[n + 1:]) / (2 * e[:, None])).T
    meas = np.linalg.eigvals(Mcl)
    rp, rm = float(np.max(np.abs(pred))), float(np.max(np.abs(meas)))
    return dict(factor=float(factor), hold_wingbeats=1, predicted=rp, measured=rm,
                predicted_exponent=math.log(rp) / T, measured_exponent=math.log(rm) / T,
                rel_error=rm / rp - 1.0, stable=rm < 1.0, K=K,
                predicted_multipliers=pred[np.argsort(-np.abs(pred))], measured_multipliers=meas[np.argsort(-np.abs(meas))],
                fixed_point_residual=float(np.max(np.abs((XT[0] - tr.x[-1]) / scale))))


# =============================================================================================
# the sweep
# =============================================================================================


def _env_cycle(factor, base, pt):
    """The environment's trim cycle at ``factor`` (shipped, cached or solved), else — where the
    solve from the default guess does not converge — the RK4 orbit on the env grid continued from
    this factor's reference orbit; None if that fails too."""
    from flapenv.cycles import TrimCycle
    from flapenv.trimming import GRID_STEPS, trim_for

    q = ha.high_frequency_params(base, factor)
    try:
        return trim_for("hawkmoth", q, verbose=False)
    except ValueError:
        r = ha.hover_orbit(q, U2=0.0, n_steps=GRID_STEPS["hawkmoth"], x_guess=pt["x0"],
                           U1_guess=pt["U1_over_U_dagger"] * q.U_dagger)
        return TrimCycle.from_shooting("hawkmoth", r, {"U1": r.U1, "U2": 0.0}, {}) if r.success else None


def fit_slope(factors, errors, lo: float = FIT_FROM) -> dict:
    """Least-squares slope of log(error) against log(1/ω) over the factors ≥ ``lo``
    (``error ≈ C (1/ω)^slope``)."""
    f, e = np.asarray(factors, float), np.asarray(errors, float)
    m = (f >= lo) & (e > 0) & np.isfinite(e)
    if m.sum() < 2:
        return dict(slope=float("nan"), intercept=float("nan"), fitted_from=lo, points=int(m.sum()))
    inv_w = 1.0 / (2 * math.pi * HawkmothParams().f_hz * f[m])
    s, c = np.polyfit(np.log(inv_w), np.log(e[m]), 1)
    return dict(slope=float(s), intercept=float(c), fitted_from=lo, points=int(m.sum()))


def threshold_factor(factors, errors, level: float) -> Optional[float]:
    """The factor above which the error stays under ``level`` on the sweep (log-log
    interpolated between the last grid point above it and the next); None if it never does."""
    f, e = np.asarray(factors, float), np.asarray(errors, float)
    above = np.flatnonzero(~(e < level))
    if above.size == 0:
        return float(f[0])
    i = int(above[-1])
    if i == f.size - 1:
        return None
    la, lb = math.log(e[i]), math.log(e[i + 1])
    s = (math.log(level) - la) / (lb - la)
    return float(math.exp(math.log(f[i]) + s * (math.log(f[i + 1]) - math.log(f[i]))))


def stability_changes(points, p=None, rtol: float = 1e-3, max_steps: int = 12, progress=None) -> list:
    """Factors where the full model's spectral radius crosses 1 between neighbouring sweep
    points, located by bisection in log(factor) to ``rtol`` (each evaluation a hover orbit and
    its Floquet data, continued from the bracket's nearer end; a bracket whose midpoint orbit
    does not converge is reported unrefined, ``refined=False``)."""
    brackets = [(a, b) for a, b in zip(points[:-1], points[1:]) if a["success"] and b["success"]
                and (a["spectral_radius"] - 1.0) * (b["spectral_radius"] - 1.0) <= 0]
    it = progress(brackets) if progress is not None else brackets
    out = []
    for a, b in it:
        lo, hi, refined = a, b, True
        for _ in range(max_steps):
            if hi["factor"] / lo["factor"] - 1.0 < rtol:
                break
            fm = math.sqrt(lo["factor"] * hi["factor"])
            mid = floquet_point(fm, p, guess=(lo["x0"], lo["U1_over_U_dagger"]))
            if not mid["success"]:
                refined = False
                break
            if (lo["spectral_radius"] - 1.0) * (mid["spectral_radius"] - 1.0) <= 0:
                hi = mid
            else:
                lo = mid
        fc = math.sqrt(lo["factor"] * hi["factor"])
        up = b["spectral_radius"] < 1.0  # stable above the crossing
        out.append(dict(factor=float(fc), bracket=(lo["factor"], hi["factor"]), refined=refined,
                        f_hz=fc * (p or HawkmothParams()).f_hz, direction="stabilises" if up else "destabilises",
                        meaning=f"the full model {'becomes stable' if up else 'becomes unstable'} as the frequency "
                                f"rises through {fc:.4g}x",
                        below=dict(spectral_radius=lo["spectral_radius"], exponents=lo["exponents"]),
                        above=dict(spectral_radius=hi["spectral_radius"], exponents=hi["exponents"])))
    return out


def frequency_sweep(factors: Sequence[float] = DEFAULT_FACTORS, p: Optional[HawkmothParams] = None, *,
                    closed_loop: bool = True, truncated: bool = True, locate: bool = True, progress=None) -> dict:
    """Averaged eigenvalues vs Floquet exponents (and the averaged LQR's closed loop) across
    ``factors`` × the flapping frequency, n held.

    ``progress``: a callable wrapping an iterable (e.g. ``tqdm``) or None.

    Returns a dict: ``averaged`` (:func:`averaged_reference`), ``points`` (per factor: the
    :func:`floquet_point` data, the matched ``errors`` per averaged model, ``closed_loop``),
    ``slopes`` / ``thresholds`` of each averaged model's unstable-pair and whole-spectrum error,
    ``stability_changes`` and a ``summary`` of sentences.
    """
    base = HawkmothParams() if p is None else p
    factors = sorted(float(f) for f in factors)
    avg = averaged_reference(base, truncated=truncated)
    it = sorted(factors, key=lambda f: abs(math.log(f)))  # from 1x outwards: continuation
    it = progress(it) if progress is not None else it
    pts = {}
    for f in it:
        near = min((g for g in pts if pts[g]["success"]), key=lambda g: abs(math.log(g / f)), default=None)
        guess = None if near is None else (pts[near]["x0"], pts[near]["U1_over_U_dagger"])
        pt = floquet_point(f, base, guess=guess)
        if pt["success"]:
            pt["errors"] = {name: match_modes(pt["exponents"], a["eigenvalues"]) for name, a in avg.items()}
        if closed_loop and pt["success"]:
            tr = _env_cycle(f, base, pt)
            if tr is not None:
                pt["closed_loop"] = closed_loop_point(f, avg["exact"]["A"], avg["exact"]["B"], base, trim=tr)
        pts[f] = pt
    points = [pts[f] for f in factors]
    ok = [q for q in points if q["success"]]
    fs = [q["factor"] for q in ok]
    slopes, thresholds = {}, {}
    for name in avg:
        for kind in ("unstable_rel_error", "max_rel_error"):
            err = [q["errors"][name][kind] for q in ok]
            slopes[f"{name}/{kind}"] = fit_slope(fs, err)
            thresholds[f"{name}/{kind}"] = {"5%": threshold_factor(fs, err, 0.05), "1%": threshold_factor(fs, err, 0.01)}
    changes = stability_changes(ok, base, progress=progress) if locate else []
    avg_unstable = bool(np.max(avg["exact"]["eigenvalues"].real) > 1e-9)
    out = dict(factors=factors, averaged=avg, points=points, slopes=slopes, thresholds=thresholds,
               stability_changes=changes, averaged_unstable=avg_unstable, n=base.n, f_hz_1x=base.f_hz)
    out["summary"] = _summary(out)
    return out


def _summary(d) -> list:
    s = []
    sl = d["slopes"]["exact/unstable_rel_error"]
    th = d["thresholds"]["exact/unstable_rel_error"]
    thm = d["thresholds"]["exact/max_rel_error"]
    s.append(f"exact average vs Floquet, unstable pair: relative error ∝ (1/ω)^{sl['slope']:.2f} (fitted from "
             f"{sl['fitted_from']:g}x); under 5 % above {_fx(th['5%'])}, under 1 % above {_fx(th['1%'])} "
             f"(whole spectrum: {_fx(thm['5%'])} and {_fx(thm['1%'])})")
    for name in d["averaged"]:
        if name.startswith("truncated"):
            e = [q["errors"][name]["unstable_rel_error"] for q in d["points"] if q["success"]]
            s.append(f"{name}: error {min(e):.3g}–{max(e):.3g} over the sweep (does not converge: the series is "
                     f"off the exact average by a frequency-independent amount)")
    s.append("averaged model: " + ("unstable" if d["averaged_unstable"] else "stable") + " at every frequency "
             "(it does not depend on the frequency)")
    for c in d["stability_changes"]:
        s.append(f"Floquet: {c['meaning']} ({c['f_hz']:.3g} Hz); averaging misses it")
    cl = [q["closed_loop"] for q in d["points"] if "closed_loop" in q]
    if cl:
        bad = [c["factor"] for c in cl if not c["stable"]]
        s.append("averaged LQR (hold 1 wingbeat): measured closed loop unstable at factors " + (
            ", ".join(f"{f:g}" for f in bad) if bad else "none") + "; predicted stable at all")
    return s


def _fx(v):
    return "never (within the sweep)" if v is None else f"{v:.3g}x"


# =============================================================================================
# the bird
# =============================================================================================


def bird_comparison(factors: Sequence[float] = (1.0,), progress=None) -> dict:
    """The bird's averaged model (the phase average ``f̄(x, u) = (1/T) ∫ f dt`` at a constant
    state, trimmed with the cycle's inputs; the design model of its averaged LQR) against the
    Floquet exponents of its level-flight cycle, at ``factors`` × its 4 Hz wingbeat (the
    amplitude re-trimmed for level flight at each).

    Returns per factor ``A_sx_deg``, ``averaged`` eigenvalues, Floquet ``exponents`` and the
    matched ``errors`` (:func:`match_modes` without a structural mode: the bird has none).
    """
    from flapenv.models.bird import BirdFlier, BirdParams
    from flapenv.trimming import trim_for

    from . import bird as sb

    base = BirdParams()
    level = trim_for("bird", base, verbose=False)
    rows = []
    it = progress(list(factors)) if progress is not None else list(factors)
    for f in it:
        if f == 1.0:
            tc, p = level, base
            A_deg = math.degrees(float(tc.inputs["A_sx"]))
            mu, T = np.asarray(tc.multipliers), tc.period
            x_nodes, t0, u0 = tc.x[:-1], tc.t[0], np.array([tc.inputs["A_sx"], tc.inputs["r_sh_z"]], float)
        else:
            p = dataclasses.replace(base, gait=dataclasses.replace(base.gait, frequency=base.gait.frequency * f))
            r = sb.level_flight(p, A_guess_deg=math.degrees(float(level.inputs["A_sx"])),
                                x_guess=level.x[:-1][:: level.n_nodes // 4][:4], n_steps=160, tol=1e-8)
            if not r.success:
                rows.append(dict(factor=float(f), success=False, message=str(r.message)))
                continue
            A_deg, mu, T = r.A_sx_deg, np.asarray(r.floquet.multipliers), p.period
            x_nodes, t0, u0 = r.x[:-1], 0.0, np.array([r.A_sx, p.r_sh_z], float)
        flier = BirdFlier(p)
        ns = 160
        ts = t0 + T * np.arange(ns) / ns

        def fbar(x, u):
            x = np.asarray(x, float)
            X = np.broadcast_to(x, (ns,) + x.shape)
            U = np.broadcast_to(np.asarray(u, float), (ns,) + x.shape[:-1] + (2,))
            tt = ts.reshape((-1,) + (1,) * (x.ndim - 1))
            return np.mean(flier.f(np.broadcast_to(tt, X.shape[:-1]), X, U), axis=0)

        sol = _trim(fbar, np.mean(x_nodes, axis=0), u0, fixed={}, free_inputs=[], residual_tol=1e-9, tol=1e-13)
        A, _ = _linearize(fbar, np.asarray(sol.x, float), u0)
        ev = np.linalg.eigvals(A).astype(complex)
        ex = _exponents(mu, T)
        a, fl = ev, ex
        ia, jf = linear_sum_assignment(np.abs(a[:, None] - fl[None, :]))
        rel = np.abs(fl[jf] - a[ia]) / np.abs(a[ia])
        k = int(np.argmax(a[ia].real))
        rows.append(dict(factor=float(f), f_hz=1.0 / T, success=bool(sol.success), A_sx_deg=A_deg, averaged=ev,
                         exponents=ex, multipliers=mu, pairs=[(complex(a[i]), complex(fl[j])) for i, j in zip(ia, jf)],
                         rel_errors=rel, max_rel_error=float(np.max(rel)), unstable_rel_error=float(rel[k]),
                         averaged_unstable=bool(np.max(ev.real) > 0), floquet_unstable=bool(np.max(np.abs(mu)) > 1)))
    return dict(rows=rows)
