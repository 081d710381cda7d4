"""Constrained periodic MPC on the cycle map, solved by OSQP.

The prediction model is the periodic linear model the Floquet-LQR uses
(:meth:`flapenv.envs.control.ControlModel.interval_maps`): ``δx_{i+1} = Φ_{j+i} δx_i + Γ_{j+i} δu_i`` with
the phase index taken modulo ``D``. At each decision (phase ``j``, measured deviation ``δx_0``)
the controller solves, in normalised coordinates ``x̃ = δx/s``, ``ũ = δu/a_max`` (the env's
observation and action units),

    minimise   Σ_{i<N} (x̃_iᵀ Q̃ x̃_i + ũ_iᵀ R̃ ũ_i) + x̃_Nᵀ P̃_{j+N} x̃_N + Σ_i (ρ₁ 1ᵀσ_i + ρ₂ σ_iᵀσ_i)
    subject to the cycle map, ``−1 ≤ ũ_i ≤ 1`` (the action bounds, hard) and
               ``|x̃_i| ≤ f · envelope/s + σ_i``, ``σ_i ≥ 0`` (the state envelope, soft),

and applies ``ũ_0``. ``P̃_j`` is the stationary periodic Riccati solution of the same ``Q, R``
(:func:`controllers.designs.linear.periodic_dlqr`), so without active constraints the first move is
exactly the Floquet-LQR's ``−K_j δx_0`` (principle of optimality), and the MPC differs from
the LQR only where the bounds bite. ``Q``, ``R`` default to the reward-matched weights.

One OSQP problem per start phase ``j`` (the matrices depend on the phase only); a decision
updates the equality bound that carries ``x̃_0`` and warm-starts from the caller's previous
solution shifted by one step, so the factorisation is reused across decisions and members.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import time

import numpy as np
import scipy.sparse as sp

from flapenv.envs.control import as_control_model

from .linear import periodic_dlqr, task_weights

__all__ = ["PeriodicMPC", "quiet_c_stdout"]


@contextlib.contextmanager
def quiet_c_stdout():
    """Silence C-level writes to stdout (OSQP's polish step prints a line per solve when no
    constraint is active, whatever ``verbose``); Python's own stdout is flushed first."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, ValueError, OSError):
        fd = 1
    try:
        fflush = ctypes.CDLL(None).fflush  # C stdio buffers (stdout is block-buffered in a pipe)
    except (OSError, AttributeError):  # no C library handle (e.g. Windows): only the redirection
        fflush = lambda _: None
    sys.stdout.flush()
    saved = os.dup(fd)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        fflush(None)
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


class PeriodicMPC:
    """Constrained MPC on the periodic cycle map (see the module docstring).

    Parameters
    ----------
    Phi, Gamma : arrays (D, n, n), (D, n, n_u)
        The cycle map in physical units (:class:`flapenv.envs.control.IntervalMaps`).
    Q, R : arrays
        Stage weights in physical units.
    state_scale, action_scale, envelope : arrays (n,), (n_u,), (n,)
    horizon : int
        Prediction horizon ``N`` in decisions.
    envelope_fraction : float
        The soft state bound is this fraction of the env's termination envelope.
    slack_linear, slack_quadratic : float
        ``ρ₁``, ``ρ₂``: penalties of the envelope slack (normalised units). The linear term makes
        the penalty exact: the bound holds whenever it can.
    eps : float
        OSQP's absolute and relative tolerances.
    """

    def __init__(self, Phi, Gamma, Q, R, state_scale, action_scale, envelope, *, horizon=12,
                 envelope_fraction=0.8, slack_linear=1e3, slack_quadratic=1e2, eps=1e-8, max_iter=4000,
                 polish=True):
        import osqp

        Phi, Gamma = np.asarray(Phi, float), np.asarray(Gamma, float)
        if Phi.ndim == 2:
            Phi, Gamma = Phi[None], Gamma[None]
        D, n, _ = Phi.shape
        nu = Gamma.shape[2]
        N = int(horizon)
        if N < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon!r}")
        if not (0 < float(envelope_fraction) <= 1.0):
            raise ValueError(f"envelope_fraction must be in (0, 1], got {envelope_fraction!r}")
        s, a = np.asarray(state_scale, float), np.asarray(action_scale, float)
        self.D, self.n, self.n_u, self.N = D, n, nu, N
        self.s, self.a = s, a
        self.K, P = periodic_dlqr(Phi, Gamma, Q, R)
        Si, S, A = np.diag(1 / s), np.diag(s), np.diag(a)
        self.Phi_n = np.einsum("ik,jkl,lm->jim", Si, Phi, S)
        self.Gam_n = np.einsum("ik,jkl,lm->jim", Si, Gamma, A)
        Qn, Rn = S @ Q @ S, A @ R @ A
        Pn = np.einsum("ik,jkl,lm->jim", S, P, S)
        self.x_bound = float(envelope_fraction) * np.asarray(envelope, float) / s
        self.slack = (float(slack_linear), float(slack_quadratic))
        nx, nuu, ns = N * n, N * nu, N * n
        self.nz = nx + nuu + ns
        self._ix, self._iu, self._is = 0, nx, nx + nuu
        self.problems = []
        settings = dict(verbose=False, eps_abs=eps, eps_rel=eps, max_iter=int(max_iter), polishing=bool(polish),
                        warm_starting=True, adaptive_rho=True, polish_refine_iter=5)
        for j in range(D):
            Pm, q, Am, l, u = self._qp(j, Qn, Rn, Pn)
            prob = osqp.OSQP()
            prob.setup(Pm, q, Am, l, u, **settings)
            self.problems.append({"solver": prob, "l": l, "u": u})
        self._polish = bool(polish)

    @classmethod
    def from_model(cls, control_model, *, maps=None, D=None, Q=None, R=None, horizon_wingbeats=3, **kw):
        """The MPC of a ControlModel (or a task) at its decisions per wingbeat (or ``D``),
        reward-matched weights, a horizon of ``horizon_wingbeats`` wingbeats."""
        task = as_control_model(control_model)
        if maps is None:
            maps = task.interval_maps(decisions=D)
        Q0, R0 = task_weights(task)
        Q = Q0 if Q is None else Q
        R = R0 if R is None else R
        kw.setdefault("horizon", int(round(horizon_wingbeats * maps.D)))
        return cls(maps.Phi, maps.Gamma, Q, R, task.state_scale, task.action_scale, task.envelope, **kw)

    from_task = from_model  # the name of earlier versions

    # -- the QP for start phase j -----------------------------------------------------------------
    def _qp(self, j, Qn, Rn, Pn):
        D, n, nu, N = self.D, self.n, self.n_u, self.N
        r1, r2 = self.slack
        # cost: x̃_1..x̃_N (stage Q, terminal P at phase j+N), ũ_0..ũ_{N-1}, slacks
        blocks = [Qn] * (N - 1) + [Pn[(j + N) % D]]
        Hx = sp.block_diag(blocks)
        Hu = sp.kron(sp.eye(N), Rn)
        Hs = r2 * sp.eye(N * n)
        H = 2.0 * sp.block_diag([Hx, Hu, Hs], format="csc")
        q = np.concatenate([np.zeros(N * n + N * nu), r1 * np.ones(N * n)])
        # dynamics: x̃_{i+1} − Φ̃ x̃_i − Γ̃ ũ_i = 0 (i = 0: = Φ̃_j x̃_0, set per solve)
        Ax = sp.eye(N * n, format="lil")
        for i in range(1, N):
            Ax[i * n:(i + 1) * n, (i - 1) * n:i * n] = -self.Phi_n[(j + i) % D]
        Au = sp.block_diag([-self.Gam_n[(j + i) % D] for i in range(N)])
        Aeq = sp.hstack([Ax.tocsc(), Au, sp.csc_matrix((N * n, N * n))])
        # input bounds
        Ain = sp.hstack([sp.csc_matrix((N * nu, N * n)), sp.eye(N * nu), sp.csc_matrix((N * nu, N * n))])
        # soft envelope: x̃ − σ ≤ b, x̃ + σ ≥ −b, σ ≥ 0
        I, Z = sp.eye(N * n), sp.csc_matrix((N * n, N * nu))
        Aup = sp.hstack([I, Z, -I])
        Alo = sp.hstack([I, Z, I])
        As = sp.hstack([sp.csc_matrix((N * n, N * n)), Z, I])
        Am = sp.vstack([Aeq, Ain, Aup, Alo, As], format="csc")
        b = np.tile(self.x_bound, N)
        inf = np.full(N * n, np.inf)
        l = np.concatenate([np.zeros(N * n), -np.ones(N * nu), -inf, -b, np.zeros(N * n)])
        u = np.concatenate([np.zeros(N * n), np.ones(N * nu), b, inf, inf])
        return H, q, Am, l, u

    # -- one decision -------------------------------------------------------------------------------
    def shift(self, z, j):
        """The warm start for the next decision (phase ``j + 1``) from the solution ``z`` found
        at phase ``j``: states, inputs and slacks moved one step, the last step continued with
        the Floquet-LQR (``ũ = −K̃ x̃``)."""
        n, nu, N, D = self.n, self.n_u, self.N, self.D
        X = z[self._ix:self._iu].reshape(N, n)
        U = z[self._iu:self._is].reshape(N, nu)
        Sg = z[self._is:].reshape(N, n)
        jN = (j + N) % D
        Kn = (self.K[jN] * self.s[None, :]) / self.a[:, None]  # gain in normalised units
        uN = np.clip(-Kn @ X[-1], -1, 1)
        xN1 = self.Phi_n[jN] @ X[-1] + self.Gam_n[jN] @ uN
        X2 = np.vstack([X[1:], xN1])
        U2 = np.vstack([U[1:], uN])
        S2 = np.vstack([Sg[1:], np.maximum(np.abs(xN1) - self.x_bound, 0.0)])
        return np.concatenate([X2.ravel(), U2.ravel(), S2.ravel()])

    def solve(self, dx, j, warm=None, quiet=True):
        """The first move ``ũ_0`` (normalised action, in [−1, 1]) for the deviation ``dx``
        (physical units) at phase ``j`` (0 … D−1).

        ``warm``: what a previous call returned in ``info["warm"]`` (the solution at phase
        ``j − 1``, shifted), or None. Returns ``(action, info)`` with ``status``, ``solve_time``
        [s] (update, warm start and solve, wall clock), ``iterations``, ``solution`` (the full
        QP solution: ``x̃_1..x̃_N``, ``ũ_0..ũ_{N−1}``, slacks), ``warm``.
        """
        j = int(j) % self.D
        pr = self.problems[j]
        x0 = np.asarray(dx, float) / self.s
        l, u = pr["l"], pr["u"]
        b0 = self.Phi_n[j] @ x0
        l[:self.n] = b0
        u[:self.n] = b0
        t0 = time.perf_counter()
        solver = pr["solver"]
        solver.update(l=l, u=u)
        if warm is not None and warm[0] == j:
            solver.warm_start(x=warm[1])
        if quiet and self._polish:
            with quiet_c_stdout():
                res = solver.solve(raise_error=False)  # a failed solve falls back (below), never raises
        else:
            res = solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        z = np.asarray(res.x, float)
        # solved, solved inaccurate, or the last iterate at the iteration limit (feasible for the
        # hard input bounds up to the tolerance, and clipped below)
        ok = res.info.status_val in (1, 2, -2) and z.size == self.nz and np.all(np.isfinite(z))
        if ok:
            u0 = z[self._iu:self._iu + self.n_u]
        else:  # a failed solve falls back on the Floquet-LQR
            Kn = (self.K[j] * self.s[None, :]) / self.a[:, None]
            u0 = -Kn @ x0
            z = None
        act = np.clip(u0, -1.0, 1.0)
        warm_next = None if z is None else ((j + 1) % self.D, self.shift(z, j))
        return act, {"status": res.info.status, "solve_time": dt, "iterations": int(res.info.iter),
                     "solution": z, "warm": warm_next, "raw_action": u0}

    def lqr_action(self, dx, j):
        """The Floquet-LQR's normalised action ``−K_j δx / a_max`` (unclipped), for comparison."""
        return -(self.K[int(j) % self.D] @ np.asarray(dx, float)) / self.a
