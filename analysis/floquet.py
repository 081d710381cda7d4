"""Floquet analysis of periodic orbits: multipliers, exponents, eigenvectors, diagnostics."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .integrate import check_state, check_steps, fd_stm, rk4_variational

__all__ = ["FloquetResult", "floquet", "monodromy", "transport", "check_period"]


def check_period(T, name="T"):
    """Validate a period: a finite float > 0."""
    try:
        T = float(T)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a positive real number, got {T!r}") from exc
    if not np.isfinite(T) or T <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {T}")
    return T


@dataclass
class FloquetResult:
    """Floquet data of a T-periodic orbit.

    Attributes
    ----------
    multipliers : ndarray, complex, shape (n,)
        Eigenvalues μ of the monodromy matrix, sorted by decreasing modulus.
    eigenvectors : ndarray, complex, shape (n, n)
        Column ``k`` is the unit-norm eigenvector of ``multipliers[k]``.
    exponents : ndarray, complex, shape (n,)
        ``ln(μ)/T`` on the principal branch: ``Re = ln|μ|/T``, ``Im = arg(μ)/T`` with
        ``arg ∈ (−π, π]``. Exponents are defined modulo ``2πi/T``; the principal branch is the
        one the averaged eigenvalues approach at high forcing frequency. A zero multiplier (a
        singular monodromy: some direction collapses within one period, or underflows) has
        exponent ``-inf + 0j`` — infinitely fast decay, phase undefined and reported as 0 —
        never a NaN; ``singular`` is then True.
    doubling_times : ndarray, shape (n,)
        ``ln 2 / Re(exponent)`` for growing modes, ``inf`` otherwise.
    monodromy : ndarray, shape (n, n)
    T : float
    liouville_error : float or None
        ``|det Φ − exp(∫ tr A dt)| / exp(∫ tr A dt)`` when the trace integral is known,
        evaluated as ``|sign(det Φ) exp(ln|det Φ| − ∫ tr A dt) − 1|`` so that it stays finite when
        both sides underflow (``1.0`` for a singular Φ with a finite trace integral). ``None``
        when it cannot be computed (no trace integral, a non-finite trace integral, or both
        ``ln|det Φ|`` and the trace integral ``-inf``); ``message`` then says which.
    singular : bool
        The monodromy has a zero multiplier (see ``exponents``).
    message : str
        Empty when everything is regular; otherwise what is singular or not computable.
    """

    multipliers: np.ndarray
    eigenvectors: np.ndarray
    exponents: np.ndarray
    doubling_times: np.ndarray
    monodromy: np.ndarray
    T: float
    liouville_error: Optional[float] = None
    singular: bool = False
    message: str = ""

    @property
    def stable(self) -> bool:
        """All multipliers strictly inside the unit circle."""
        return bool(np.all(np.abs(self.multipliers) < 1.0))

    @property
    def n_unstable(self) -> int:
        return int(np.sum(np.abs(self.multipliers) > 1.0))

    def __repr__(self):
        mu = ", ".join(f"{m.real:.4g}{m.imag:+.4g}j" for m in self.multipliers)
        return f"FloquetResult(T={self.T:.4g}, multipliers=[{mu}])"


def floquet(monodromy, T, *, trace_integral=None) -> FloquetResult:
    """Multipliers, eigenvectors and exponents from a monodromy matrix.

    Parameters
    ----------
    monodromy : array_like, shape (n, n)
        ``Φ(T) = ∂x(T)/∂x(0)``, e.g. the product of shooting-segment Jacobians (Ducci et al. 2021, eq. 19).
    T : float
        Period (> 0).
    trace_integral : float, optional
        ``∫₀ᵀ tr ∂f/∂x dt`` along the orbit; enables the Liouville diagnostic.
    """
    T = check_period(T)
    P = np.asarray(monodromy, dtype=float)
    if P.ndim != 2 or P.shape[0] != P.shape[1]:
        raise ValueError(f"monodromy must be a square matrix, got shape {P.shape}")
    if not np.all(np.isfinite(P)):
        raise ValueError("monodromy must be finite")
    mu, vec = np.linalg.eig(P)
    order = np.lexsort((-mu.imag, -np.abs(mu)))
    mu, vec = mu[order], vec[:, order]
    zero = mu == 0
    notes = []
    with np.errstate(divide="ignore", invalid="ignore"):
        expo = (np.log(np.abs(mu)) + 1j * np.angle(mu)) / T
    if np.any(zero):
        # complex division turns -inf + 0j into -inf + nanj: state the documented value instead
        expo[zero] = complex(-np.inf, 0.0)
        notes.append(f"singular monodromy: {int(np.sum(zero))} zero multiplier(s), exponent -inf")
    with np.errstate(divide="ignore"):
        dbl = np.where(expo.real > 0, np.log(2.0) / np.where(expo.real > 0, expo.real, 1.0), np.inf)
    liou = None
    if trace_integral is not None:
        tr = float(trace_integral)
        sign, logdet = np.linalg.slogdet(P)
        if math.isnan(tr) or tr == np.inf:
            notes.append(f"Liouville diagnostic not computable: trace integral is {tr}")
        elif tr == -np.inf and logdet == -np.inf:
            notes.append("Liouville diagnostic not computable: det Φ = 0 and exp(∫ tr A dt) = 0")
        elif tr == -np.inf:
            liou = math.inf
            notes.append("Liouville diagnostic: det Φ ≠ 0 but exp(∫ tr A dt) = 0")
        else:
            with np.errstate(over="ignore"):
                liou = float(abs(sign * np.exp(logdet - tr) - 1.0))
    return FloquetResult(mu, vec, expo, dbl, P, T, liou, singular=bool(np.any(zero)), message="; ".join(notes))


def monodromy(
    f: Callable,
    T,
    x0,
    p=None,
    *,
    n_steps: int = 200,
    dfdx: Optional[Callable] = None,
    t0: float = 0.0,
    eps=None,
) -> FloquetResult:
    """Monodromy matrix over ``[t0, t0 + T]`` from ``x0`` and its Floquet data.

    Uses the variational equations if ``dfdx`` is given, otherwise central finite differences
    of the flow (all columns in one batched integration). ``x0`` should lie on the periodic
    orbit (e.g. from :func:`analysis.shooting.shoot`); no check is made here.
    """
    T = check_period(T)
    x0 = check_state(x0)
    if x0.ndim != 1:
        raise ValueError(f"x0 must be a single state of shape (n,), got {x0.shape}")
    n_steps = check_steps(n_steps)
    if dfdx is not None:
        fl = rk4_variational(f, dfdx, t0, x0, t0 + T, n_steps, p)
        return floquet(fl.stm, T, trace_integral=fl.trace_integral)
    fl = fd_stm(f, t0, x0, t0 + T, n_steps, p, eps=eps)
    return floquet(fl.stm, T)


def transport(stms, vectors):
    """Transport Floquet eigenvectors along the orbit: ``v(t) = Φ(t, 0) v``.

    Parameters
    ----------
    stms : array_like, shape (N, n, n)
        State-transition matrices from t = 0 to each node time.
    vectors : array_like, shape (n, k)
        Vectors at t = 0 (e.g. ``FloquetResult.eigenvectors``).

    Returns
    -------
    ndarray, shape (N, n, k)
        Transported vectors normalised to unit norm (the growth is the multiplier's business).
    """
    S = np.asarray(stms)
    v = S @ np.asarray(vectors)
    return v / np.linalg.norm(v, axis=-2, keepdims=True)
