"""Fixed-step integration of batched vector fields and their state-transition matrices.

A vector field is ``f(t, x, p) -> dx/dt`` with ``x`` shaped ``(..., n)`` and ``t`` a float or an
array broadcastable to ``x.shape[:-1]``. Every routine here integrates the whole batch in one
call per Runge–Kutta stage, so shooting segments, finite-difference columns and many
independent trajectories cost one vector-field evaluation each per stage.

The papers this project reproduces use the classical fourth-order Runge–Kutta scheme with a
fixed number of steps per period; so does everything here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

__all__ = [
    "Flow",
    "rk4",
    "rk4_variational",
    "fd_stm",
    "fd_param_sensitivity",
    "check_state",
    "check_steps",
]


def check_state(x, name="x0", n=None):
    """Return ``x`` as a float array of shape ``(..., n)``; raise on bad shape or non-finite."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be an array of real numbers, got {type(x).__name__}") from exc
    if arr.ndim == 0:
        raise ValueError(f"{name} must have shape (..., n) with n >= 1, got a scalar")
    if arr.shape[-1] < 1:
        raise ValueError(f"{name} must have at least one state component (shape {arr.shape})")
    if n is not None and arr.shape[-1] != n:
        raise ValueError(f"{name} must have last dimension {n}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (contains NaN or inf)")
    return arr


def check_steps(n_steps, name="n_steps"):
    """Validate a step count: an integer >= 1."""
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)):
        raise TypeError(f"{name} must be an integer >= 1, got {n_steps!r}")
    if n_steps < 1:
        raise ValueError(f"{name} must be >= 1, got {n_steps}")
    return int(n_steps)


def _times(t0, t1, batch_shape, name="t1"):
    t0 = np.asarray(t0, dtype=float)
    t1 = np.asarray(t1, dtype=float)
    if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(t1))):
        raise ValueError("t0 and t1 must be finite")
    try:
        np.broadcast_shapes(t0.shape, t1.shape, batch_shape)
    except ValueError as exc:
        raise ValueError(
            f"t0 {t0.shape} and {name} {t1.shape} must broadcast to the batch shape {batch_shape}"
        ) from exc
    return t0, t1


def _call(f, t, x, p):
    dx = f(t, x, p)
    if dx.shape != x.shape:
        raise ValueError(f"vector field returned shape {dx.shape} for states of shape {x.shape}")
    return dx


@dataclass
class Flow:
    """Result of an integration.

    Attributes
    ----------
    x : ndarray, shape (..., n)
        State at the final time.
    stm : ndarray, shape (..., n, n) or None
        State-transition matrix ``∂x(t1)/∂x(t0)``.
    dxdp : ndarray, shape (..., n, k) or None
        Parameter sensitivities ``∂x(t1)/∂p``.
    trace_integral : ndarray, shape (...) or None
        ``∫ tr ∂f/∂x dt`` along the trajectory (RK4 quadrature on the same stages), so that
        Liouville's formula predicts ``det stm = exp(trace_integral)``.
    t : ndarray, shape (n_steps + 1, ...) or None
        Node times, if ``trajectory=True``.
    xs : ndarray, shape (n_steps + 1, ..., n) or None
        States at the nodes, if ``trajectory=True``.
    stms : ndarray, shape (n_steps + 1, ..., n, n) or None
        State-transition matrices at the nodes, if ``trajectory=True`` (variational route).
    """

    x: np.ndarray
    stm: Optional[np.ndarray] = None
    dxdp: Optional[np.ndarray] = None
    trace_integral: Optional[np.ndarray] = None
    t: Optional[np.ndarray] = None
    xs: Optional[np.ndarray] = None
    stms: Optional[np.ndarray] = None


def rk4(f: Callable, t0, x0, t1, n_steps: int, p=None, *, trajectory: bool = False):
    """Integrate ``dx/dt = f(t, x, p)`` with ``n_steps`` classical RK4 steps from ``t0`` to ``t1``.

    Parameters
    ----------
    f : callable
        Batched vector field ``f(t, x, p)``.
    t0, t1 : float or array_like
        Start and end times, broadcastable to ``x0.shape[:-1]`` (each batch member may have its
        own interval; all take ``n_steps`` equal steps).
    x0 : array_like, shape (..., n)
        Initial states.
    n_steps : int
        Number of equal steps (>= 1).
    p : object, optional
        Passed through to ``f``.
    trajectory : bool
        Also return the node times and states.

    Returns
    -------
    Flow
        ``x`` at ``t1``; with ``trajectory=True`` also ``t`` and ``xs``.
    """
    x = check_state(x0)
    n_steps = check_steps(n_steps)
    t0, t1 = _times(t0, t1, x.shape[:-1])
    h = (t1 - t0) / n_steps
    hx = h[..., None]
    if trajectory:
        xs = np.empty((n_steps + 1,) + x.shape)
        xs[0] = x
    for i in range(n_steps):
        t = t0 + i * h
        k1 = _call(f, t, x, p)
        k2 = f(t + 0.5 * h, x + 0.5 * hx * k1, p)
        k3 = f(t + 0.5 * h, x + 0.5 * hx * k2, p)
        k4 = f(t + h, x + hx * k3, p)
        x = x + (hx / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        if trajectory:
            xs[i + 1] = x
    if not trajectory:
        return Flow(x=x)
    ts = t0 + np.arange(n_steps + 1).reshape((-1,) + (1,) * np.ndim(h)) * h
    return Flow(x=x, t=ts, xs=xs)


def rk4_variational(
    f: Callable,
    dfdx: Callable,
    t0,
    x0,
    t1,
    n_steps: int,
    p=None,
    *,
    dfdp: Optional[Callable] = None,
    trajectory: bool = False,
):
    """Integrate the state with its variational equations by RK4 (the "semi-analytical" route).

    Solves ``ẋ = f``, ``Φ̇ = A Φ`` with ``A = ∂f/∂x`` and ``Φ(t0) = I`` on the same RK4 stages,
    optionally ``Ṡ = A S + ∂f/∂p`` with ``S(t0) = 0`` for parameter sensitivities, and the
    Liouville integral ``∫ tr A dt``.

    Parameters
    ----------
    f, dfdx : callable
        Batched vector field and its Jacobian ``dfdx(t, x, p) -> (..., n, n)``.
    t0, x0, t1, n_steps, p
        As in :func:`rk4`.
    dfdp : callable, optional
        ``dfdp(t, x, p) -> (..., n, k)``: derivative of ``f`` with respect to ``k`` parameters.
    trajectory : bool
        Also return node times, states and state-transition matrices.

    Returns
    -------
    Flow
        ``x``, ``stm``, ``trace_integral`` (and ``dxdp``, ``t``, ``xs``, ``stms`` on request).
    """
    x = check_state(x0)
    n_steps = check_steps(n_steps)
    t0, t1 = _times(t0, t1, x.shape[:-1])
    n = x.shape[-1]
    h = (t1 - t0) / n_steps
    hx = h[..., None]
    hm = h[..., None, None]
    bshape = np.broadcast_shapes(x.shape[:-1], h.shape)
    phi = np.broadcast_to(np.eye(n), bshape + (n, n))
    sens = None
    if trajectory:
        xs = np.empty((n_steps + 1,) + bshape + (n,))
        stms = np.empty((n_steps + 1,) + bshape + (n, n))
        xs[0], stms[0] = x, phi

    def jac(t, xx):
        a = dfdx(t, xx, p)
        if a.shape != xx.shape + (n,):
            raise ValueError(f"dfdx returned shape {a.shape}, expected {xx.shape + (n,)}")
        return a

    # One augmented state y = [x, Φ (row-major), ∫tr A] keeps the number of array operations
    # per stage small: the machinery's overhead matters for cheap vector fields.
    y = np.concatenate(
        [np.broadcast_to(x, bshape + (n,)), np.broadcast_to(phi, bshape + (n, n)).reshape(bshape + (n * n,)), np.zeros(bshape + (1,))],
        axis=-1,
    )
    x = y[..., :n]
    nn = n + n * n

    def rhs(t, yy):
        xx = yy[..., :n]
        a = jac(t, xx)
        out = np.empty(yy.shape)
        out[..., :n] = _call(f, t, xx, p)
        out[..., n:nn] = (a @ yy[..., n:nn].reshape(bshape + (n, n))).reshape(bshape + (n * n,))
        out[..., nn] = np.einsum("...ii->...", a)
        return out, a

    h2, h6 = 0.5 * hx, hx / 6.0
    for i in range(n_steps):
        t = t0 + i * h
        tm, te = t + 0.5 * h, t + h
        k1, a1 = rhs(t, y)
        y2 = y + h2 * k1
        k2, a2 = rhs(tm, y2)
        y3 = y + h2 * k2
        k3, a3 = rhs(tm, y3)
        y4 = y + hx * k3
        k4, a4 = rhs(te, y4)
        if dfdp is not None:
            x1, x2, x3, x4 = y[..., :n], y2[..., :n], y3[..., :n], y4[..., :n]
            if sens is None:
                b = dfdp(t, x1, p)
                sens = np.zeros(np.broadcast_shapes(b.shape, bshape + (n, b.shape[-1])))
            s1 = a1 @ sens + dfdp(t, x1, p)
            s2 = a2 @ (sens + 0.5 * hm * s1) + dfdp(tm, x2, p)
            s3 = a3 @ (sens + 0.5 * hm * s2) + dfdp(tm, x3, p)
            s4 = a4 @ (sens + hm * s3) + dfdp(te, x4, p)
            sens = sens + (hm / 6.0) * (s1 + 2.0 * (s2 + s3) + s4)
        y = y + h6 * (k1 + 2.0 * (k2 + k3) + k4)
        if trajectory:
            xs[i + 1], stms[i + 1] = y[..., :n], y[..., n:nn].reshape(bshape + (n, n))
    x = y[..., :n]
    phi = y[..., n:nn].reshape(bshape + (n, n))
    tr = y[..., nn]
    out = Flow(x=x, stm=phi, dxdp=sens, trace_integral=tr)
    if trajectory:
        out.t = t0 + np.arange(n_steps + 1).reshape((-1,) + (1,) * np.ndim(h)) * h
        out.xs, out.stms = xs, stms
    return out


def _fd_steps(x, eps, name="eps"):
    n = x.shape[-1]
    if eps is None:
        return 1e-5 * (1.0 + np.abs(x))
    e = np.asarray(eps, dtype=float)
    if e.shape not in ((), (n,)) or not np.all(e > 0) or not np.all(np.isfinite(e)):
        raise ValueError(f"{name} must be a positive scalar or an array of shape ({n},)")
    return np.broadcast_to(e, x.shape)


def fd_stm(
    f: Callable,
    t0,
    x0,
    t1,
    n_steps: int,
    p=None,
    *,
    eps=None,
    central: bool = True,
    trajectory: bool = False,
):
    """State-transition matrix by finite differences of the RK4 flow (Ducci et al. 2021, App. A).

    All ``2n`` (central) or ``n`` (forward) perturbed trajectories and the reference one are
    stacked into a single batched :func:`rk4` call.

    Parameters
    ----------
    eps : float or array_like, shape (n,), optional
        Perturbation sizes; default ``1e-5 (1 + |x0|)`` per component.
    central : bool
        Central (second-order) or forward differences.
    trajectory : bool
        Also return node states of the reference trajectory and the FD state-transition
        matrices at every node.

    Returns
    -------
    Flow
        ``x`` (reference end state) and ``stm`` (and ``t``, ``xs``, ``stms`` on request).
    """
    x = check_state(x0)
    n = x.shape[-1]
    e = _fd_steps(x, eps)
    eye = np.eye(n)
    pert = e[..., None, :] * eye  # (..., n, n): column j perturbs component j
    cols = [x[..., None, :], x[..., None, :] + pert]
    if central:
        cols.append(x[..., None, :] - pert)
    stacked = np.concatenate(cols, axis=-2)
    t0e = np.asarray(t0, dtype=float)[..., None]
    t1e = np.asarray(t1, dtype=float)[..., None]
    fl = rk4(f, t0e, stacked, t1e, n_steps, p, trajectory=trajectory)

    def split(y):
        ref, plus = y[..., 0, :], y[..., 1 : n + 1, :]
        if central:
            minus = y[..., n + 1 :, :]
            d = (plus - minus) / (2.0 * e[..., :, None])
        else:
            d = (plus - ref[..., None, :]) / e[..., :, None]
        return ref, np.swapaxes(d, -1, -2)  # stm[..., i, j] = ∂x_i/∂x0_j

    xe, stm = split(fl.x)
    out = Flow(x=xe, stm=stm)
    if trajectory:
        refs, stms = split(fl.xs)
        out.t, out.xs, out.stms = fl.t[..., 0], refs, stms
    return out


def fd_param_sensitivity(
    f: Callable,
    t0,
    x0,
    t1,
    n_steps: int,
    theta,
    make_p: Callable,
    *,
    eps=None,
    trajectory: bool = False,
):
    """Sensitivity ``∂x(t1)/∂θ`` of the RK4 flow to parameters by central finite differences.

    The vector field is evaluated with ``p = make_p(θ)``; each parameter costs two batched
    integrations (parameters generally cannot be batched: they may change precomputed
    geometry).

    Returns
    -------
    Flow
        ``x`` at ``make_p(θ)`` and ``dxdp`` of shape ``(..., n, k)``; with ``trajectory=True``,
        ``xs`` and the node sensitivities in ``stms`` (shape ``(n_steps + 1, ..., n, k)``).
    """
    th = np.atleast_1d(np.asarray(theta, dtype=float))
    if th.ndim != 1 or not np.all(np.isfinite(th)):
        raise ValueError("theta must be a finite 1-D array of parameters")
    k = th.size
    e = 1e-6 * (1.0 + np.abs(th)) if eps is None else np.broadcast_to(np.asarray(eps, float), th.shape)
    base = rk4(f, t0, x0, t1, n_steps, make_p(th), trajectory=trajectory)
    cols, tcols = [], []
    for j in range(k):
        d = np.zeros(k)
        d[j] = e[j]
        fp = rk4(f, t0, x0, t1, n_steps, make_p(th + d), trajectory=trajectory)
        fm = rk4(f, t0, x0, t1, n_steps, make_p(th - d), trajectory=trajectory)
        cols.append((fp.x - fm.x) / (2.0 * e[j]))
        if trajectory:
            tcols.append((fp.xs - fm.xs) / (2.0 * e[j]))
    out = Flow(x=base.x, dxdp=np.stack(cols, axis=-1))
    if trajectory:
        out.t, out.xs, out.stms = base.t, base.xs, np.stack(tcols, axis=-1)
    return out
