"""The multiple-shooting problem: unknowns, residual and Jacobian.

The unknowns are the node states ``x_0 … x_{S−1}`` (and the free parameters ``θ``), measured
in units of ``scale`` (``theta_scale``): ``z = [x_k / scale, θ / theta_scale]``. The residual is
``E = [(φ_k(x_k) − x_{k+1}) / scale, (condition − target) / condition.scale]`` with
``x_S ≡ x_0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple, Optional, Union

import numpy as np
import scipy.sparse as sps

from ..integrate import Flow, check_state, fd_param_sensitivity, fd_stm, rk4, rk4_variational

#: ``linear_solver="auto"`` assembles the Jacobian densely up to this many unknowns
#: (``S·n + k``) and as a sparse matrix above it.
DENSE_MAX_UNKNOWNS = 256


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


class Iterate(NamedTuple):
    """A point of the unknown space: node states ``(S, n)`` and free parameters ``(k,)``."""

    points: np.ndarray
    theta: np.ndarray


class Evaluation(NamedTuple):
    """Residual (and Jacobian) at an iterate, with the flow they were computed from."""

    residual: np.ndarray
    flow: Flow
    condition_values: np.ndarray
    jacobian: Optional[Union[np.ndarray, sps.csr_matrix]] = None

    def is_finite(self) -> bool:
        """Residual and (if present) Jacobian entries all finite."""
        jac = self.jacobian.data if sps.issparse(self.jacobian) else self.jacobian
        return bool(np.all(np.isfinite(self.residual)) and (jac is None or np.all(np.isfinite(jac))))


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


class ShootingProblem:
    """Multiple-shooting residual ``E(z)`` of a T-periodic orbit and its Jacobian ``∂E/∂z``.

    The arguments are those of :func:`analysis.shoot`, already validated there (this class
    does not check them again). ``n`` is the state dimension.

    Parameters
    ----------
    sparse : bool
        Assemble the Jacobian as a CSR matrix instead of a dense array. Both come from the
        same list of blocks (:meth:`jacobian_blocks`), so they hold the same entries.

    Attributes
    ----------
    t_nodes : ndarray, shape (S,)
        Node times ``t0 + k T/S``.
    m : int
        RK4 steps per segment, ``ceil(n_steps / S)``.
    p0 : object
        Parameter object at the initial free parameters (``make_p(theta0)``), else ``p``.
    """

    def __init__(self, f: Callable, T: float, n: int, *, n_segments: int, n_steps: int,
                 t0: float = 0.0, p=None, dfdx: Optional[Callable] = None, jac: str = "fd",
                 theta0=None, make_p: Optional[Callable] = None, conditions=(), scale=None,
                 theta_scale=None, eps=None, theta_eps=None, batched_theta: bool = False,
                 sparse: bool = False):
        self.f, self.T, self.n, self.S = f, T, n, n_segments
        self.dfdx, self.jac, self.make_p = dfdx, jac, make_p
        self.free = theta0 is not None
        self.theta0 = np.atleast_1d(np.asarray(theta0, dtype=float)) if self.free else np.zeros(0)
        self.k = self.theta0.size
        self.p0 = make_p(self.theta0) if self.free else p
        self.conditions = tuple(conditions)
        self.sc = np.ones(n) if scale is None else np.broadcast_to(np.asarray(scale, float), (n,)).copy()
        self.tsc = (np.ones(self.k) if theta_scale is None
                    else np.broadcast_to(np.asarray(theta_scale, float), (self.k,)))
        self.eps = eps
        self.th_eps = 1e-6 * np.maximum(np.abs(self.theta0), self.tsc) if theta_eps is None else theta_eps
        self.sparse = bool(sparse)
        self.m = math.ceil(n_steps / n_segments)
        self.tau = T / n_segments
        self.t0 = t0
        self.t_nodes = t0 + self.tau * np.arange(n_segments)
        self.nxt = np.roll(np.arange(n_segments), -1)
        self.csc = np.array([c.scale for c in self.conditions], dtype=float)
        self.targets = np.array([c.value if isinstance(c, FixedCondition) else c.target
                                 for c in self.conditions])
        self.need_traj = any(isinstance(c, MeanCondition) for c in self.conditions)
        # with batched_theta the free parameters ride along as constant extra states, so the
        # state and parameter columns come from one batched integration
        self.fused = self.free and batched_theta and jac == "fd"

    @property
    def n_unknowns(self) -> int:
        return self.S * self.n + self.k

    @property
    def n_residuals(self) -> int:
        return self.S * self.n + len(self.conditions)

    @property
    def linear_solver(self) -> str:
        return "sparse" if self.sparse else "dense"

    def params(self, theta):
        """The parameter object at ``theta`` (the fixed ``p`` when nothing is free)."""
        return self.make_p(theta) if self.free else self.p0

    # ---------------------------------------------------------------- initial guess
    def initial_points(self, x_guess):
        """Node states from the guess: ``(S, n)`` as given, or ``(n,)`` integrated node to node.

        Returns ``(points, message)``; ``message`` is not None when the vector field turned
        non-finite while filling the nodes (the solver then reports it instead of raising).
        """
        S, tau, m, tn = self.S, self.tau, self.m, self.t_nodes
        xg = check_state(x_guess, "x_guess")
        if xg.ndim == 1:
            pts = np.full((S, xg.size), np.nan)
            pts[0] = xg
            for k in range(1, S):
                with np.errstate(over="ignore", invalid="ignore"):
                    pts[k] = rk4(self.f, tn[k - 1], pts[k - 1], tn[k - 1] + tau, m, self.p0).x
                if not np.all(np.isfinite(pts[k])):
                    return pts, (
                        f"the vector field turned non-finite while filling the nodes from the (n,) guess: "
                        f"integrating segment {k - 1} (t = {tn[k - 1]:.6g} to {tn[k - 1] + tau:.6g}) "
                        f"gives a non-finite state"
                    )
            return pts, None
        if xg.shape != (S, self.n):
            raise ValueError(f"x_guess must have shape (n,) or ({S}, n), got {xg.shape}")
        return xg.copy(), None

    # ---------------------------------------------------------------- residual and Jacobian
    def advance(self, it: Iterate, dz) -> Iterate:
        """The iterate ``z + dz`` (``dz`` in scaled unknowns)."""
        N = self.S * self.n
        return Iterate(it.points + (dz[:N].reshape(self.S, self.n) * self.sc[None, :]),
                       it.theta + dz[N:] * self.tsc)

    def evaluate(self, it: Iterate, with_jac: bool = True) -> Evaluation:
        """Residual at ``it``, and with ``with_jac`` the Jacobian ``∂E/∂z``."""
        # overflow on the way to a non-finite residual is not an error here: the solver checks
        # finiteness and reports it (status 3) or rejects the step
        with np.errstate(over="ignore", invalid="ignore"):
            fl, sens = self._flows(it, with_jac)
            R, cvals = self._residual(it.points, fl)
            J = self._assemble(self.jacobian_blocks(fl, sens)) if with_jac else None
        return Evaluation(R, fl, cvals, J)

    def _augmented(self, t, y, _):
        dy = np.zeros(y.shape)
        dy[..., : self.n] = self.f(t, y[..., : self.n], self.make_p(y[..., self.n :]))
        return dy

    def _flows(self, it: Iterate, with_jac: bool):
        """Segment flows (with state-transition matrices when ``with_jac``) and, with free
        parameters, their sensitivities ``∂x/∂θ``."""
        points, theta = it
        S, n, k, m = self.S, self.n, self.k, self.m
        pp = self.params(theta)
        t_end = self.t_nodes + self.tau
        if not with_jac:
            return rk4(self.f, self.t_nodes, points, t_end, m, pp, trajectory=self.need_traj), None
        if self.fused:
            y0 = np.concatenate([points, np.broadcast_to(theta, (S, k))], axis=-1)
            e = np.concatenate([_state_eps(points) if self.eps is None else np.broadcast_to(self.eps, (S, n)),
                                np.broadcast_to(self.th_eps, (S, k))], -1)
            xe, Ja, ta, xsa, Jsa = _fd_aug(self._augmented, self.t_nodes, y0, t_end, m, e)
            fl = Flow(x=xe[:, :n], stm=Ja[:, :n, :n], t=ta, xs=xsa[..., :n], stms=Jsa[..., :n, :n])
            return fl, Flow(x=fl.x, dxdp=Ja[:, :n, n:], stms=Jsa[..., :n, n:])
        if self.jac == "variational":
            fl = rk4_variational(self.f, self.dfdx, self.t_nodes, points, t_end, m, pp, trajectory=True)
        else:
            fl = fd_stm(self.f, self.t_nodes, points, t_end, m, pp, eps=self.eps, trajectory=True)
        sens = None
        if self.free:
            sens = fd_param_sensitivity(self.f, self.t_nodes, points, t_end, m, theta, self.make_p,
                                        eps=self.th_eps, trajectory=self.need_traj)
        return fl, sens

    def _residual(self, points, fl):
        cont = (fl.x - points[self.nxt]) / self.sc
        cvals = np.zeros(len(self.conditions))
        h = self.tau / self.m
        for i, c in enumerate(self.conditions):
            if isinstance(c, FixedCondition):
                cvals[i] = points[c.node, c.index]
            else:
                cvals[i] = np.sum(c.values(fl.t[:-1], fl.xs[:-1])) * h / self.T
        if not self.conditions:
            return cont.ravel(), cvals
        return np.concatenate([cont.ravel(), (cvals - self.targets) / self.csc]), cvals

    def jacobian_blocks(self, fl, sens):
        """The non-zero blocks of ``∂E/∂z`` as ``(rows, cols, values, summed)`` index triplets.

        S diagonal blocks ``Φ_k`` and S identity blocks on the cyclic super-diagonal (these two
        overlap when S = 1, giving ``Φ − I``: ``summed``), then the condition rows and the
        parameter columns (each entry written once).
        """
        S, n, k, sc, tsc = self.S, self.n, self.k, self.sc, self.tsc
        N = S * n
        h = self.tau / self.m
        ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        base = np.arange(S)[:, None, None] * n
        blocks = [
            ((base + ii).ravel(), (base + jj).ravel(),
             (fl.stm * sc[None, None, :] / sc[None, :, None]).ravel(), True),
            ((np.arange(S)[:, None] * n + np.arange(n)).ravel(),
             (self.nxt[:, None] * n + np.arange(n)).ravel(), -np.ones(N), True),
        ]
        grads = {}
        for i, c in enumerate(self.conditions):
            if isinstance(c, FixedCondition):
                blocks.append((np.array([N + i]), np.array([c.node * n + c.index]),
                               np.array([sc[c.index] / c.scale]), False))
            else:
                grads[i] = c.gradient(fl.t[:-1], fl.xs[:-1])  # (m, S, n)
                dmean = np.einsum("jsn,jsnk->sk", grads[i], fl.stms[:-1]) * h / self.T
                blocks.append((np.full(N, N + i), np.arange(N),
                               (dmean * sc[None, :]).ravel() / c.scale, False))
        if self.free:
            blocks.append((np.repeat(np.arange(N), k), np.tile(N + np.arange(k), N),
                           ((sens.dxdp / sc[None, :, None]).reshape(N, k) * tsc[None, :]).ravel(), False))
            for i, c in enumerate(self.conditions):
                if isinstance(c, MeanCondition):
                    dm = np.einsum("jsn,jsnk->k", grads[i], sens.stms[:-1]) * h / self.T
                    blocks.append((np.full(k, N + i), N + np.arange(k), dm * tsc / c.scale, False))
        return blocks

    def _assemble(self, blocks):
        """The Jacobian from its blocks: a CSR matrix if ``sparse``, else a dense array."""
        shape = (self.n_residuals, self.n_unknowns)
        if self.sparse:
            # duplicates (S = 1: Φ − I on one block) are summed by the COO -> CSR conversion
            rows, cols, vals = (np.concatenate([b[i] for b in blocks]) for i in range(3))
            return sps.coo_matrix((vals, (rows, cols)), shape=shape).tocsr()
        J = np.zeros(shape)
        for rows, cols, vals, summed in blocks:
            if summed:
                J[rows, cols] += vals
            else:  # written once (assignment keeps the sign of an exact zero, as a sum would not)
                J[rows, cols] = vals
        return J
