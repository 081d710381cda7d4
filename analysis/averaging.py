"""Averaging of periodically forced vector fields: direct averaging, variation-of-constants (VOC)
pullback averaging and the Lie-bracket series of the averaged field.

Two averaging routes are provided.

* **Direct averaging** of ``ẋ = f(t, x)`` with ``f`` T-periodic in ``t``:
  ``f̄(x) = (1/T) ∫_0^T f(t, x) dt`` (:func:`direct_average`).
* **VOC (pullback) averaging** of a control-affine system with one high-amplitude, zero-mean,
  T-periodic input, ``ẋ = Z(x) + Y(x) u(t)``. Writing ``x(t) = φ^Y_{Φ(t)}(ξ(t))`` with
  ``Φ(t) = ∫_0^t u`` and ``φ^Y_s`` the flow of ``Y`` for "time" ``s``, the new state obeys
  ``ξ̇ = F(ξ, Φ(t))`` with the pullback

      F(x, s) = (Dφ^Y_s(x))⁻¹ Z(φ^Y_s(x)) = Σ_k s^k / k! · ad_Y^k Z(x),

  ``ad_Y Z = [Y, Z] = (∂Z/∂x) Y − (∂Y/∂x) Z``. Because ``u`` has zero mean, ``x`` and ``ξ`` have
  the same average, and the averaged dynamics is ``F̄(x) = ⟨F(x, Φ(t))⟩_t`` (Hassan & Taha
  2019, eqs. 17–22). :func:`pullback_average` evaluates ``F̄`` exactly in
  ``s`` (the Y-flow and its Jacobian are integrated numerically); :func:`ad_brackets` and
  :func:`truncated_voc_average` give the paper's truncated series (its eq. 24) with symbolic,
  exact brackets.

Equilibria and linearisations of the averaged fields are in :mod:`analysis.equilibria`.

Conventions (DEVELOPERS.md): states ``x`` shaped ``(..., n)``; Jacobians ``J[..., i, j] =
∂f_i/∂x_j``; time-dependent fields ``f(t, x, p)``; control-affine fields ``Z(x, p)``, ``Y(x, p)``
and ``dYdx(x, p) -> (..., n, n)``; everything is batched over the leading axes of ``x``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from . import equilibria
from ._checks import check_callable, check_output, check_positive
from .integrate import check_state, check_steps


class _LazySympy:
    """sympy, imported on first use: only the symbolic routines need it, and importing it costs
    ~0.3 s for every ``import analysis`` (and so every environment)."""

    def __getattr__(self, name):
        import sympy

        return getattr(sympy, name)


sp = _LazySympy()

__all__ = [
    "direct_average",
    "VOCCoefficients",
    "voc_coefficients",
    "lie_bracket",
    "lambdify_field",
    "ADBrackets",
    "ad_brackets",
    "truncated_voc_average",
    "forcing_flow",
    "pullback",
    "pullback_average",
    "two_harmonic_phi",
    "voc_average_two_harmonic",
]


# --------------------------------------------------------------------------------------------
# (a) direct averaging
# --------------------------------------------------------------------------------------------


def direct_average(f: Callable, T, x, p=None, n_samples: int = 256):
    """Direct cycle average ``f̄(x) = (1/T) ∫_0^T f(t, x, p) dt`` of a T-periodic field.

    Uses the uniform periodic rectangle rule ``(1/N) Σ_j f(jT/N, x)``, which is spectrally
    accurate for smooth periodic integrands (exact for trigonometric polynomials of degree
    < N). All ``N`` time samples and the whole batch go through **one** call of ``f``.

    Parameters
    ----------
    f : callable
        Batched vector field ``f(t, x, p)``, T-periodic in ``t``.
    T : float
        Period (> 0).
    x : array_like, shape (..., n)
        States at which to average.
    p : object, optional
        Passed through to ``f``.
    n_samples : int
        Number of uniform time samples ``N`` (>= 1).

    Returns
    -------
    ndarray, shape (..., n)
        The averaged field at ``x``.
    """
    check_callable(f, "f")
    T = check_positive(T, "T")
    x = check_state(x, "x")
    n_samples = check_steps(n_samples, "n_samples")
    t = (T / n_samples) * np.arange(n_samples).reshape((n_samples,) + (1,) * (x.ndim - 1))
    xs = np.broadcast_to(x, (n_samples,) + x.shape)
    vals = check_output(f(t, xs, p), xs.shape, "f")
    return vals.mean(axis=0)


# --------------------------------------------------------------------------------------------
# (b1) cycle-mean coefficients of the VOC series
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VOCCoefficients:
    """Cycle-mean coefficients ``c_k = ⟨Φ(t)^k⟩ / k!``, k = 1..order, of the two-harmonic input.

    Attributes
    ----------
    order : int
        Highest ``k``.
    symbols : tuple of sympy.Symbol
        ``(U1, U2, omega)``.
    exprs : tuple of sympy.Expr
        ``(c_1, ..., c_order)`` as exact expressions in ``symbols``.

    Calling the object, ``coeffs(U1, U2, omega)``, evaluates the coefficients numerically and
    returns an array of shape ``(order,) + broadcast shape of the arguments`` (index 0 is
    ``c_1``), ready for :func:`truncated_voc_average`.
    """

    order: int
    symbols: tuple
    exprs: tuple
    _func: Callable = field(default=None, repr=False, compare=False)

    def __call__(self, U1, U2, omega):
        U1, U2, omega = (np.asarray(v, dtype=float) for v in (U1, U2, omega))
        if np.any(omega <= 0) or not np.all(np.isfinite(omega)):
            raise ValueError("omega must be finite and > 0")
        shape = np.broadcast_shapes(U1.shape, U2.shape, omega.shape)
        vals = self._func(U1, U2, omega)
        return np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in vals])


def voc_coefficients(order: int = 3) -> VOCCoefficients:
    """Derive (with sympy) the VOC cycle-mean coefficients for ``u = U1 cos ωt + U2 sin ωt``.

    For a **single** input field the chronological (iterated-integral) series of the pullback
    (Hassan & Taha 2019, eqs. 18 and 22) collapses to powers of ``Φ(t) = ∫_0^t u``: the time-varying field
    ``u(t) Y`` is a time reparametrisation of the autonomous field ``Y``, so its chronological
    exponential is the flow ``φ^Y_{Φ(t)}`` of ``Y`` for "time" ``Φ(t)``; equivalently, the
    integrand ``u(s_k)⋯u(s_1)`` of the k-fold iterated integral over the simplex
    ``0 ≤ s_k ≤ … ≤ s_1 ≤ t`` is symmetric, so the integral is ``Φ(t)^k / k!`` (all operators
    ``ad_{u(s)Y} = u(s) ad_Y`` commute). The pullback is thus ``Σ_k Φ^k/k! ad_Y^k Z`` and its
    cycle mean has coefficients ``c_k = ⟨Φ^k⟩ / k!`` with

        Φ(t) = (U1/ω) sin ωt + (U2/ω)(1 − cos ωt).

    The mean over one period is the constant Fourier coefficient, obtained exactly by writing
    ``sin θ = (z − 1/z)/(2i)``, ``cos θ = (z + 1/z)/2`` and extracting the ``z⁰`` term of the
    Laurent polynomial ``Φ^k``. Results: ``c_1 = U2/ω``, ``c_2 = (U1² + 3U2²)/(4ω²)``,
    ``c_3 = (3U1²U2 + 5U2³)/(12ω³)`` — the paper's eq. 24 as extracted prints ``31 U1² U2``,
    which is wrong (a typesetting/extraction artefact).

    Parameters
    ----------
    order : int
        Highest power ``k`` (>= 1).

    Returns
    -------
    VOCCoefficients
        Exact expressions and a fast numeric evaluator.
    """
    order = check_steps(order, "order")
    U1, U2 = sp.symbols("U1 U2", real=True)
    w = sp.Symbol("omega", positive=True)
    z = sp.Symbol("z")
    s, c = (z - 1 / z) / (2 * sp.I), (z + 1 / z) / 2
    phi = (U1 * s + U2 * (1 - c)) / w
    exprs = []
    for k in range(1, order + 1):
        # z^k Φ^k is a polynomial in z; its z^k coefficient is the z^0 term of Φ^k.
        poly = sp.Poly(sp.expand(phi**k * z**k), z)
        mean = poly.coeff_monomial(z**k)
        exprs.append(sp.factor(sp.expand(mean / sp.factorial(k))))
    func = sp.lambdify((U1, U2, w), exprs, modules="numpy")
    return VOCCoefficients(order=order, symbols=(U1, U2, w), exprs=tuple(exprs), _func=func)


def two_harmonic_phi(t, U1, U2, omega):
    """Input integral ``Φ(t) = ∫_0^t (U1 cos ωs + U2 sin ωs) ds``.

    ``Φ(t) = (U1/ω) sin ωt + (U2/ω)(1 − cos ωt)``; arguments broadcast (numpy rules).
    """
    t, U1, U2, omega = (np.asarray(v, dtype=float) for v in (t, U1, U2, omega))
    if np.any(omega <= 0) or not np.all(np.isfinite(omega)):
        raise ValueError("omega must be finite and > 0")
    wt = omega * t
    return (U1 * np.sin(wt) + U2 * (1.0 - np.cos(wt))) / omega


# --------------------------------------------------------------------------------------------
# (b2) symbolic Lie brackets
# --------------------------------------------------------------------------------------------


def _as_column(expr, name, n=None):
    if isinstance(expr, sp.MatrixBase):
        m = sp.Matrix(expr)
    elif isinstance(expr, (list, tuple)):
        m = sp.Matrix(list(expr))
    else:
        raise TypeError(f"{name} must be a sympy Matrix or a list of sympy expressions")
    if m.shape[1] != 1:
        if m.shape[0] == 1:
            m = m.T
        else:
            raise ValueError(f"{name} must be a column vector, got shape {m.shape}")
    if n is not None and m.shape[0] != n:
        raise ValueError(f"{name} must have {n} components (one per state), got {m.shape[0]}")
    return m


def _as_symbols(x_syms, name="x_syms"):
    if isinstance(x_syms, sp.Symbol):
        x_syms = [x_syms]
    try:
        syms = list(x_syms)
    except TypeError as exc:
        raise TypeError(f"{name} must be a sequence of sympy Symbols") from exc
    if not syms or not all(isinstance(v, sp.Symbol) for v in syms):
        raise TypeError(f"{name} must be a non-empty sequence of sympy Symbols")
    if len(set(syms)) != len(syms):
        raise ValueError(f"{name} contains repeated symbols")
    return syms


def _as_params(params):
    if params is None or (not isinstance(params, sp.Symbol) and len(params) == 0):
        return []
    return _as_symbols(params, "params")


def lie_bracket(g, f, x_syms):
    """Symbolic Lie bracket ``[g, f] = (∂f/∂x) g − (∂g/∂x) f`` (Hassan & Taha's convention).

    With this convention ``ad_g f = [g, f]`` is the derivative of the pullback of ``f`` along
    the flow of ``g``: ``d/ds (Dφ^g_s)⁻¹ f(φ^g_s) |_{s=0} = [g, f]``. For linear fields
    ``g = Bx``, ``f = Ax``: ``[Bx, Ax] = (AB − BA) x``.

    Parameters
    ----------
    g, f : sympy Matrix or list of sympy expressions
        Column vector fields in the symbols ``x_syms``.
    x_syms : sequence of sympy.Symbol
        State symbols.

    Returns
    -------
    sympy.Matrix, shape (n, 1)
    """
    xs = _as_symbols(x_syms)
    n = len(xs)
    g = _as_column(g, "g", n)
    f = _as_column(f, "f", n)
    X = sp.Matrix(xs)
    return f.jacobian(X) * g - g.jacobian(X) * f


def _param_values(params, p, name="p"):
    """Resolve the numeric values of ``params`` from ``p``.

    ``p`` may be ``None`` (only if there are no parameters), a sequence in the order of
    ``params``, a mapping keyed by symbol name (or symbol), or an object with attributes named
    like the symbols (e.g. a frozen dataclass).
    """
    if not params:
        return ()
    if p is None:
        raise ValueError(f"{name} is required: the field has parameters {[str(s) for s in params]}")
    if isinstance(p, Mapping):
        out = []
        for s in params:
            if s in p:
                out.append(p[s])
            elif str(s) in p:
                out.append(p[str(s)])
            else:
                raise ValueError(f"{name} has no value for parameter {s}")
        return tuple(out)
    if isinstance(p, (list, tuple, np.ndarray)):
        if len(p) != len(params):
            raise ValueError(f"{name} must give {len(params)} parameter values, got {len(p)}")
        return tuple(p)
    try:
        return tuple(getattr(p, str(s)) for s in params)
    except AttributeError as exc:
        raise ValueError(f"{name} lacks an attribute for one of the parameters {params}") from exc


class _Lambdified:
    """Batched numpy callable ``g(x, p=None)`` made from a sympy column vector (or matrix)."""

    def __init__(self, expr, x_syms, params, cse=True):
        self.expr = expr
        self.x_syms = tuple(x_syms)
        self.params = tuple(params)
        self.out_shape = expr.shape if expr.shape[1] != 1 else (expr.shape[0],)
        entries = list(expr)  # row-major
        self._f = sp.lambdify(self.x_syms + self.params, entries, modules="numpy", cse=cse)

    def __call__(self, x, p=None):
        x = np.asarray(x, dtype=float)
        n = len(self.x_syms)
        if x.ndim == 0 or x.shape[-1] != n:
            raise ValueError(f"x must have shape (..., {n}), got {x.shape}")
        pv = _param_values(self.params, p)
        vals = self._f(*(x[..., i] for i in range(n)), *pv)
        shape = np.broadcast_shapes(x.shape[:-1], *(np.shape(v) for v in vals))
        out = np.stack([np.broadcast_to(np.asarray(v, dtype=float), shape) for v in vals], axis=-1)
        return out.reshape(shape + self.out_shape)


def lambdify_field(expr, x_syms, params=(), *, jacobian: bool = False, cse: bool = True):
    """Turn a symbolic vector field into a batched numpy callable ``g(x, p=None)``.

    Parameters
    ----------
    expr : sympy Matrix or list of sympy expressions
        Column vector field in ``x_syms`` (and ``params``).
    x_syms : sequence of sympy.Symbol
        State symbols; ``x[..., i]`` is substituted for ``x_syms[i]``.
    params : sequence of sympy.Symbol
        Parameter symbols; at call time ``p`` is a sequence in this order, a mapping keyed by
        name, or an object with attributes of these names.
    jacobian : bool
        Also return the exact Jacobian callable ``dg(x, p) -> (..., n, n)``.
    cse : bool
        Common-subexpression elimination in the generated code.

    Returns
    -------
    callable, or (callable, callable)
    """
    xs = _as_symbols(x_syms)
    ps = _as_params(params)
    col = _as_column(expr, "expr", len(xs))
    g = _Lambdified(col, xs, ps, cse=cse)
    if not jacobian:
        return g
    return g, _Lambdified(col.jacobian(sp.Matrix(xs)), xs, ps, cse=cse)


@dataclass
class ADBrackets:
    """Iterated brackets ``ad_Y^k Z``, k = 0..order (k = 0 is ``Z`` itself).

    Behaves as a sequence of batched callables ``brackets[k](x, p=None) -> (..., n)``.

    Attributes
    ----------
    exprs : tuple of sympy.Matrix
        ``(Z, [Y, Z], ad_Y² Z, ...)`` as column vectors (unsimplified).
    funcs : tuple of callable
        Lambdified ``exprs``.
    Z, Y, dYdx : callable
        Lambdified drift, input field and exact input-field Jacobian, e.g. for
        :func:`pullback_average`.
    x_syms, params : tuple of sympy.Symbol
    """

    exprs: tuple
    funcs: tuple
    Z: Callable
    Y: Callable
    dYdx: Callable
    x_syms: tuple
    params: tuple

    def __getitem__(self, k):
        return self.funcs[k]

    def __len__(self):
        return len(self.funcs)

    def __iter__(self):
        return iter(self.funcs)

    @property
    def order(self):
        return len(self.funcs) - 1


def ad_brackets(Z_expr, Y_expr, x_syms, order: int = 3, *, params=(), cse: bool = True):
    """Exact iterated Lie brackets ``ad_Y^k Z`` (k = 0..order), symbolic and lambdified.

    ``ad_Y Z = [Y, Z] = (∂Z/∂x) Y − (∂Y/∂x) Z`` and ``ad_Y^k Z = [Y, ad_Y^{k−1} Z]``, formed with
    ``Matrix.jacobian`` (no finite differences, no ``simplify``: that would dominate the build
    time for large mechanical fields). ``∂Y/∂x`` is computed once.

    Parameters
    ----------
    Z_expr, Y_expr : sympy Matrix or list of sympy expressions
        Drift and input vector fields (columns of length ``n``).
    x_syms : sequence of sympy.Symbol
        The ``n`` state symbols.
    order : int
        Highest bracket order (>= 0).
    params : sequence of sympy.Symbol
        Parameter symbols (see :func:`lambdify_field` for how ``p`` supplies them).
    cse : bool
        Common-subexpression elimination when lambdifying.

    Returns
    -------
    ADBrackets
    """
    xs = _as_symbols(x_syms)
    ps = _as_params(params)
    n = len(xs)
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
        raise ValueError(f"order must be an integer >= 0, got {order!r}")
    Z = _as_column(Z_expr, "Z_expr", n)
    Y = _as_column(Y_expr, "Y_expr", n)
    X = sp.Matrix(xs)
    DY = Y.jacobian(X)
    exprs = [Z]
    for _ in range(int(order)):
        prev = exprs[-1]
        exprs.append(prev.jacobian(X) * Y - DY * prev)
    funcs = tuple(_Lambdified(e, xs, ps, cse=cse) for e in exprs)
    return ADBrackets(
        exprs=tuple(exprs),
        funcs=funcs,
        Z=funcs[0],
        Y=_Lambdified(Y, xs, ps, cse=cse),
        dYdx=_Lambdified(DY, xs, ps, cse=cse),
        x_syms=tuple(xs),
        params=tuple(ps),
    )


def truncated_voc_average(brackets, coeffs):
    """Truncated averaged pullback ``F̄(x) = Z + Σ_{k=1}^K c_k ad_Y^k Z`` (Hassan & Taha 2019, eq. 24).

    Parameters
    ----------
    brackets : ADBrackets or sequence of callable
        ``brackets[k](x, p)`` evaluates ``ad_Y^k Z`` (``brackets[0]`` is ``Z``).
    coeffs : array_like, shape (K, ...)
        ``(c_1, ..., c_K)``; each entry a scalar or an array broadcastable to the batch shape
        ``x.shape[:-1]`` (so a batch of inputs can be evaluated at once). Typically
        ``voc_coefficients(3)(U1, U2, omega)``; pass modified values to reproduce a printed
        variant (e.g. the paper's ``31 U1² U2``).

    Returns
    -------
    callable
        ``fbar(x, p=None) -> (..., n)``.
    """
    try:
        funcs = list(brackets)
    except TypeError as exc:
        raise TypeError("brackets must be a sequence of callables (e.g. ADBrackets)") from exc
    for k, g in enumerate(funcs):
        check_callable(g, f"brackets[{k}]")
    c = np.asarray(coeffs, dtype=float)
    if c.ndim == 0:
        c = c[None]
    K = c.shape[0]
    if K > len(funcs) - 1:
        raise ValueError(
            f"coeffs has {K} entries but brackets only go up to order {len(funcs) - 1}"
        )
    if not np.all(np.isfinite(c)):
        raise ValueError("coeffs must be finite")

    def fbar(x, p=None):
        x = np.asarray(x, dtype=float)
        out = np.array(funcs[0](x, p), dtype=float)
        for k in range(1, K + 1):
            out = out + c[k - 1][..., None] * funcs[k](x, p)
        return out

    return fbar


# --------------------------------------------------------------------------------------------
# (b3) exact pullback average via the Y-flow
# --------------------------------------------------------------------------------------------


def _flow_pass(Y, dYdx, x, seq, p, max_ds, n):
    """Integrate v' = Y(v), J' = DY(v) J from s = 0 through the monotone sequence ``seq``.

    ``seq`` has shape (M, *B); returns states (M, *B, n) and Jacobians (M, *B, n, n).
    """
    M = seq.shape[0]
    B = x.shape[:-1]
    v = x.copy()
    J = np.broadcast_to(np.eye(n), B + (n, n)).copy()
    vs = np.empty((M,) + B + (n,))
    Js = np.empty((M,) + B + (n, n))
    prev = np.zeros(B)

    def rhs(vv):
        k = check_output(Y(vv, p), vv.shape, "Y")
        a = check_output(dYdx(vv, p), vv.shape + (n,), "dYdx")
        return k, a

    for j in range(M):
        ds = seq[j] - prev
        dmax = float(np.max(np.abs(ds))) if ds.size else 0.0
        if dmax > 0.0:
            nsub = max(1, int(math.ceil(dmax / max_ds)))
            h = ds / nsub
            hv, hm = h[..., None], h[..., None, None]
            for _ in range(nsub):
                k1, a1 = rhs(v)
                k2, a2 = rhs(v + 0.5 * hv * k1)
                k3, a3 = rhs(v + 0.5 * hv * k2)
                k4, a4 = rhs(v + hv * k3)
                m1 = a1 @ J
                m2 = a2 @ (J + 0.5 * hm * m1)
                m3 = a3 @ (J + 0.5 * hm * m2)
                m4 = a4 @ (J + hm * m3)
                v = v + (hv / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
                J = J + (hm / 6.0) * (m1 + 2.0 * (m2 + m3) + m4)
        vs[j], Js[j] = v, J
        prev = seq[j]
    return vs, Js


def _prepare_samples(x, s, name="s"):
    s = np.asarray(s, dtype=float)
    if s.ndim == 0:
        raise ValueError(f"{name} must have shape (M, ...) with M >= 1 samples, got a scalar")
    if s.shape[0] < 1:
        raise ValueError(f"{name} must contain at least one sample")
    if not np.all(np.isfinite(s)):
        raise ValueError(f"{name} must be finite")
    try:
        B = np.broadcast_shapes(s.shape[1:], x.shape[:-1])
    except ValueError as exc:
        raise ValueError(
            f"{name}.shape[1:] = {s.shape[1:]} must broadcast with the batch shape {x.shape[:-1]}"
        ) from exc
    # align the sample batch axes with the *trailing* batch axes of x (numpy rules after axis 0)
    s = s.reshape((s.shape[0],) + (1,) * (len(B) - (s.ndim - 1)) + s.shape[1:])
    s = np.broadcast_to(s, (s.shape[0],) + B)
    x = np.broadcast_to(x, B + x.shape[-1:]).copy()
    return x, s


def _default_max_ds(s, max_ds):
    if max_ds is None:
        span = float(np.max(s) - np.min(s)) if s.size else 0.0
        return span / 256.0 if span > 0 else 1.0
    return check_positive(max_ds, "max_ds")


def forcing_flow(Y: Callable, dYdx: Callable, x, s, p=None, *, max_ds=None):
    """Flow ``φ^Y_s(x)`` of the input field and its Jacobian ``Dφ^Y_s(x)`` at many "times" s.

    ``dv/ds = Y(v)``, ``dJ/ds = DY(v) J`` are integrated with RK4 from ``s = 0`` upwards through
    the sorted positive samples and downwards through the sorted negative ones, with sub-steps
    of size at most ``max_ds`` between consecutive samples (so a dense sample set costs about
    one RK4 step per sample, and sharp features of ``Y`` can still be resolved).

    Parameters
    ----------
    Y, dYdx : callable
        ``Y(x, p) -> (..., n)`` and its exact Jacobian ``dYdx(x, p) -> (..., n, n)``.
    x : array_like, shape (..., n)
        Starting points.
    s : array_like, shape (M, ...)
        Flow "times"; ``s.shape[1:]`` broadcasts with ``x.shape[:-1]`` (each batch member may
        have its own samples, e.g. a batch of input amplitudes).
    p : object, optional
        Passed to ``Y`` and ``dYdx``.
    max_ds : float, optional
        Largest RK4 sub-step in ``s``; default ``(max s − min s)/256``.

    Returns
    -------
    phi : ndarray, shape (M, *B, n)
    jac : ndarray, shape (M, *B, n, n)
        ``jac[j, ..., a, b] = ∂φ_a/∂x_b`` at ``s[j]``; ``B`` is the broadcast batch shape.
    """
    check_callable(Y, "Y")
    check_callable(dYdx, "dYdx")
    x = check_state(x, "x")
    x, s = _prepare_samples(x, s)
    max_ds = _default_max_ds(s, max_ds)
    n = x.shape[-1]
    phi = np.empty(s.shape + (n,))
    jac = np.empty(s.shape + (n, n))
    for sign in (1.0, -1.0):
        part = np.where(sign * s > 0, s, 0.0)
        order = np.argsort(sign * part, axis=0, kind="stable")  # 0s first, then away from 0
        seq = np.take_along_axis(part, order, axis=0)
        vs, Js = _flow_pass(Y, dYdx, x, seq, p, max_ds, n)
        inv = np.argsort(order, axis=0, kind="stable")
        vs = np.take_along_axis(vs, inv[..., None], axis=0)
        Js = np.take_along_axis(Js, inv[..., None, None], axis=0)
        mask = (sign * s > 0) if sign > 0 else (s <= 0)
        phi[mask], jac[mask] = vs[mask], Js[mask]
    return phi, jac


def pullback(Z: Callable, Y: Callable, dYdx: Callable, x, s, p=None, *, max_ds=None):
    """Pullback ``F(x, s) = (Dφ^Y_s(x))⁻¹ Z(φ^Y_s(x))`` of the drift along the input flow.

    ``F(x, s) = Σ_k s^k/k! ad_Y^k Z(x)`` where that series converges; computed here exactly in
    ``s`` (up to the RK4 error of :func:`forcing_flow`), with ``np.linalg.solve``.

    Parameters
    ----------
    Z : callable
        Drift ``Z(x, p) -> (..., n)``.
    Y, dYdx, x, s, p, max_ds
        As in :func:`forcing_flow`.

    Returns
    -------
    ndarray, shape (M, *B, n)
    """
    check_callable(Z, "Z")
    phi, jac = forcing_flow(Y, dYdx, x, s, p, max_ds=max_ds)
    z = check_output(Z(phi, p), phi.shape, "Z")
    return np.linalg.solve(jac, z[..., None])[..., 0]


def pullback_average(
    Z: Callable, Y: Callable, dYdx: Callable, x, phi_samples, p=None, *, max_ds=None, weights=None
):
    """Exact VOC-averaged field ``F̄(x) = mean_j (Dφ^Y_{s_j})⁻¹ Z(φ^Y_{s_j}(x))``.

    With ``s_j = Φ(t_j)`` at uniform ``t_j`` over one period of a zero-mean input ``u``
    (``Φ = ∫_0^t u``), this is the periodic rectangle rule for ``⟨F(x, Φ(t))⟩_t`` — spectrally
    accurate when ``F`` is smooth along the sampled range — and needs no bracket series (so it
    is valid where the series diverges, e.g. with a steep smoothed sign function).

    Parameters
    ----------
    Z, Y, dYdx : callable
        ``Z(x, p)``, ``Y(x, p)`` and the exact Jacobian ``dYdx(x, p)`` of the system
        ``ẋ = Z(x) + Y(x) u(t)``.
    x : array_like, shape (..., n)
        States at which to evaluate the averaged field.
    phi_samples : array_like, shape (M, ...)
        Samples ``s_j``; ``phi_samples.shape[1:]`` broadcasts with ``x.shape[:-1]``.
    p : object, optional
        Passed to the fields.
    max_ds : float, optional
        Largest RK4 sub-step in ``s`` (see :func:`forcing_flow`).
    weights : array_like, shape (M,), optional
        Quadrature weights (normalised to sum 1); default equal weights.

    Returns
    -------
    ndarray, shape (*B, n)
    """
    F = pullback(Z, Y, dYdx, x, phi_samples, p, max_ds=max_ds)
    if weights is None:
        return F.mean(axis=0)
    w = np.asarray(weights, dtype=float)
    if w.shape != (F.shape[0],) or not np.all(np.isfinite(w)) or w.sum() == 0:
        raise ValueError(
            f"weights must be a finite array of shape ({F.shape[0]},) with nonzero sum"
        )
    w = w / w.sum()
    return np.tensordot(w, F, axes=(0, 0))


def voc_average_two_harmonic(
    Z: Callable,
    Y: Callable,
    dYdx: Callable,
    x,
    U1,
    U2,
    omega,
    p=None,
    n_samples: int = 2048,
    *,
    max_ds=None,
):
    """Exact VOC-averaged field for the input ``u = U1 cos ωt + U2 sin ωt``.

    Samples ``s_j = Φ(t_j)`` (:func:`two_harmonic_phi`) at ``t_j = j T/N``, ``T = 2π/ω``, and
    calls :func:`pullback_average`. ``U1``, ``U2`` and ``omega`` may be arrays broadcastable to
    the batch shape ``x.shape[:-1]`` (e.g. the perturbed inputs of :func:`linearize`).

    Parameters
    ----------
    Z, Y, dYdx, x, p, max_ds
        As in :func:`pullback_average`.
    U1, U2 : float or array_like
        Cosine and sine amplitudes of the input.
    omega : float or array_like
        Angular frequency (> 0).
    n_samples : int
        Number of time samples per period (the integrand can be sharp: ≥ 2000 recommended for
        steep smoothed sign functions).

    Returns
    -------
    ndarray, shape (*B, n)
    """
    n_samples = check_steps(n_samples, "n_samples")
    U1, U2, omega = (np.asarray(v, dtype=float) for v in (U1, U2, omega))
    for name, v in (("U1", U1), ("U2", U2), ("omega", omega)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite")
    bshape = np.broadcast_shapes(U1.shape, U2.shape, omega.shape)
    theta = (2.0 * np.pi / n_samples) * np.arange(n_samples).reshape((-1,) + (1,) * len(bshape))
    s = two_harmonic_phi(theta / omega, U1, U2, omega)  # ωt = θ
    return pullback_average(Z, Y, dYdx, x, s, p, max_ds=max_ds)


#: Names that moved to :mod:`analysis.equilibria` (old name -> new name); importing them from
#: here still works for one release, with a DeprecationWarning.
_MOVED = {"trim": "averaged_equilibrium", "linearize": "linearize"}


def __getattr__(name):
    if name in _MOVED:
        new = _MOVED[name]
        warnings.warn(f"analysis.averaging.{name} is deprecated; use analysis.equilibria.{new}",
                      DeprecationWarning, stacklevel=2)
        return getattr(equilibria, new)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
