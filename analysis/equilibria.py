"""Equilibria and linearisations of averaged fields with inputs.

An averaged field ``f̄(x, u)`` (e.g. from :mod:`analysis.averaging`) has equilibria where
``f̄(x, u) = 0`` with some inputs free (:func:`averaged_equilibrium`, the averaged trim of a
flapping flier), and a linear model ``δẋ = A δx + B δu`` there (:func:`linearize`). Both take
batched callables and stack every finite-difference perturbation into one call.
"""

from __future__ import annotations

from typing import Callable, Mapping, Optional

import numpy as np
from scipy.optimize import OptimizeResult, least_squares

from ._checks import check_callable, check_positive
from .integrate import check_state

__all__ = ["averaged_equilibrium", "linearize"]


def _as_inputs(u, name):
    if u is None:
        return np.zeros(0)
    arr = np.asarray(u, dtype=float)
    if arr.ndim == 0:
        arr = arr[None]
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _indices(idx, size, name):
    if idx is None:
        return np.arange(size)
    arr = np.atleast_1d(np.asarray(idx))
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"{name} must be a sequence of integer indices")
    arr = arr.astype(int)
    if np.any(arr < -size) or np.any(arr >= size):
        raise ValueError(f"{name} must contain indices in [0, {size}), got {arr.tolist()}")
    arr = np.mod(arr, size)
    if len(set(arr.tolist())) != arr.size:
        raise ValueError(f"{name} contains repeated indices")
    return arr


def _fd_steps(z, eps, size, name="eps"):
    if eps is None:
        # Central differences: truncation ~h², rounding ~ε/h, balanced at h ~ ε^(1/3).
        return np.cbrt(np.finfo(float).eps) * (1.0 + np.abs(z))
    e = np.asarray(eps, dtype=float)
    if e.shape not in ((), (size,)) or not np.all(np.isfinite(e)) or not np.all(e > 0):
        raise ValueError(f"{name} must be a positive scalar or an array of shape ({size},)")
    return np.broadcast_to(e, z.shape)


def _central_jacobian(func, z, h, cols=None):
    """Central-difference Jacobian of ``func(z) -> (..., r)`` at ``z (..., k)``.

    Only the columns ``cols`` (default all) are formed; all ``2 len(cols)`` perturbed points go
    through one batched call of ``func``. Returns shape ``(..., r, len(cols))``.
    """
    k = z.shape[-1]
    cols = np.arange(k) if cols is None else np.asarray(cols, dtype=int)
    c = cols.size
    hc = h[..., cols]
    pert = hc[..., :, None] * np.eye(k)[cols]  # (..., c, k): row j perturbs component cols[j]
    zs = np.concatenate([z[..., None, :] + pert, z[..., None, :] - pert], axis=-2)
    vals = np.asarray(func(zs), dtype=float)
    d = (vals[..., :c, :] - vals[..., c:, :]) / (2.0 * hc[..., :, None])
    return np.swapaxes(d, -1, -2)


def linearize(fbar: Callable, x, u=None, *, eps=None, dfdx=None, dfdu=None):
    """Jacobians ``A = ∂f̄/∂x`` and ``B = ∂f̄/∂u`` of an averaged field ``f̄(x, u)``.

    By central differences with all ``2(n + m)`` perturbed (state, input) pairs stacked into a
    single batched call of ``fbar``; or exactly, for whichever of ``dfdx``/``dfdu`` is given.

    Parameters
    ----------
    fbar : callable
        Batched ``fbar(x, u) -> (..., r)`` with ``x (..., n)``, ``u (..., m)``.
    x : array_like, shape (..., n)
        Linearisation state(s).
    u : array_like, shape (..., m), optional
        Inputs (``None`` for none, ``m = 0``).
    eps : float or array_like, shape (n + m,), optional
        Absolute steps for the components of ``(x, u)``. Default ``ε^(1/3) (1 + |z_i|)`` with
        ``ε`` the machine epsilon (≈ 6e-6 (1 + |z_i|)), which balances the O(h²) truncation and
        O(ε/h) rounding errors of central differences for O(1)-scaled quantities; pass
        component-wise steps for badly scaled states (e.g. fast rates).
    dfdx, dfdu : callable, optional
        Exact Jacobians ``dfdx(x, u) -> (..., r, n)``, ``dfdu(x, u) -> (..., r, m)``.

    Returns
    -------
    A : ndarray, shape (..., r, n)
    B : ndarray, shape (..., r, m)
    """
    check_callable(fbar, "fbar")
    x = check_state(x, "x")
    u = _as_inputs(u, "u")
    n, m = x.shape[-1], u.shape[-1]
    bshape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    x = np.broadcast_to(x, bshape + (n,))
    u = np.broadcast_to(u, bshape + (m,))
    if dfdx is not None:
        check_callable(dfdx, "dfdx")
    if dfdu is not None:
        check_callable(dfdu, "dfdu")
    A = None if dfdx is None else np.asarray(dfdx(x, u), dtype=float)
    B = None if dfdu is None else np.asarray(dfdu(x, u), dtype=float)
    z = np.concatenate([x, u], axis=-1)
    h = _fd_steps(z, eps, n + m)
    cols = [] if A is not None else list(range(n))
    cols += [] if B is not None else list(range(n, n + m))
    if cols:

        def func(zs):
            return fbar(zs[..., :n], zs[..., n:])

        D = _central_jacobian(func, z, h, cols)
        if A is None:
            A, D = D[..., :n], D[..., n:]
        if B is None:
            B = D
    if B is None:  # m == 0 and A given exactly
        B = np.zeros(A.shape[:-1] + (0,))
    return A, B


def _unknowns(x_guess, u_guess, fixed, free_states, free_inputs):
    """The starting state and input with ``fixed`` applied, and the free indices ``(fs, fi)``."""
    x0 = check_state(x_guess, "x_guess")
    if x0.ndim != 1:
        raise ValueError(f"x_guess must be a single state of shape (n,), got {x0.shape}")
    u0 = _as_inputs(u_guess, "u_guess")
    if u0.ndim != 1:
        raise ValueError(f"u_guess must have shape (m,), got {u0.shape}")
    n, m = x0.size, u0.size
    x0 = x0.copy()
    fixed = {} if fixed is None else dict(fixed)
    fixed_idx = _indices(list(fixed.keys()), n, "fixed") if fixed else np.zeros(0, int)
    for i, val in zip(fixed_idx, fixed.values()):
        if not np.isfinite(val):
            raise ValueError(f"fixed[{i}] must be finite")
        x0[i] = float(val)
    if free_states is None:
        fs = np.array([i for i in range(n) if i not in set(fixed_idx.tolist())], dtype=int)
    else:
        fs = _indices(free_states, n, "free_states")
        overlap = set(fs.tolist()) & set(fixed_idx.tolist())
        if overlap:
            raise ValueError(f"free_states and fixed overlap at indices {sorted(overlap)}")
    fi = _indices(free_inputs, m, "free_inputs") if m else np.zeros(0, int)
    if fs.size + fi.size == 0:
        raise ValueError("no unknowns: free_states and free_inputs are both empty")
    return x0, u0, fs, fi


def _positive_scale(value, size, name, what):
    if value is None:
        return np.ones(size)
    out = np.broadcast_to(np.asarray(value, dtype=float), (size,))
    if not np.all(np.isfinite(out)) or np.any(out <= 0):
        raise ValueError(f"{name} must be positive with {size} entries{what}")
    return out


def _step_rule(z0, eps, xs):
    """Finite-difference steps of the unknowns as a function of the point ``z``."""
    if eps is None:
        # ε^(1/3) relative to the unknown's typical size (x_scale), or to |z| where larger
        h_default = np.cbrt(np.finfo(float).eps) * xs
        return lambda zz: h_default * (1.0 + np.abs(zz) / xs)
    e = _fd_steps(z0, eps, z0.size, "eps")
    return lambda zz: e


def _finished(sol, fbar, assemble, r_idx, rs, residual_tol, info):
    """The result of a ``least_squares`` run, with success tied to the residual norm."""
    x_, u_ = assemble(sol.x)
    fun = np.asarray(fbar(x_, u_), dtype=float)[r_idx]
    rn = float(np.linalg.norm(fun / rs))
    ok = bool(sol.success) and rn <= residual_tol
    if ok:
        msg = f"converged: {sol.message}"
    elif sol.success:
        msg = f"solver stopped ({sol.message}) but residual norm {rn:.3e} > residual_tol"
    else:
        msg = f"not converged: {sol.message}"
    info["unknowns"] = sol.x
    return OptimizeResult(
        success=ok, status=sol.status, message=msg, x=x_, u=u_, fun=fun, residual_norm=rn,
        nfev=sol.nfev, solver=sol, **info,
    )


def averaged_equilibrium(
    fbar: Callable,
    x_guess,
    u_guess=None,
    *,
    free_states=None,
    fixed: Optional[Mapping[int, float]] = None,
    free_inputs=None,
    rows=None,
    x_scale=None,
    residual_scale=None,
    method: str = "auto",
    tol: float = 1e-12,
    residual_tol: float = 1e-9,
    max_nfev: Optional[int] = None,
    eps=None,
):
    """Equilibrium (averaged trim) of an averaged field with free inputs: ``f̄(x, u) = 0``.

    The unknowns are the state components ``free_states`` and the input components
    ``free_inputs``; the remaining components stay at their guesses (or at the values in
    ``fixed``) — use this to pin an ignorable coordinate or a gauge (e.g. a phase-fixing input).
    Solved with :func:`scipy.optimize.least_squares`; the Jacobian is by central differences
    with all perturbations stacked into one batched call of ``fbar``.

    Parameters
    ----------
    fbar : callable
        Batched ``fbar(x, u) -> (..., r)``.
    x_guess : array_like, shape (n,)
        Initial state (also supplies the non-free components).
    u_guess : array_like, shape (m,), optional
        Initial inputs.
    free_states : sequence of int, optional
        Indices of the unknown state components; default all not in ``fixed``.
    fixed : mapping {int: float}, optional
        Values of state components held fixed (override ``x_guess``); must not overlap
        ``free_states``.
    free_inputs : sequence of int, optional
        Indices of the unknown inputs; default all.
    rows : sequence of int, optional
        Residual components to zero; default all ``r``.
    x_scale : array_like, optional
        Typical magnitudes of the unknowns (``least_squares``'s ``x_scale``; also sets the
        finite-difference steps ``ε^(1/3)·x_scale`` unless ``eps`` is given).
    residual_scale : array_like, optional
        Typical magnitudes of the residual rows (residuals are divided by it).
    method : {'auto', 'lm', 'trf', 'dogbox'}
        ``'auto'``: ``'lm'`` if there are at least as many residuals as unknowns, else ``'trf'``.
    tol : float
        ``xtol = ftol = gtol`` of ``least_squares``.
    residual_tol : float
        ``success`` also requires the scaled residual norm to be at most this.
    max_nfev : int, optional
        Passed to ``least_squares``.
    eps : float or array_like, optional
        Absolute finite-difference steps of the unknowns.

    Returns
    -------
    scipy.optimize.OptimizeResult
        ``success``, ``message``, ``x`` (full state), ``u`` (full input), ``fun`` (unscaled
        residual rows), ``residual_norm`` (scaled, 2-norm), ``nfev``, ``unknowns`` and the raw
        ``least_squares`` result in ``solver``. Never raises on non-convergence.
    """
    check_callable(fbar, "fbar")
    x0, u0, fs, fi = _unknowns(x_guess, u_guess, fixed, free_states, free_inputs)
    n, m, k = x0.size, u0.size, fs.size + fi.size
    if method not in ("auto", "lm", "trf", "dogbox"):
        raise ValueError(f"method must be 'auto', 'lm', 'trf' or 'dogbox', got {method!r}")
    tol = check_positive(tol, "tol")
    residual_tol = check_positive(residual_tol, "residual_tol")

    def assemble(zz):
        zz = np.asarray(zz, dtype=float)
        bs = zz.shape[:-1]
        xx = np.broadcast_to(x0, bs + (n,)).copy()
        uu = np.broadcast_to(u0, bs + (m,)).copy()
        xx[..., fs] = zz[..., : fs.size]
        uu[..., fi] = zz[..., fs.size :]
        return xx, uu

    z0 = np.concatenate([x0[fs], u0[fi]])
    f0 = np.asarray(fbar(*assemble(z0)), dtype=float)
    if f0.ndim != 1:
        raise ValueError(f"fbar must return shape (r,) for a single state, got {f0.shape}")
    r_idx = _indices(rows, f0.size, "rows")
    rs = _positive_scale(residual_scale, r_idx.size, "residual_scale", "")
    xs = _positive_scale(x_scale, k, "x_scale", " (one per unknown)")
    steps = _step_rule(z0, eps, xs)

    def residual(zz):
        return np.asarray(fbar(*assemble(zz)), dtype=float)[..., r_idx] / rs

    def jac(zz):
        return _central_jacobian(residual, zz, steps(zz))

    if method == "auto":
        method = "lm" if r_idx.size >= k else "trf"
    info = dict(unknowns=z0.copy(), free_states=fs, free_inputs=fi, rows=r_idx)
    if not np.all(np.isfinite(residual(z0))):
        x_, u_ = assemble(z0)
        return OptimizeResult(
            success=False, status=-10, message="fbar is not finite at the initial guess",
            x=x_, u=u_, fun=f0[r_idx], residual_norm=np.inf, nfev=1, solver=None, **info,
        )
    try:
        sol = least_squares(
            residual, z0, jac=jac, method=method, x_scale=xs, xtol=tol, ftol=tol, gtol=tol,
            max_nfev=max_nfev,
        )
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        x_, u_ = assemble(z0)
        return OptimizeResult(
            success=False, status=-11, message=f"solver failed: {exc}", x=x_, u=u_,
            fun=f0[r_idx], residual_norm=float(np.linalg.norm(f0[r_idx] / rs)), nfev=None,
            solver=None, **info,
        )
    return _finished(sol, fbar, assemble, r_idx, rs, residual_tol, info)
