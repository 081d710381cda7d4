"""Multiple shooting for periodic orbits of T-periodic non-autonomous systems.

The periodic orbit ``x(t + T) = x(t)`` of ``ẋ = f(t, x, p)`` is split at ``S`` equally spaced
nodes ``t_k = t0 + kT/S``; the unknowns are the node states ``x_0 … x_{S−1}`` and optionally a
few free parameters ``θ`` (with ``p = make_p(θ)``), the equations are the continuity conditions
``φ_k(x_k) − x_{k+1} = 0`` (``x_S ≡ x_0``) plus as many extra scalar conditions as there are
free parameters (a cycle mean equals a target, a component is fixed at a node, …). This is the
scheme of seed 000 eq. (16) with the duplicated end point eliminated: the paper's "M points"
are ``S = M − 1`` segments here.

The system is solved by Levenberg–Marquardt with Marquardt's diagonal scaling and an adaptive
damping ``λ`` (seed 000 eq. 18 / Algorithm 1; a step is accepted only if it lowers the residual
norm, otherwise ``λ`` grows and the step is recomputed with the same Jacobian). All segments,
and all finite-difference columns, are integrated in one batched call per RK4 stage.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Union

import numpy as np
from scipy.optimize import OptimizeResult

from .floquet import check_period, floquet
from .integrate import Flow, check_state, check_steps, fd_param_sensitivity, fd_stm, rk4, rk4_variational

__all__ = ["MeanCondition", "FixedCondition", "ShootingResult", "shoot"]


@dataclass(frozen=True)
class MeanCondition:
    """Extra equation ``(1/T) ∫₀ᵀ g(t, x(t)) dt = target`` over the cycle.

    Parameters
    ----------
    g : int or callable
        A state index (mean of that component) or a batched scalar function
        ``g(t, x) -> (...)``; its gradient is taken by central differences unless ``grad``
        (``grad(t, x) -> (..., n)``) is given.
    target : float
    scale : float
        Typical size of ``g`` (the residual is divided by it).
    """

    g: Union[int, Callable]
    target: float = 0.0
    scale: float = 1.0
    grad: Optional[Callable] = None

    def values(self, t, x):
        if isinstance(self.g, (int, np.integer)):
            return x[..., self.g]
        return np.asarray(self.g(t, x), dtype=float)

    def gradient(self, t, x):
        if isinstance(self.g, (int, np.integer)):
            out = np.zeros(x.shape)
            out[..., self.g] = 1.0
            return out
        if self.grad is not None:
            return np.asarray(self.grad(t, x), dtype=float)
        n = x.shape[-1]
        h = 1e-6 * (1.0 + np.abs(x))
        eye = np.eye(n)
        xp = x[..., None, :] + h[..., None, :] * eye
        xm = x[..., None, :] - h[..., None, :] * eye
        te = np.asarray(t)[..., None]
        return (self.values(te, xp) - self.values(te, xm)) / (2.0 * h)


@dataclass(frozen=True)
class FixedCondition:
    """Extra equation ``x_node[index] = value`` (a component fixed at a shooting node)."""

    index: int
    value: float = 0.0
    node: int = 0
    scale: float = 1.0


class ShootingResult(OptimizeResult):
    """Result of :func:`shoot` (an :class:`scipy.optimize.OptimizeResult`).

    Attributes
    ----------
    success : bool
        ``max |E| < tol`` was reached.
    status : int
        0 converged, 1 iteration limit, 2 no step could reduce the residual, 3 non-finite
        (at the initial guess, or while filling the nodes from an ``(n,)`` guess).
    message : str
    nit, njev : int
        Accepted LM steps and Jacobian evaluations.
    residual_history : ndarray
        ``max |E|`` (scaled) at the start and after every accepted step.
    lam_history : ndarray
        Damping λ used for each accepted step.
    points : ndarray, shape (S, n)
        Node states; ``x0 = points[0]`` is the orbit at ``t0``.
    theta : ndarray or None
        Free parameters; ``p`` the parameter object they give.
    t_nodes : ndarray, shape (S,)
    t, x : ndarray
        The cycle on the RK4 grid, shapes ``(S m + 1,)`` and ``(S m + 1, n)``.
    stm : ndarray, shape (S m + 1, n, n)
        ``Φ(t, t0)`` along the cycle (for transporting Floquet vectors).
    segment_jacobians : ndarray, shape (S, n, n)
    monodromy : ndarray, shape (n, n)
        ``J_{S−1} ⋯ J_0`` (seed 000 eq. 19).
    floquet : FloquetResult
        Multipliers, exponents, eigenvectors, doubling times, Liouville diagnostic.
    multipliers : ndarray
    condition_values : ndarray
        Values of the extra conditions (means, fixed components) on the final cycle.
    steps_per_period : int
        Total RK4 steps over the period actually used (``S · m``).
    linear_solver : str
        ``"dense"`` or ``"sparse"``: how the LM steps were solved.
    """


def _state_eps(x):
    return 1e-5 * (1.0 + np.abs(x))


def _fd_aug(F, t0, y0, t1, m, eps):
    """Central-difference state-transition matrices of the augmented system ``[x, θ]`` (θ
    constant), all columns of all segments in one batched integration."""
    S, na = y0.shape
    eye = np.eye(na)
    pert = eps[:, None, :] * eye
    stacked = np.concatenate([y0[:, None, :], y0[:, None, :] + pert, y0[:, None, :] - pert], axis=1)
    fl = rk4(F, t0[:, None], stacked, t1[:, None], m, None, trajectory=True)
    def split(y):
        d = (y[..., 1 : na + 1, :] - y[..., na + 1 :, :]) / (2.0 * eps[..., :, None])
        return y[..., 0, :], np.swapaxes(d, -1, -2)
    xe, J = split(fl.x)
    xs, Js = split(fl.xs)
    return xe, J, fl.t[..., 0], xs, Js


def _initial_points(f, x_guess, t_nodes, tau, m, p, S, n):
    """Node states from the guess: ``(S, n)`` as given, or ``(n,)`` integrated node to node.

    Returns ``(points, message)``; ``message`` is not None when the vector field turned
    non-finite while filling the nodes (the solver then reports it instead of raising).
    """
    xg = check_state(x_guess, "x_guess")
    if xg.ndim == 1:
        pts = np.full((S, xg.size), np.nan)
        pts[0] = xg
        for k in range(1, S):
            with np.errstate(over="ignore", invalid="ignore"):
                pts[k] = rk4(f, t_nodes[k - 1], pts[k - 1], t_nodes[k - 1] + tau, m, p).x
            if not np.all(np.isfinite(pts[k])):
                return pts, (
                    f"the vector field turned non-finite while filling the nodes from the (n,) guess: "
                    f"integrating segment {k - 1} (t = {t_nodes[k - 1]:.6g} to {t_nodes[k - 1] + tau:.6g}) "
                    f"gives a non-finite state"
                )
        return pts, None
    if xg.shape != (S, n):
        raise ValueError(f"x_guess must have shape (n,) or ({S}, n), got {xg.shape}")
    return xg.copy(), None


#: ``linear_solver="auto"`` uses the dense least-squares step up to this many unknowns
#: (``S·n + k``) and the sparse one above it.
DENSE_MAX_UNKNOWNS = 256


def _lm_step_dense(J, R, lam, dscale):
    """Damped Gauss–Newton step ``min |J dz + R|² + λ |D dz|²`` by dense least squares (QR)."""
    A = np.vstack([J, math.sqrt(lam) * np.diag(dscale)])
    b = np.concatenate([-R, np.zeros(J.shape[1])])
    return np.linalg.lstsq(A, b, rcond=None)[0]


def _lm_step_sparse(J, R, lam, dscale):
    """The same step from the sparse augmented (KKT) system

    ``[[I, −J], [Jᵀ, λ D²]] [r; dz] = [R; 0]``  (``r = J dz + R``, ``Jᵀ r + λ D² dz = 0``),

    factorised by SuperLU. It keeps the conditioning of ``J`` (the normal equations would square
    it) and the block-bidiagonal (cyclic) sparsity of the multiple-shooting Jacobian, so a step
    costs O(S) instead of the O(S³) of the dense QR.
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    M, K = J.shape
    A = sp.bmat([[sp.identity(M, format="csc"), -J], [J.T, sp.diags(lam * dscale**2)]], format="csc")
    rhs = np.concatenate([R, np.zeros(K)])
    try:
        sol = splu(A).solve(rhs)
    except RuntimeError:  # exactly singular (λ = 0 with a rank-deficient J)
        return np.full(K, np.nan)
    return sol[M:]


def shoot(
    f: Callable,
    T,
    x_guess,
    p=None,
    *,
    n_segments: int = 4,
    n_steps: int = 200,
    dfdx: Optional[Callable] = None,
    jac: Optional[str] = None,
    theta0=None,
    make_p: Optional[Callable] = None,
    conditions: Sequence = (),
    scale=None,
    theta_scale=None,
    tol: float = 1e-8,
    max_iter: int = 50,
    lam0: float = 1e-3,
    nu: float = 10.0,
    t0: float = 0.0,
    eps=None,
    theta_eps=None,
    batched_theta: bool = False,
    callback: Optional[Callable] = None,
    linear_solver: str = "auto",
) -> ShootingResult:
    """Find a T-periodic orbit by multiple shooting and Levenberg–Marquardt.

    Parameters
    ----------
    f : callable
        Batched vector field ``f(t, x, p)``.
    T : float
        Period of the forcing, and of the orbit sought.
    x_guess : array_like, shape (n,) or (S, n)
        A guess of the orbit at ``t0`` (the other nodes are then filled by integrating it, as in
        seed 000), or guesses at every node.
    p : object
        Parameters when there are no free parameters.
    n_segments : int
        Number of shooting segments ``S >= 1`` (``S = 1``: single shooting).
    n_steps : int
        RK4 steps per period; each segment takes ``ceil(n_steps / S)``.
    dfdx : callable, optional
        Jacobian ``∂f/∂x``; enables the variational ("semi-analytical") route.
    jac : {"variational", "fd"}, optional
        Default ``"variational"`` when ``dfdx`` is given, else ``"fd"`` (central differences of
        the flow, all columns batched).
    theta0, make_p : array_like and callable, optional
        Free parameters and the map ``θ -> p``. Their sensitivities are taken by central
        differences of the flow. Needs ``len(conditions) == len(theta0)`` for a square system
        (more conditions give a least-squares problem).
    conditions : sequence of MeanCondition / FixedCondition
    scale : array_like, shape (n,), optional
        Typical size of each state component; residuals and the tolerance are measured in it.
    theta_scale : array_like, optional
        Typical size of each free parameter (only for step sizes).
    tol : float
        Convergence when ``max |E| < tol`` (``E`` scaled).
    max_iter : int
        Maximum number of accepted LM steps.
    lam0, nu : float
        Initial damping and its adaptation factor.
    t0 : float
        Time of the first node.
    eps, theta_eps : optional
        Finite-difference steps for the state (``jac="fd"``) and the free parameters.
    batched_theta : bool
        Declare that ``make_p`` accepts ``θ`` of shape ``(..., k)`` and that ``f`` broadcasts the
        resulting parameters against the batch. With ``jac="fd"`` the state and parameter
        columns are then integrated together in one batched call (the free parameters ride
        along as constant extra states) instead of two extra integrations per parameter.
    callback : callable, optional
        ``callback(iteration, points, theta, max_abs_residual)`` after each accepted step.
    linear_solver : {"auto", "dense", "sparse"}
        How the Levenberg–Marquardt step is solved. ``"dense"``: least squares (QR) on the
        stacked ``[J; √λ D]``, O((S n)³) per step; ``"sparse"``: the Jacobian is kept as a
        sparse matrix (S diagonal blocks ``Φ_k``, S identity blocks on the cyclic
        super-diagonal, plus the condition rows and parameter columns) and the step solved from
        the sparse augmented system, O(S) per step (``n_segments = 1000`` in well under a
        second per iteration on a 2-state field). ``"auto"`` (default): dense up to
        :data:`DENSE_MAX_UNKNOWNS` unknowns ``S·n + k``, sparse above; the two agree to
        round-off.

    Returns
    -------
    ShootingResult
        Never raises on non-convergence: check ``success`` and ``message``.
    """
    T = check_period(T)
    S = check_steps(n_segments, "n_segments")
    n_steps = check_steps(n_steps)
    max_iter = check_steps(max_iter, "max_iter")
    if not (tol > 0):
        raise ValueError(f"tol must be > 0, got {tol}")
    if not (lam0 >= 0) or not (nu > 1):
        raise ValueError(f"lam0 must be >= 0 and nu > 1, got lam0={lam0}, nu={nu}")
    if jac is None:
        jac = "variational" if dfdx is not None else "fd"
    if jac not in ("variational", "fd"):
        raise ValueError(f"jac must be 'variational' or 'fd', got {jac!r}")
    if jac == "variational" and dfdx is None:
        raise ValueError("jac='variational' needs dfdx")
    if linear_solver not in ("auto", "dense", "sparse"):
        raise ValueError(f"linear_solver must be 'auto', 'dense' or 'sparse', got {linear_solver!r}")

    free = theta0 is not None
    if free:
        if make_p is None:
            raise ValueError("make_p is required with theta0")
        th0 = np.atleast_1d(np.asarray(theta0, dtype=float))
        if th0.ndim != 1 or not np.all(np.isfinite(th0)):
            raise ValueError("theta0 must be a finite 1-D array")
        k = th0.size
        p = make_p(th0)
    else:
        th0 = np.zeros(0)
        k = 0
    conditions = tuple(conditions)
    for c in conditions:
        if not isinstance(c, (MeanCondition, FixedCondition)):
            raise TypeError(f"conditions must be MeanCondition or FixedCondition, got {type(c).__name__}")
    c_count = len(conditions)
    if c_count < k:
        raise ValueError(f"{k} free parameter(s) need at least {k} extra condition(s), got {c_count}")
    need_traj = any(isinstance(c, MeanCondition) for c in conditions)

    m = math.ceil(n_steps / S)
    tau = T / S
    t_nodes = t0 + tau * np.arange(S)
    x_probe = check_state(x_guess, "x_guess")
    n = x_probe.shape[-1]
    for c in conditions:
        if isinstance(c, FixedCondition) and not (0 <= c.index < n and 0 <= c.node < S):
            raise ValueError(f"FixedCondition index must be in [0, {n}) and node in [0, {S})")
        if isinstance(c, MeanCondition) and isinstance(c.g, (int, np.integer)) and not 0 <= c.g < n:
            raise ValueError(f"MeanCondition index must be in [0, {n})")
    sc = np.ones(n) if scale is None else np.broadcast_to(np.asarray(scale, float), (n,)).copy()
    if not np.all(sc > 0):
        raise ValueError("scale must be positive")
    tsc = np.ones(k) if theta_scale is None else np.broadcast_to(np.asarray(theta_scale, float), (k,))
    th_eps = 1e-6 * np.maximum(np.abs(th0), tsc) if theta_eps is None else theta_eps

    sparse = linear_solver == "sparse" or (linear_solver == "auto" and S * n + k > DENSE_MAX_UNKNOWNS)
    pts, fill_message = _initial_points(f, x_guess, t_nodes, tau, m, p, S, n)
    if fill_message is not None:
        return ShootingResult(
            success=False, status=3, message=fill_message, nit=0, njev=0,
            residual_history=np.array([np.inf]), lam_history=np.zeros(0), points=pts, x0=pts[0].copy(),
            theta=th0.copy() if free else None, p=p, t_nodes=t_nodes, T=T,
            condition_values=np.full(len(conditions), np.nan), steps_per_period=S * m, n_segments=S, jac=jac,
            linear_solver="sparse" if sparse else "dense",
        )
    nxt = np.roll(np.arange(S), -1)
    csc = np.array([c.scale for c in conditions], dtype=float)

    def augmented(t, y, _):
        dy = np.zeros(y.shape)
        dy[..., :n] = f(t, y[..., :n], make_p(y[..., n:]))
        return dy

    fused = free and batched_theta and jac == "fd"

    def evaluate(points, theta, with_jac):
        # overflow on the way to a non-finite residual is not an error here: the caller checks
        # finiteness and reports it (status 3) or rejects the step
        with np.errstate(over="ignore", invalid="ignore"):
            return _evaluate(points, theta, with_jac)

    def _evaluate(points, theta, with_jac):
        pp = make_p(theta) if free else p
        t_end = t_nodes + tau
        sens = None
        if with_jac and fused:
            y0 = np.concatenate([points, np.broadcast_to(theta, (S, k))], axis=-1)
            e = np.concatenate([_state_eps(points) if eps is None else np.broadcast_to(eps, (S, n)), np.broadcast_to(th_eps, (S, k))], -1)
            xe, Ja, ta, xsa, Jsa = _fd_aug(augmented, t_nodes, y0, t_end, m, e)
            fl = Flow(x=xe[:, :n], stm=Ja[:, :n, :n], t=ta, xs=xsa[..., :n], stms=Jsa[..., :n, :n])
            sens = Flow(x=fl.x, dxdp=Ja[:, :n, n:], stms=Jsa[..., :n, n:])
        elif with_jac and jac == "variational":
            fl = rk4_variational(f, dfdx, t_nodes, points, t_end, m, pp, trajectory=True)
        elif with_jac:
            fl = fd_stm(f, t_nodes, points, t_end, m, pp, eps=eps, trajectory=True)
        else:
            fl = rk4(f, t_nodes, points, t_end, m, pp, trajectory=need_traj)
        cont = (fl.x - points[nxt]) / sc
        cvals = np.zeros(c_count)
        h = tau / m
        for i, c in enumerate(conditions):
            if isinstance(c, FixedCondition):
                cvals[i] = points[c.node, c.index]
            else:
                cvals[i] = np.sum(c.values(fl.t[:-1], fl.xs[:-1])) * h / T
        targets = np.array([c.value if isinstance(c, FixedCondition) else c.target for c in conditions])
        R = np.concatenate([cont.ravel(), (cvals - targets) / csc]) if c_count else cont.ravel()
        if not with_jac:
            return R, fl, cvals, None
        # Jacobian with respect to the scaled unknowns z = [points / sc, theta / tsc].
        N = S * n
        if free and sens is None:
            sens = fd_param_sensitivity(
                f, t_nodes, points, t_end, m, theta, make_p, eps=th_eps, trajectory=need_traj
            )
        if sparse:
            return R, fl, cvals, _sparse_jacobian(fl, sens, points, theta)
        J = np.zeros((N + c_count, N + k))
        for s in range(S):
            rows = slice(s * n, (s + 1) * n)
            J[rows, s * n : (s + 1) * n] += fl.stm[s] * sc[None, :] / sc[:, None]
            d = nxt[s]
            J[rows, d * n : (d + 1) * n] -= np.eye(n)
        for i, c in enumerate(conditions):
            r = N + i
            if isinstance(c, FixedCondition):
                J[r, c.node * n + c.index] = sc[c.index] / c.scale
            else:
                grad = c.gradient(fl.t[:-1], fl.xs[:-1])  # (m, S, n)
                dmean = np.einsum("jsn,jsnk->sk", grad, fl.stms[:-1]) * h / T
                J[r, :N] = (dmean * sc[None, :]).ravel() / c.scale
        if free:
            J[:N, N:] = (sens.dxdp / sc[None, :, None]).reshape(N, k) * tsc[None, :]
            for i, c in enumerate(conditions):
                if isinstance(c, MeanCondition):
                    grad = c.gradient(fl.t[:-1], fl.xs[:-1])
                    dm = np.einsum("jsn,jsnk->k", grad, sens.stms[:-1]) * h / T
                    J[N + i, N:] = dm * tsc / c.scale
        return R, fl, cvals, J

    def _sparse_jacobian(fl, sens, points, theta):
        """The Jacobian above as a CSR matrix: the same entries, built blockwise (no S loop)."""
        import scipy.sparse as sp

        N = S * n
        h = tau / m
        ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        base = np.arange(S)[:, None, None] * n
        rows = [(base + ii).ravel(), (np.arange(S)[:, None] * n + np.arange(n)).ravel()]
        cols = [(base + jj).ravel(), (nxt[:, None] * n + np.arange(n)).ravel()]
        vals = [(fl.stm * sc[None, None, :] / sc[None, :, None]).ravel(), -np.ones(N)]
        for i, c in enumerate(conditions):
            if isinstance(c, FixedCondition):
                rows.append(np.array([N + i]))
                cols.append(np.array([c.node * n + c.index]))
                vals.append(np.array([sc[c.index] / c.scale]))
            else:
                grad = c.gradient(fl.t[:-1], fl.xs[:-1])
                dmean = np.einsum("jsn,jsnk->sk", grad, fl.stms[:-1]) * h / T
                rows.append(np.full(N, N + i))
                cols.append(np.arange(N))
                vals.append((dmean * sc[None, :]).ravel() / c.scale)
        if free:
            rows.append(np.repeat(np.arange(N), k))
            cols.append(np.tile(N + np.arange(k), N))
            vals.append(((sens.dxdp / sc[None, :, None]).reshape(N, k) * tsc[None, :]).ravel())
            for i, c in enumerate(conditions):
                if isinstance(c, MeanCondition):
                    grad = c.gradient(fl.t[:-1], fl.xs[:-1])
                    dm = np.einsum("jsn,jsnk->k", grad, sens.stms[:-1]) * h / T
                    rows.append(np.full(k, N + i))
                    cols.append(N + np.arange(k))
                    vals.append(dm * tsc / c.scale)
        # duplicates (S = 1: Φ − I on one block) are summed by the COO -> CSR conversion
        return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(N + c_count, N + k)).tocsr()

    def finite(R, J):
        Jd = J.data if sparse else J
        return bool(np.all(np.isfinite(R)) and np.all(np.isfinite(Jd)))

    theta = th0.copy()
    lam = float(lam0)
    status, message = 1, f"iteration limit ({max_iter}) reached"
    R, fl, cvals, J = evaluate(pts, theta, True)
    if not finite(R, J):
        status, message = 3, "non-finite residual or Jacobian at the initial guess"
    hist = [float(np.max(np.abs(R)))]
    lams = []
    nit, njev = 0, 1
    while status != 3:
        if hist[-1] < tol:
            status, message = 0, f"converged: max|E| = {hist[-1]:.3e} < tol = {tol:.1e}"
            break
        if nit >= max_iter:
            break
        if sparse:
            djj = np.asarray(J.multiply(J).sum(axis=0)).ravel()
        else:
            djj = np.diag(J.T @ J)
        dscale = np.sqrt(np.maximum(djj, 1e-30 * max(1.0, np.max(djj))))
        norm0 = np.linalg.norm(R)
        accepted = False
        for _ in range(30):
            dz = (_lm_step_sparse if sparse else _lm_step_dense)(J, R, lam, dscale)
            new_pts = pts + (dz[: S * n].reshape(S, n) * sc[None, :])
            new_theta = theta + dz[S * n :] * tsc
            try:
                ok = bool(np.all(np.isfinite(dz)))
                if ok:
                    njev += 1
                    Rn, fln, cvn, Jn = evaluate(new_pts, new_theta, True)
                    ok = finite(Rn, Jn)
            except (FloatingPointError, ValueError, np.linalg.LinAlgError):
                ok = False
            if ok and np.linalg.norm(Rn) < norm0:
                lams.append(lam)
                lam = lam / nu
                accepted = True
                break
            lam = max(lam * nu, 1e-12)
        if not accepted:
            status, message = 2, f"no Levenberg–Marquardt step reduces the residual (λ = {lam:.1e})"
            break
        pts, theta, R, fl, cvals, J = new_pts, new_theta, Rn, fln, cvn, Jn
        nit += 1
        hist.append(float(np.max(np.abs(R))))
        if callback is not None:
            callback(nit, pts, theta if free else None, hist[-1])

    res = ShootingResult(
        success=status == 0,
        status=status,
        message=message,
        nit=nit,
        njev=njev,
        residual_history=np.array(hist),
        lam_history=np.array(lams),
        points=pts,
        x0=pts[0].copy(),
        theta=theta if free else None,
        p=make_p(theta) if free else p,
        t_nodes=t_nodes,
        T=T,
        condition_values=cvals,
        steps_per_period=S * m,
        n_segments=S,
        jac=jac,
        linear_solver="sparse" if sparse else "dense",
    )
    if status == 3:
        return res
    segJ = fl.stm
    mono = np.eye(n)
    cum = [np.eye(n)]
    for s in range(S):
        mono = segJ[s] @ mono
        cum.append(mono)
    tr = float(np.sum(fl.trace_integral)) if fl.trace_integral is not None else None
    res.segment_jacobians = segJ
    res.monodromy = mono
    res.floquet = floquet(mono, T, trace_integral=tr)
    res.multipliers = res.floquet.multipliers
    # the cycle on the RK4 grid, with Φ(t, t0) at every node
    ts = np.concatenate([fl.t[:-1, s] for s in range(S)] + [np.array([t0 + T])])
    xs = np.concatenate([fl.xs[:-1, s] for s in range(S)] + [fl.x[-1:]])
    stms = np.concatenate([fl.stms[:-1, s] @ cum[s] for s in range(S)] + [mono[None]])
    res.t, res.x, res.stm = ts, xs, stms
    return res
