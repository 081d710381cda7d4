"""Analyses of the longitudinal flapping bird (Ducci et al. 2021 §3–§4; spec ``bird-model.md``
§11–§13): limit cycles by multiple shooting, Floquet stability, level flight, sweeps.

Glue between :mod:`flapenv.models.bird` (the physics, a :class:`~flapenv.models.bird.BirdModel` per
parameter set: the bird :class:`~flapenv.models.protocol.Flier` for the studies) and the generic
:mod:`analysis` numerics, through :class:`~flapenv.models.protocol.FlierField` (the shooting's
parameter ``p`` is the model itself).

Conventions
-----------
* State x = (u, w, q, θ) in body axes; t = 0 is mid-downstroke. Period T = 0.25 s.
* The paper's "M points" of multiple shooting are ``M − 1`` segments: its M = 5 is
  ``n_segments=4``. ``n_steps`` counts RK4 steps per period (``ceil(n_steps / n_segments)`` per
  segment: the paper's "150 steps" become 4 × 38 = 152; the authors' code with t_steps = 38
  takes 4 × 37 = 148).
* The error is the paper's ``max |E|`` on unscaled residuals (m/s, rad/s, rad) — tolerance 1e-5
  as in Table 2. Levenberg–Marquardt with the authors' λ0 = 1 and ν = 10 (spec §11); unlike the
  authors' code, :func:`analysis.shoot` only accepts steps that reduce the residual.
* Jacobians: ``jac="variational"`` (the paper's semi-analytical route: variational equations of
  the stability matrix, eq. 20–22, integrated on the RK4 stages; the stability matrix is the exact
  derivative of the model's loads by default, or the authors' forward differences in
  :meth:`BirdParams.authors_code` mode) or ``jac="fd"`` (central differences of the whole flow,
  paper App. A).

Performance: everything that depends only on time and gait is cached per time instant by the
model; :func:`prepared_model` builds those frames for exactly the stage times the shooting will
visit (:func:`shooting_times`) in one vectorised pass, and the field adapter makes the
variational route evaluate the loads and their derivatives in one kernel call per stage
(:class:`flapenv.models.protocol.FlierField` with the prepared model as the shooting's ``p``).

Public functions
----------------
reference_cycle          Experiment 1: reference limit cycle, Floquet data, loads (Figs. 10–12)
level_flight             A_sx* with zero mean climb rate: ONE shooting with A_sx free (eqs. 23–24)
amplitude_sweep          Experiment 2: continuation in A_sx (Figs. 14–15)
stability_margin_sweep   Experiment 3: continuation in SM (Fig. 16)
branch_probe             what happens to the SM branch past −17.5 % (continuation and the
                         paper's fixed-guess solves side by side)
jacobian_routes          semi-analytical vs finite-difference multipliers (App. A)
step_refinement          multipliers at 150 → 300 → 600 steps per period
authors_validation       the authors' code settings (parity mode) vs spec §12
bird_trim_cycle          level-flight trim cycle for the environments (160 RK4 steps)
bird_amplitude_cycle     the cycle of a fixed flapping amplitude (climbing or descending) on the
                         environment grid, from the level cycle's nodes
"""

from __future__ import annotations

import math
import time
from typing import Optional, Sequence

import numpy as np

from analysis import MeanCondition, ShootingResult, continue_orbits, floquet, shoot
from flapenv.checks import integer, number
from flapenv.models.bird import BirdModel, BirdParams, fixed_frame_velocities, get_model
from flapenv.models.protocol import FlierField

__all__ = [
    "PAPER_GUESS",
    "PAPER_TOL",
    "LM_LAM0",
    "LM_NU",
    "TABLE3",
    "EIGVEC_PAPER",
    "shooting_times",
    "prepared_model",
    "solve_cycle",
    "cycle_summary",
    "reference_cycle",
    "level_flight",
    "amplitude_sweep",
    "stability_margin_sweep",
    "branch_probe",
    "jacobian_routes",
    "step_refinement",
    "authors_validation",
    "authors_monodromy",
    "bird_trim_cycle",
    "bird_amplitude_cycle",
    "sweep_point",
    "unstable_eigenvector",
]

#: Initial guess of every shooting in the paper and the authors' scripts (spec §11).
PAPER_GUESS = np.array([18.0, 0.5, 0.1, 0.01])
#: Convergence threshold on max|E| (paper Table 2).
PAPER_TOL = 1e-5
#: The authors' Levenberg–Marquardt damping start and factor (spec §11).
LM_LAM0, LM_NU = 1.0, 10.0
#: Paper Table 3 (reference case, A_sx = 42°, SM = −25 %).
TABLE3 = np.array([1.40, 0.829 + 0.260j, 0.829 - 0.260j, 0.212])
#: Paper §4.1: eigenvector of Λ1 in (u, w, q, θ).
EIGVEC_PAPER = np.array([-0.69, 0.68, 0.12, 0.16])


# ---------------------------------------------------------------------------------------------
# plumbing: exact stage times, prefetched models, one kernel call per variational stage
# ---------------------------------------------------------------------------------------------
def shooting_times(T: float, n_segments: int, n_steps: int, t0: float = 0.0) -> np.ndarray:
    """The float times at which :func:`analysis.shoot` evaluates the vector field.

    Reproduces the integrators' arithmetic (``t_k + i h``, ``+ h/2``, ``+ h`` with
    ``h = τ / ceil(n_steps / S)``) so that the model's exact-float frame cache hits every time.
    """
    S = int(n_segments)
    m = -(-int(n_steps) // S)
    tau = T / S
    tn = t0 + tau * np.arange(S)
    h = ((tn + tau) - tn) / m
    ts = [t0 + tau * np.arange(S)]
    for i in range(m):
        t = tn + i * h
        ts += [t, t + 0.5 * h, t + h]
    return np.unique(np.concatenate(ts))


def prepared_model(params: Optional[BirdParams] = None, n_segments: int = 4,
                   n_steps: int = 150, times=None) -> BirdModel:
    """The (cached) model of ``params`` with the frames of the shooting grid built."""
    model = get_model(BirdParams() if params is None else params)
    model.prefetch(shooting_times(model.period, n_segments, n_steps) if times is None else times)
    return model


def _shoot(model, x_guess, *, n_segments, n_steps, jac, tol, lam0, max_iter, **kw):
    field = FlierField()  # p = the model (a Flier); f and the variational dfdx from one kernel call
    return shoot(field.f, model.period, x_guess, model, n_segments=n_segments, n_steps=n_steps,
                 dfdx=field.dfdx if jac == "variational" else None, jac=jac, tol=tol,
                 lam0=lam0, nu=LM_NU, max_iter=max_iter, **kw)


# ---------------------------------------------------------------------------------------------
# cycle diagnostics
# ---------------------------------------------------------------------------------------------
def _wff(t, x):
    return fixed_frame_velocities(x)[1]


def _wff_grad(t, x):
    u, w, th = x[..., 0], x[..., 1], x[..., 3]
    g = np.zeros(x.shape)
    g[..., 0] = np.sin(th)
    g[..., 1] = -np.cos(th)
    g[..., 3] = u * np.cos(th) + w * np.sin(th)
    return g


def unstable_eigenvector(res) -> np.ndarray:
    """Eigenvector of the largest multiplier, normalised like the paper: real, unit norm, first
    component negative (the multiplier is real for this model)."""
    v = np.asarray(res.floquet.eigenvectors[:, 0])
    k = int(np.argmax(np.abs(v)))
    v = (v * np.conj(v[k]) / abs(v[k])).real
    v = v / np.linalg.norm(v)
    return -v if v[0] > 0 else v


def cycle_summary(res, model: BirdModel) -> dict:
    """Loads, fixed-frame velocities, their cycle means and the Floquet data of a cycle.

    Means are over the uniform RK4 grid of the cycle (first node to the last before T), i.e.
    the trapezoidal rule of a periodic function (the same quadrature as the shooting's
    ``MeanCondition``).

    Returns a dict with ``t``, ``x``, ``loads_body`` (F_x', F_z', M_y' along the cycle),
    ``loads_fixed`` (net force in the fixed frame — aerodynamic + weight — forward and up, and
    the pitching moment; normalised by m g and m g c̄, paper Fig. 12), their cycle means
    ``mean_loads`` (vanish on a limit cycle), ``mean_aero_loads_body``, ``U_ff``, ``W_ff``,
    ``mean_U_ff``, ``mean_W_ff``, ``mean_speed`` (mean of √(U_ff² + W_ff²)), ``path_angle_deg``
    (β = atan(W̄/Ū)), ``multipliers``, ``exponents``, ``doubling_time``, ``eigvec_unstable``.
    """
    p = model.params
    t, x = res.t, res.x
    L = model.loads(t, x)
    m, g, c = p.body.mass, p.body.g, p.c_ref
    th = x[:, 3]
    fx_net = L[:, 0] * np.cos(th) + L[:, 1] * np.sin(th)
    fz_up_net = L[:, 0] * np.sin(th) - L[:, 1] * np.cos(th) - m * g
    fixed = np.stack([fx_net / (m * g), fz_up_net / (m * g), L[:, 2] / (m * g * c)], axis=-1)
    U, W = fixed_frame_velocities(x)
    Ub, Wb = float(np.mean(U[:-1])), float(np.mean(W[:-1]))
    fl = res.floquet
    return dict(
        t=t, x=x, loads_body=L, loads_fixed=fixed,
        mean_loads=fixed[:-1].mean(axis=0), mean_aero_loads_body=L[:-1].mean(axis=0),
        U_ff=U, W_ff=W, mean_U_ff=Ub, mean_W_ff=Wb,
        mean_speed=float(np.mean(np.hypot(U[:-1], W[:-1]))),
        path_angle_deg=math.degrees(math.atan2(Wb, Ub)),
        mean_x=x[:-1].mean(axis=0),
        multipliers=fl.multipliers, exponents=fl.exponents,
        doubling_time=float(fl.doubling_times[0]),
        eigvec_unstable=unstable_eigenvector(res),
    )


def _annotate(res, model, seconds):
    res.seconds = seconds
    res.params = model.params
    if res.success or getattr(res, "floquet", None) is not None:
        res.summary = cycle_summary(res, model)
    return res


def solve_cycle(params: Optional[BirdParams] = None, x_guess=PAPER_GUESS, *, n_segments: int = 4,
                n_steps: int = 150, jac: str = "variational", tol: float = PAPER_TOL,
                lam0: float = LM_LAM0, max_iter: int = 50, **shoot_kwargs) -> ShootingResult:
    """Limit cycle of the bird at fixed parameters (multiple shooting + LM).

    Returns the :class:`analysis.ShootingResult` with extra attributes ``seconds`` (wall time,
    frame prefetch included), ``params`` and ``summary`` (:func:`cycle_summary`).
    """
    t0 = time.perf_counter()
    model = prepared_model(params, n_segments, n_steps)
    res = _shoot(model, x_guess, n_segments=n_segments, n_steps=n_steps, jac=jac, tol=tol,
                 lam0=lam0, max_iter=max_iter, **shoot_kwargs)
    return _annotate(res, model, time.perf_counter() - t0)


def reference_cycle(params: Optional[BirdParams] = None, n_segments: int = 4, n_steps: int = 150,
                    *, x_guess=PAPER_GUESS, tol: float = PAPER_TOL, jac: str = "variational",
                    lam0: float = LM_LAM0, max_iter: int = 50) -> ShootingResult:
    """Experiment 1 (paper §4.1): the reference limit cycle (A_sx = 42°, SM = −25 % by default)
    from the paper's guess (18, 0.5, 0.1, 0.01), paper settings (M = 5, 150 RK4 steps, max|E| <
    1e-5), semi-analytical Jacobians.

    The result's ``residual_history`` is Fig. 10 (left), ``multipliers`` Table 3 / Fig. 10
    (right), ``summary`` holds the cycle (Fig. 11), the loads (Fig. 12) and their vanishing
    means, the exponents, the doubling time and the unstable eigenvector (paper normalisation).
    """
    return solve_cycle(params, x_guess, n_segments=n_segments, n_steps=n_steps, jac=jac, tol=tol,
                       lam0=lam0, max_iter=max_iter)


# ---------------------------------------------------------------------------------------------
# level flight: A_sx free, mean climb rate zero — one shooting solve
# ---------------------------------------------------------------------------------------------
def level_flight(params: Optional[BirdParams] = None, A_guess_deg: float = 42.0, x_guess=None, *,
                 n_segments: int = 4, n_steps: int = 150, tol: float = 1e-7,
                 lam0: float = 1e-3, max_iter: int = 50) -> ShootingResult:
    """Level flight (paper eqs. 23–24): the amplitude A_sx* whose limit cycle has zero mean
    vertical speed W̄_ff = mean(u sin θ − w cos θ), found as ONE shooting problem with the
    unknowns (cycle nodes, A_sx) and the extra equation W̄_ff = 0 (not an outer Newton loop).

    Parameters
    ----------
    params : BirdParams, optional
        Everything but the amplitude (which is the unknown).
    A_guess_deg : float
        Starting amplitude [deg].
    x_guess : array_like, optional
        Node guesses (e.g. ``reference_cycle().points``); default the paper's guess.
    tol : float
        On max|E| over continuity residuals [state units] and W̄_ff [m/s].
    lam0 : float
        Initial LM damping; small by default because the guess is normally a converged cycle
        nearby (each Jacobian costs three frame builds here: A_sx and A_sx ± ε change the
        geometry).

    Returns
    -------
    ShootingResult
        With ``A_sx_deg``, ``A_sx`` [rad], ``mean_W_ff`` (the condition value), ``seconds``,
        ``params`` (at A_sx*) and ``summary``.
    """
    base = BirdParams() if params is None else params
    T = base.period
    times = shooting_times(T, n_segments, n_steps)
    field = FlierField()  # p = make_p(theta), a prepared model

    def make_p(theta):
        return prepared_model(base.with_amplitude(math.degrees(float(theta[0]))), times=times)

    t0 = time.perf_counter()
    res = shoot(field.f, T, PAPER_GUESS if x_guess is None else x_guess, n_segments=n_segments,
                n_steps=n_steps, dfdx=field.dfdx, theta0=[math.radians(A_guess_deg)],
                make_p=make_p, conditions=[MeanCondition(_wff, 0.0, grad=_wff_grad)],
                theta_scale=[0.1], tol=tol, lam0=lam0, nu=LM_NU, max_iter=max_iter)
    model = make_p(res.theta)
    res.A_sx = float(res.theta[0])
    res.A_sx_deg = math.degrees(res.A_sx)
    res.mean_W_ff = float(res.condition_values[0])
    return _annotate(res, model, time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------------
# sweeps
# ---------------------------------------------------------------------------------------------
def sweep_point(s: float, sol, model: BirdModel, name: str) -> dict:
    """One JSON-able record of a sweep: the parameter, means, multipliers, success."""
    sm = cycle_summary(sol, model)
    return {
        name: float(s), "success": bool(sol.success), "iterations": int(sol.nit),
        "mean_U_ff": sm["mean_U_ff"], "mean_W_ff": sm["mean_W_ff"],
        "mean_speed": sm["mean_speed"], "path_angle_deg": sm["path_angle_deg"],
        "mean_u": float(sm["mean_x"][0]), "mean_w": float(sm["mean_x"][1]),
        "mean_theta_deg": math.degrees(sm["mean_x"][3]),
        "multipliers": sm["multipliers"], "x0": sol.x0,
        "max_abs_mean_loads": float(np.max(np.abs(sm["mean_loads"]))),
    }


def _continue(values, make_params, x_guess, *, n_segments, n_steps, tol, lam0, progress, desc,
              max_halvings=3):
    values = np.asarray(values, float)
    T = make_params(values[0]).period
    times = shooting_times(T, n_segments, n_steps)
    field = FlierField()  # p = make_p(theta), a prepared model
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=values.size, desc=desc, leave=False)
    sign = 1.0 if values.size < 2 or values[-1] > values[0] else -1.0

    def make_p(s):
        if bar is not None:  # requested values passed so far (the corrector is at s)
            done = int(np.sum(sign * (values - s) < -1e-12))
            if done != bar.n:
                bar.n = done
                bar.refresh()
        return prepared_model(make_params(s), times=times)

    # progress=False: analysis.continue_orbits creates its bar but never advances it; ours above
    cres = continue_orbits(field.f, T, x_guess, values, make_p, progress=False,
                           max_halvings=max_halvings, n_segments=n_segments, n_steps=n_steps,
                           dfdx=field.dfdx, tol=tol, lam0=lam0, nu=LM_NU)
    if bar is not None:
        bar.n = cres.s.size and int(np.sum(sign * (values - cres.s[-1]) <= 1e-12))
        bar.close()
    return cres, make_p


def amplitude_sweep(amplitudes_deg: Sequence[float] = tuple(np.arange(40.0, 46.01, 0.5)),
                    params: Optional[BirdParams] = None, x_guess=None, *, n_segments: int = 4,
                    n_steps: int = 150, tol: float = PAPER_TOL, lam0: float = LM_LAM0,
                    progress: bool = True) -> dict:
    """Experiment 2 (paper §4.2, Figs. 14–15): natural-parameter continuation in A_sx.

    Returns ``{"points": [sweep_point...], "success", "message", "result": ContinuationResult}``;
    each point has ``A_sx_deg``, Ū_ff, W̄_ff, the mean speed, β, multipliers and success.
    """
    base = BirdParams() if params is None else params
    guess = PAPER_GUESS if x_guess is None else x_guess
    cres, make_p = _continue(np.asarray(amplitudes_deg, float), base.with_amplitude, guess,
                             n_segments=n_segments, n_steps=n_steps, tol=tol, lam0=lam0,
                             progress=progress, desc="A_sx sweep")
    pts = [sweep_point(s, sol, make_p(s), "A_sx_deg") for s, sol in zip(cres.s, cres.solutions)]
    return {"points": pts, "success": bool(cres.success), "message": cres.message,
            "result": cres}


def stability_margin_sweep(sm_values: Sequence[float] = tuple(np.linspace(-0.325, -0.175, 13)),
                           params: Optional[BirdParams] = None, x_guess=None, *,
                           sm_start: Optional[float] = None, n_segments: int = 4,
                           n_steps: int = 150, tol: float = PAPER_TOL, lam0: float = LM_LAM0,
                           progress: bool = True) -> dict:
    """Experiment 3 (paper §4.3, Fig. 16): continuation in SM = r_sh_z / c̄ (shoulder position).

    The branch is followed from ``sm_start`` (default: the parameter's own SM, −25 %, where
    ``x_guess`` — default the paper's guess — lies) downwards and upwards, so both ends are
    reached by small steps. Returns ``{"points" (sorted by SM), "solutions" (the matching
    ShootingResults), "success", "message"}``.
    """
    base = BirdParams() if params is None else params
    vals = np.sort(np.asarray(sm_values, float))
    s0 = base.SM if sm_start is None else float(sm_start)
    guess = PAPER_GUESS if x_guess is None else x_guess
    lo = np.concatenate([[s0], vals[vals < s0 - 1e-12][::-1]])
    hi = np.concatenate([[s0], vals[vals > s0 + 1e-12]])
    sides = [side for side in (lo, hi) if side.size >= 2] or [lo]
    pts, msgs, ok = {}, [], True
    for side in sides:
        cres, make_p = _continue(side, base.with_stability_margin, guess, n_segments=n_segments,
                                 n_steps=n_steps, tol=tol, lam0=lam0, progress=progress,
                                 desc="SM sweep")
        ok &= bool(cres.success)
        msgs.append(cres.message)
        for s, sol in zip(cres.s, cres.solutions):
            if np.any(np.isclose(vals, s)):
                pts[round(float(s), 12)] = (sweep_point(s, sol, make_p(s), "SM"), sol)
    keys = sorted(pts)
    return {"points": [pts[k][0] for k in keys], "solutions": [pts[k][1] for k in keys],
            "success": ok, "message": "; ".join(msgs)}


def _max_alpha_deg(model, t, x):
    """Largest |geometric angle of attack| over the elements and the cycle grid [deg]."""
    a = [np.max(np.abs(model.details(float(tk), xk[None])["alpha"])) for tk, xk in zip(t, x)]
    return math.degrees(float(np.max(a)))


def branch_probe(sm_values: Sequence[float] = (-0.20, -0.19, -0.185, -0.18, -0.175, -0.17,
                                               -0.16, -0.15, -0.125, -0.10),
                 params: Optional[BirdParams] = None, x_guess=None, *, sm_start=None,
                 n_segments: int = 4, n_steps: int = 150, tol: float = PAPER_TOL,
                 progress: bool = True, from_guess: bool = True) -> dict:
    """What becomes of the SM branch as the shoulder approaches the CG (past the paper's −17.5 %).

    For each SM: the cycle by continuation from the reference (multipliers, Ū, θ̄, the largest
    local geometric angle of attack of the wing along the cycle, max|mean loads|), and — the
    paper's procedure — a shooting from the fixed guess (18, 0.5, 0.1, 0.01) with its iteration
    count and success (``from_guess=True``).
    """
    base = BirdParams() if params is None else params
    sw = stability_margin_sweep(sm_values, base, x_guess, sm_start=sm_start,
                                n_segments=n_segments, n_steps=n_steps, tol=tol,
                                progress=progress)
    for pt, sol in zip(sw["points"], sw["solutions"]):
        s = pt["SM"]
        model = prepared_model(base.with_stability_margin(s), n_segments, n_steps)
        pt["max_alpha_deg"] = _max_alpha_deg(model, sol.t[:-1:2], sol.x[:-1:2])
        pt["u_range"] = [float(sol.x[:, 0].min()), float(sol.x[:, 0].max())]
        if from_guess:
            g = _shoot(model, PAPER_GUESS, n_segments=n_segments, n_steps=n_steps,
                       jac="variational", tol=tol, lam0=LM_LAM0, max_iter=100)
            pt["from_guess_success"] = bool(g.success)
            pt["from_guess_iterations"] = int(g.nit)
            pt["from_guess_same_cycle"] = bool(
                g.success and np.max(np.abs(g.x0 - pt["x0"])) < 1e-3)
    return sw


# ---------------------------------------------------------------------------------------------
# numerical validation
# ---------------------------------------------------------------------------------------------
def jacobian_routes(params: Optional[BirdParams] = None, x_guess=PAPER_GUESS, *,
                    n_segments: int = 4, n_steps: int = 150, tol: float = 1e-9) -> dict:
    """Paper App. A: the same cycle solved with semi-analytical (variational) and with full
    finite-difference Jacobians of the flow; both from ``x_guess``. ``tol`` tight so that the
    multiplier difference measures the Jacobian routes, not the stopping point."""
    out = {}
    for jac in ("variational", "fd"):
        r = solve_cycle(params, x_guess, n_segments=n_segments, n_steps=n_steps, jac=jac, tol=tol)
        out[jac] = r
    dmu = np.max(np.abs(out["variational"].multipliers - out["fd"].multipliers))
    return {"variational": out["variational"], "fd": out["fd"], "max_multiplier_diff": float(dmu)}


def step_refinement(steps: Sequence[int] = (150, 300, 600), params: Optional[BirdParams] = None,
                    x_guess=PAPER_GUESS, *, n_segments: int = 4, tol: float = 1e-9) -> dict:
    """Multipliers under time-step refinement (RK4 steps per period)."""
    sols, guess = [], x_guess
    for n in steps:
        r = solve_cycle(params, guess, n_segments=n_segments, n_steps=int(n), tol=tol)
        sols.append(r)
        guess = r.points if r.success else guess
    mus = np.array([r.multipliers for r in sols])
    changes = [float(np.max(np.abs(mus[i + 1] - mus[i]))) for i in range(len(steps) - 1)]
    return {"steps": [int(r.steps_per_period) for r in sols], "multipliers": mus,
            "changes": changes, "success": all(r.success for r in sols), "solutions": sols}


def authors_monodromy(res, model: BirdModel, n_points: int = 30) -> np.ndarray:
    """The monodromy matrix as the authors' code computes it (spec §11): per shooting segment,
    the variational system integrated from the node state with Ralston's 2-stage RK2 on
    ``linspace(t_k, t_k + τ, n_points)`` (29 steps, whatever the state integrator), then the
    product of the segment Jacobians. All segments are integrated together."""
    S, tau = int(res.n_segments), float(res.T) / int(res.n_segments)
    grids = np.array([np.linspace(tk, tk + tau, n_points) for tk in res.t_nodes])  # (S, n)
    hs = np.diff(grids, axis=1)
    model.prefetch(np.concatenate([grids[:, :-1].ravel(), (grids[:, :-1] + 2.0 / 3.0 * hs).ravel()]))
    x = np.array(res.points, dtype=float)
    J = np.broadcast_to(np.eye(4), (S, 4, 4)).copy()
    for k in range(n_points - 1):
        t, h = grids[:, k], hs[:, k]
        f1, A1 = model.f(t, x), model.dfdx(t, x)
        x2 = x + (2.0 / 3.0) * h[:, None] * f1
        AJ = A1 @ J
        J2 = J + (2.0 / 3.0) * h[:, None, None] * AJ
        t2 = t + (2.0 / 3.0) * h
        f2, A2 = model.f(t2, x2), model.dfdx(t2, x2)
        x = x + h[:, None] * (0.25 * f1 + 0.75 * f2)
        J = J + h[:, None, None] * (0.25 * AJ + 0.75 * (A2 @ J2))
    mono = np.eye(4)
    for s in range(S):
        mono = J[s] @ mono
    return mono


#: The authors' code run unmodified (spec §12), A_sx = 42°, from the paper's guess.
AUTHORS_RUNS = {
    "M=2, t_steps=70": dict(n_segments=1, n_steps=69,
                            multipliers=np.array([1.409, 0.823 + 0.263j, 0.823 - 0.263j, 0.199]),
                            updates=7),
    "M=5, t_steps=38": dict(n_segments=4, n_steps=148,
                            multipliers=np.array([1.410, 0.824 + 0.262j, 0.824 - 0.262j, 0.198]),
                            updates=10),
}


def authors_validation(which: Sequence[str] = ("M=2, t_steps=70",), tol: float = PAPER_TOL) -> dict:
    """Parity mode (:meth:`BirdParams.authors_code`: under-relaxed circulation iteration with
    tolerance 1e-3, the authors' one-sided relative-step stability matrix) with the authors'
    shooting settings, against their code's results of spec §12.

    Two multiplier sets per run: ours (RK4 variational equations on the state grid, the
    monodromy of the discrete flow that was shot) and ``multipliers_rk2_jacobian`` — the same
    converged cycle with the authors' 29-step RK2 Jacobian integrator (:func:`authors_monodromy`).
    """
    out = {}
    for name in which:
        cfg = AUTHORS_RUNS[name]
        r = solve_cycle(BirdParams.authors_code(), PAPER_GUESS, n_segments=cfg["n_segments"],
                        n_steps=cfg["n_steps"], tol=tol)
        mu_rk2 = floquet(authors_monodromy(r, get_model(r.params)), r.T).multipliers
        out[name] = {"result": r, "authors_multipliers": cfg["multipliers"],
                     "authors_updates": cfg["updates"],
                     "multipliers_rk2_jacobian": mu_rk2,
                     "max_diff": float(np.max(np.abs(r.multipliers - cfg["multipliers"]))),
                     "max_diff_rk2_jacobian": float(np.max(np.abs(mu_rk2 - cfg["multipliers"])))}
    return out


# ---------------------------------------------------------------------------------------------
# trim cycle for the environments
# ---------------------------------------------------------------------------------------------
def bird_trim_cycle(params: Optional[BirdParams] = None, n_steps: int = 160, *,
                    tol: float = 1e-9, A_guess_deg: float = 43.4):
    """The level-flight limit cycle (A_sx = A_sx*, W̄_ff = 0) as a :class:`flapenv.cycles.TrimCycle`
    on a grid of exactly ``n_steps`` RK4 steps per period (4 shooting segments; the environment
    steps on this grid).

    Inputs: ``{"A_sx": A_sx* [rad], "r_sh_z": shoulder z_w offset [m]}``.
    """
    from flapenv.cycles import TrimCycle

    if integer("n_steps", n_steps, lo=4) % 4:
        raise ValueError(f"n_steps must be a positive multiple of 4 (4 shooting segments), got {n_steps!r}")
    base = BirdParams() if params is None else params
    res = level_flight(base, A_guess_deg, n_segments=4, n_steps=int(n_steps), tol=tol)
    if not res.success:
        raise RuntimeError(f"bird level-flight trim did not converge: {res.message}")
    p = res.params
    from flapenv.cycles import params_record

    meta = {
        "source": "flapenv.studies.bird.bird_trim_cycle (level flight, paper eqs. 23-24)",
        "params": params_record(p),  # the solved amplitude included (flapenv.trimming.trim_key)
        "A_sx_deg": res.A_sx_deg, "mean_W_ff": res.mean_W_ff,
        "mean_U_ff": res.summary["mean_U_ff"], "SM": p.SM, "r_sh_z": p.r_sh_z,
        "circulation": p.aero.circulation, "jacobian": p.aero.jacobian, "tol": tol,
        "lm_lam0": LM_LAM0, "lm_nu": LM_NU, "x_guess": PAPER_GUESS.tolist(),
        "state": ["u [m/s]", "w [m/s]", "q [rad/s]", "theta [rad]"],
    }
    return TrimCycle.from_shooting("bird", res, {"A_sx": res.A_sx, "r_sh_z": p.r_sh_z}, meta,
                                   n_nodes=int(n_steps))


def bird_amplitude_cycle(amplitude_deg: float, params: Optional[BirdParams] = None, n_steps: int = 160, *,
                         x_guess=None, tol: float = 1e-9):
    """The limit cycle at the fixed flapping amplitude ``amplitude_deg`` [deg] (a point of the
    amplitude family of :func:`amplitude_sweep`: above A_sx* the bird climbs, below it descends)
    as a :class:`flapenv.cycles.TrimCycle` on a grid of ``n_steps`` RK4 steps per period, 4
    shooting segments, solved to ``max|E| < tol`` from ``x_guess`` (the level cycle's first node
    is a good one: the family is smooth, a step of 2-3 degrees converges in 5-7 LM iterations).

    Inputs ``{"A_sx": [rad], "r_sh_z": [m]}``; ``meta`` records the mean climb rate
    ``mean_W_ff`` [m/s, up] and the path angle [deg] besides the parameters.
    """
    from flapenv.cycles import TrimCycle, params_record

    if integer("n_steps", n_steps, lo=4) % 4:
        raise ValueError(f"n_steps must be a positive multiple of 4 (4 shooting segments), got {n_steps!r}")
    amplitude_deg = number("amplitude_deg", amplitude_deg, lo=30.0, hi=60.0, unit="degrees")
    p = (BirdParams() if params is None else params).with_amplitude(float(amplitude_deg))
    guess = PAPER_GUESS if x_guess is None else x_guess
    res = solve_cycle(p, guess, n_segments=4, n_steps=int(n_steps), tol=tol, lam0=1e-3)
    if not res.success:
        raise RuntimeError(f"bird cycle at A_sx = {amplitude_deg} deg did not converge: {res.message}")
    sm = res.summary
    meta = {
        "source": "flapenv.studies.bird.bird_amplitude_cycle (fixed amplitude, paper section 4.2)",
        "params": params_record(p), "A_sx_deg": float(amplitude_deg), "mean_W_ff": sm["mean_W_ff"],
        "mean_U_ff": sm["mean_U_ff"], "path_angle_deg": sm["path_angle_deg"], "SM": p.SM, "r_sh_z": p.r_sh_z,
        "circulation": p.aero.circulation, "jacobian": p.aero.jacobian, "tol": tol, "lm_lam0": 1e-3,
        "lm_nu": LM_NU, "x_guess": np.asarray(guess, float).tolist(),
        "state": ["u [m/s]", "w [m/s]", "q [rad/s]", "theta [rad]"],
    }
    return TrimCycle.from_shooting("bird", res, {"A_sx": math.radians(float(amplitude_deg)), "r_sh_z": p.r_sh_z},
                                   meta, n_nodes=int(n_steps))


def __getattr__(name):
    if name == "FusedField":  # the bird-only field adapter, now the one flier adapter
        import warnings

        warnings.warn("flapenv.studies.bird.FusedField is deprecated; use "
                      "flapenv.models.protocol.FlierField", DeprecationWarning, stacklevel=2)
        return FlierField
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
