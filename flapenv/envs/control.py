"""What a controller designer needs from an environment, as one object.

:class:`ControlModel` holds a task's target trim cycle (and the cycle its episodes start on), the
decision phases, the named states and inputs with their trim, scales, envelope and reward
weights, and the observation layout; it computes the linearised cycle maps over each decision
interval (:meth:`ControlModel.interval_maps`) and the averaged linear model at trim
(:meth:`ControlModel.averaged_model`), both cached. Controllers are designed from it and read
observations through :meth:`ControlModel.decode`, never through the environment's internals::

    model = ControlModel.from_env(gym.make("flapenv/HawkmothHover-v0").unwrapped)
    maps = model.interval_maps()          # Φ_j, Γ_j for the env's D decisions per wingbeat
    dev, j, a_prev = model.decode(obs)    # deviation [physical units], decision index, last action
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from analysis import linearize
from flapenv.registry import FLIERS, TASKS, alias_of

from analysis import averaged_equilibrium

__all__ = ["ControlModel", "IntervalMaps", "AveragedModel", "observation_layout", "decode_observation",
           "cycle_interval_maps", "as_control_model"]


# ---------------------------------------------------------------------------------------------
# linearised sampled-data dynamics on the cycle
# ---------------------------------------------------------------------------------------------
@dataclass
class IntervalMaps:
    """Linearised sampled-data dynamics over the ``D`` control intervals of one wingbeat:
    ``δx_{j+1} = Φ_j δx_j + Γ_j δu_j`` (inputs held over interval ``j``)."""

    Phi: np.ndarray  # (D, n, n)
    Gamma: np.ndarray  # (D, n, n_u)
    period: float

    @property
    def D(self) -> int:
        return self.Phi.shape[0]

    @property
    def monodromy(self) -> np.ndarray:
        M = np.eye(self.Phi.shape[1])
        for P in self.Phi:
            M = P @ M
        return M

    def wingbeat_input_matrix(self) -> np.ndarray:
        """``Γ = ∂x(T)/∂u`` for an input held over the whole wingbeat."""
        n = self.Phi.shape[1]
        G = np.zeros((n, self.Gamma.shape[2]))
        for P, Gj in zip(self.Phi, self.Gamma):
            G = P @ G + Gj
        return G


def cycle_interval_maps(advance, trim, u_trim, state_scale, action_scale, D: int, *, eps_x=None,
                        eps_u=None) -> IntervalMaps:
    """Central finite differences of the full periodic model over each of ``D`` control intervals.

    ``advance(t, x, u, h, n_steps)`` integrates a batch of states with inputs held (the
    environments' integrator). All ``D (2 n + 2 n_u)`` perturbed trajectories are integrated in
    one batched call.
    """
    tr = trim
    nodes = tr.n_nodes
    if nodes % D:
        raise ValueError(f"D must divide the trim grid ({nodes} steps), got {D}")
    m = nodes // D
    h = tr.period / nodes
    n, nu = len(state_scale), len(action_scale)
    ex = 1e-6 * np.maximum(state_scale, 1e-12) if eps_x is None else np.broadcast_to(eps_x, (n,))
    eu = 1e-4 * action_scale if eps_u is None else np.broadcast_to(eps_u, (nu,))
    ks = np.arange(D) * m
    x0 = tr.x[ks]  # (D, n)
    cols_x = np.concatenate([np.eye(n) * ex, -np.eye(n) * ex, np.zeros((2 * nu, n))])
    cols_u = np.concatenate([np.zeros((2 * n, nu)), np.eye(nu) * eu, -np.eye(nu) * eu])
    C = cols_x.shape[0]
    X = (x0[:, None, :] + cols_x[None]).reshape(D * C, n)
    U = np.broadcast_to(u_trim + cols_u[None], (D, C, nu)).reshape(D * C, nu)
    T0 = np.repeat(tr.t[ks], C)
    Xe = advance(T0, X, U, h, m).reshape(D, C, n)
    Phi = np.swapaxes((Xe[:, :n] - Xe[:, n:2 * n]) / (2 * ex[None, :, None]), 1, 2)
    Gam = np.swapaxes((Xe[:, 2 * n:2 * n + nu] - Xe[:, 2 * n + nu:]) / (2 * eu[None, :, None]), 1, 2)
    return IntervalMaps(Phi, Gam, tr.period)


# ---------------------------------------------------------------------------------------------
# averaged linear models at trim
# ---------------------------------------------------------------------------------------------
@dataclass
class AveragedModel:
    """``δẋ̄ = A δx̄ + B δu`` at the averaged trim ``x̄`` with inputs ``u`` (env units)."""

    A: np.ndarray
    B: np.ndarray
    x_bar: np.ndarray
    u_trim: np.ndarray
    eigenvalues: np.ndarray
    method: str
    success: bool
    message: str


def _hawkmoth_averaged(model) -> AveragedModel:
    """The **variation-of-constants** average (exact pullback average) of
    ``ẋ = Z(x) + Y(x) τ(t)``, ``τ = U1 cos ωt + U2 sin ωt``; inputs ``(U1, U2)`` [N·m] in the
    env's gauge ``U2 = 0``."""
    # the hawkmoth study module is imported on first use so that a bird env never loads it
    a = _study("hawkmoth").averaged_analysis(model.params, method="exact", gauge="U2=0")
    return AveragedModel(a.A, a.B, a.x, np.array([a.U1, a.U2]), a.eigenvalues,
                         "VOC (exact pullback average)", a.success, a.message)


def _bird_averaged(model, n_samples: int = 160) -> AveragedModel:
    """The **phase average** ``f̄(x, u) = (1/T) ∫ f(t, x, u) dt`` of the full vector field at a
    constant state (the bird's forcing is kinematic, not an additive input), inputs
    ``(A_sx [rad], r_sh_z [m])``, trimmed with the env's trim inputs; ``n_samples`` equal phases
    (the env's RK4 grid)."""
    T = model.trim.period
    t0 = model.trim.t[0]
    u0 = np.asarray(model.u_trim, float)

    def fbar(x, u):
        x = np.asarray(x, float)
        u = np.broadcast_to(np.asarray(u, float), x.shape[:-1] + (2,))
        ts = t0 + T * np.arange(n_samples) / n_samples
        X = np.broadcast_to(x, (n_samples,) + x.shape)
        U = np.broadcast_to(u, (n_samples,) + u.shape)
        tt = ts.reshape((-1,) + (1,) * (x.ndim - 1))
        return np.mean(model.rhs(np.broadcast_to(tt, X.shape[:-1]), X, U), axis=0)

    xg = model.trim.x[:-1].mean(axis=0)
    sol = averaged_equilibrium(fbar, xg, u0, free_states=[0, 1, 2, 3], free_inputs=[], x_scale=[1.0, 1.0, 1.0, 0.1])
    A, B = linearize(fbar, sol.x, u0, eps=np.array([1e-5, 1e-5, 1e-5, 1e-6, 1e-4, 1e-6]))
    ev = np.linalg.eigvals(A)
    return AveragedModel(A, B, np.asarray(sol.x), u0, ev[np.argsort(-ev.real)], "direct phase average",
                         bool(sol.success), str(sol.message))


#: how each flier is averaged (a flier without an entry has no averaged model)
AVERAGERS = {"hawkmoth": _hawkmoth_averaged, "bird": _bird_averaged}


def _study(flier_name):
    # imported on demand: one flier's averaging never compiles the other's kernels
    return importlib.import_module(f"flapenv.studies.{flier_name}")


# ---------------------------------------------------------------------------------------------
# observations
# ---------------------------------------------------------------------------------------------
def observation_layout(n_state: int, n_action: int) -> dict:
    """The environments' observation ``[δx/s, cos φ, sin φ, a_prev]`` as ``name -> slice``."""
    n, na = int(n_state), int(n_action)
    return {"deviation": slice(0, n), "phase": slice(n, n + 2), "previous_action": slice(n + 2, n + 2 + na)}


def decode_observation(obs, layout, state_scale, decisions: int):
    """``(δx (B, n) physical units, j (B,), on_decision (B,), a_prev (B, n_a), single)`` of an
    observation or a batch: ``j`` the index of the nearest of ``decisions`` equally spaced phases
    per wingbeat, ``on_decision`` whether the phase is one of them, ``single`` whether ``obs``
    was one observation (1-D)."""
    obs = np.asarray(obs, dtype=float)
    single = obs.ndim == 1
    o = obs[None] if single else obs
    c = o[:, layout["phase"]]
    phase = np.mod(np.arctan2(c[:, 1], c[:, 0]) / (2 * np.pi), 1.0)
    pd = phase * decisions
    j = np.rint(pd).astype(int) % decisions
    on = np.abs(pd - np.rint(pd)) < 1e-4
    return o[:, layout["deviation"]] * state_scale, j, on, o[:, layout["previous_action"]], single


# ---------------------------------------------------------------------------------------------
# the model
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ControlModel:
    """What a controller designer needs from one environment (see the module docstring).

    Attributes
    ----------
    flier : Flier
        The physics (:class:`flapenv.models.protocol.Flier`).
    flier_name, task_alias : str
        ``"hawkmoth"`` / ``"bird"``; the task's alias in :data:`flapenv.registry.TASKS` (None for
        a task that is not registered).
    trim, start_trim : TrimCycle
        The target cycle (deviations, reward and success are about it) and the one episodes
        start on (``trim`` for the regulation tasks).
    decisions_per_wingbeat : int
        ``D``: decisions at the phases ``j/D``, inputs held in between.
    state_names, input_names : tuple of str
    u_trim, action_scale : arrays (n_u,)
        Trim inputs and the input deviation at action ±1 (model units).
    state_scale, envelope, reward_weights : arrays (n,)
        Observation scale, termination envelope, reward weights of the deviation.
    effort_weight : float
    obs_layout : dict
        ``name -> slice`` of the observation: ``deviation`` (δx/s), ``phase`` (cos, sin),
        ``previous_action``.
    """

    flier: object
    flier_name: str
    task_alias: Optional[str]
    trim: object
    start_trim: object
    decisions_per_wingbeat: int
    state_names: tuple
    input_names: tuple
    u_trim: np.ndarray
    action_scale: np.ndarray
    state_scale: np.ndarray
    envelope: np.ndarray
    reward_weights: np.ndarray
    effort_weight: float
    obs_layout: dict
    _cache: dict = field(default_factory=dict, init=False, repr=False)

    # -- construction ----------------------------------------------------------------------------
    @classmethod
    def from_task(cls, task, decisions_per_wingbeat: Optional[int] = None, task_alias: Optional[str] = None):
        """The model of a :class:`~flapenv.envs.core.FlierTask` at ``decisions_per_wingbeat``
        (default: the flier's, :data:`flapenv.registry.FLIERS`)."""
        name = task.flier.name
        D = FLIERS[name].decisions_per_wingbeat if decisions_per_wingbeat is None else decisions_per_wingbeat
        if task_alias is None:
            task_alias = _alias_of_task_name(getattr(task, "name", None))
        return cls(flier=task.flier, flier_name=name, task_alias=task_alias, trim=task.trim,
                   start_trim=task.start_trim if task.start_trim is not None else task.trim,
                   decisions_per_wingbeat=int(D), state_names=tuple(task.state_names),
                   input_names=tuple(task.action_names), u_trim=np.asarray(task.u_trim, float),
                   action_scale=np.asarray(task.action_scale, float), state_scale=np.asarray(task.state_scale, float),
                   envelope=np.asarray(task.envelope, float), reward_weights=np.asarray(task.reward_weights, float),
                   effort_weight=float(task.effort_weight),
                   obs_layout=observation_layout(task.n_state, task.n_action))

    @classmethod
    def from_env(cls, env):
        """The model of an environment (scalar or vector, ``env.unwrapped``): its task and its
        decisions per wingbeat."""
        spec = getattr(env, "spec", None)
        alias = None
        if spec is not None:
            try:
                alias = alias_of(spec.id)
            except ValueError:
                alias = None
        return cls.from_task(env.task, env.cfg.decisions_per_wingbeat, alias)

    # -- sizes and the integrator ----------------------------------------------------------------
    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def n_action(self) -> int:
        return len(self.input_names)

    @property
    def params(self):
        return self.flier.params

    @property
    def period(self) -> float:
        return self.trim.period

    @property
    def decision_interval(self) -> float:
        """The time between decisions [s] (the env's step)."""
        nodes = self.trim.n_nodes
        return (nodes // self.decisions_per_wingbeat) * (self.trim.period / nodes)

    def rhs(self, t, x, u, wind=None, mods=None):
        """The flier's vector field."""
        return self.flier.f(t, x, u, wind=wind, mods=mods)

    def advance(self, t, x, u, h, n_steps, wind=None, mods=None):
        """``n_steps`` RK4 steps of the full model with inputs held (the environments' integrator)."""
        return self.flier.advance(np.asarray(t, float), x, u, h, n_steps, wind=wind, mods=mods).x

    # -- linear models ---------------------------------------------------------------------------
    def interval_maps(self, eps_x=None, eps_u=None, *, decisions: Optional[int] = None) -> IntervalMaps:
        """The cycle maps ``Φ_j, Γ_j`` over each of the ``decisions`` (default ``D``) control
        intervals of the wingbeat (:func:`cycle_interval_maps`); cached for the default steps."""
        D = self.decisions_per_wingbeat if decisions is None else int(decisions)
        if eps_x is not None or eps_u is not None:
            return cycle_interval_maps(self.advance, self.trim, self.u_trim, self.state_scale, self.action_scale,
                                       D, eps_x=eps_x, eps_u=eps_u)
        key = ("interval_maps", D)
        if key not in self._cache:
            self._cache[key] = cycle_interval_maps(self.advance, self.trim, self.u_trim, self.state_scale,
                                                   self.action_scale, D)
        return self._cache[key]

    def averaged_model(self) -> AveragedModel:
        """The averaged linear model at trim (hawkmoth: variation-of-constants average; bird:
        phase average of the vector field); cached."""
        if "averaged" not in self._cache:
            fn = AVERAGERS.get(self.flier_name)
            if fn is None:
                raise ValueError(f"no averaged model for the {self.flier_name!r} flier; known: {tuple(AVERAGERS)}")
            self._cache["averaged"] = fn(self)
        return self._cache["averaged"]

    # -- observations ----------------------------------------------------------------------------
    def decode(self, obs, decisions: Optional[int] = None):
        """``(deviation in physical units, decision index j, previous action)`` of an observation
        (1-D) or a batch (2-D); ``j`` among ``decisions`` (default ``D``) phases per wingbeat."""
        dev, j, _, a_prev, single = decode_observation(obs, self.obs_layout, self.state_scale,
                                                       self.decisions_per_wingbeat if decisions is None else decisions)
        return (dev[0], j[0], a_prev[0]) if single else (dev, j, a_prev)


def _alias_of_task_name(name):
    """The registered alias whose id names the task (``flapenv/<name>-v0``), or None."""
    for spec in TASKS.values():
        if spec.id.split("/")[-1].rsplit("-v", 1)[0] == name:
            return spec.alias
    return None


def as_control_model(obj, decisions_per_wingbeat: Optional[int] = None) -> ControlModel:
    """A :class:`ControlModel` from itself, an environment (``.task`` and ``.cfg``) or a task."""
    if isinstance(obj, ControlModel):
        return obj
    if hasattr(obj, "cfg") and hasattr(obj, "task"):
        return ControlModel.from_env(obj)
    return ControlModel.from_task(obj, decisions_per_wingbeat)
