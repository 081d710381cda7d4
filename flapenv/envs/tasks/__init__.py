"""The runtime tasks (one module per flier, :mod:`.hawkmoth` and :mod:`.bird`): a flier model, the cycles it starts on and regulates to, and the
declarations of :mod:`flapenv.registry` as arrays (what the simulation core and a controller
designer read as ``env.unwrapped.task``)."""

from __future__ import annotations

import importlib
import math
from typing import Optional

import numpy as np

from ... import checks
from ...models.protocol import Flier
from .._kernels import announce_compile
from ...registry import FlierSpec, Randomizable, TaskSpec
from ...trimming import flier_of, mismatch, trim_for
from ...cycles import TrimCycle

__all__ = ["FlierTask", "Randomizable", "resolve_trim", "build_task", "load_class"]


def load_class(path: str):
    """The attribute named by ``"module:attribute"``."""
    module, _, attr = path.partition(":")
    return getattr(importlib.import_module(module), attr)


class FlierTask:
    """The model-specific declarations of an environment as arrays.

    Subclasses name their flier's declaration in ``spec`` (the class attributes below are filled
    from it) and set ``flier``, ``trim``, ``u_trim`` and ``action_scale`` in ``__init__``.
    """

    spec: FlierSpec
    name: str
    state_names: tuple
    action_names: tuple
    flier: Flier
    trim: TrimCycle
    u_trim: np.ndarray  # (n_u,) trim inputs, model units
    action_scale: np.ndarray  # (n_u,) input deviation at action = ±1, model units
    state_scale: np.ndarray  # (n,) typical deviation: observation normalisation and reward
    envelope: np.ndarray  # (n,) |deviation| beyond which the episode terminates
    reward_weights: np.ndarray  # (n,)
    effort_weight: float = 0.05
    #: the cycle an episode starts on, if not the reference ``trim`` (tasks beyond regulation:
    #: start on hover / level flight, regulate to a shifted or climbing cycle); same grid as
    #: ``trim``. The observation, reward, termination and success are always about ``trim``.
    start_trim: Optional[TrimCycle] = None
    randomizable: dict = {}  # name -> Randomizable
    wind_components: tuple = (0, 1)  # wind components the model feels (0 forward, 1 down)

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        s = cls.__dict__.get("spec")
        if s is not None:  # the flier's declaration as the class's arrays
            cls.state_names = tuple(s.state_names)
            cls.action_names = tuple(s.action_names)
            cls.state_scale = np.array(s.state_scale, dtype=float)
            cls.envelope = np.array(s.envelope, dtype=float)
            cls.reward_weights = np.array(s.reward_weights, dtype=float)
            cls.effort_weight = float(s.effort_weight)
            cls.randomizable = dict(s.randomizable)
            cls.wind_components = tuple(s.wind_components)

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def n_action(self) -> int:
        return len(self.action_names)

    @property
    def params(self):
        return self.flier.params

    def rhs(self, t, x, u, wind=None, mods=None) -> np.ndarray:
        """The flier's vector field (``mods``: a :class:`~flapenv.models.protocol.Mods`)."""
        return self.flier.f(t, x, u, wind=wind, mods=mods)

    def advance(self, t, x, u, h, n_steps, wind=None, mods=None) -> np.ndarray:
        """``n_steps`` RK4 steps of the full model with inputs held (returns the states; a
        member that turned non-finite is frozen, see :meth:`Flier.advance`)."""
        return self.flier.advance(np.asarray(t, float), x, u, h, n_steps, wind=wind, mods=mods).x

    def side_view(self, t, x, u) -> list:
        """Polylines ``[(points (k, 2) in metres, x forward / z up), kind]`` of one flier."""
        raise NotImplementedError

    def view_centre(self, t, x_ref):
        return np.zeros(2)

    #: (kind, label) of the side view's polylines, for the frame's legend.
    legend: tuple = ()

    def action_labels(self) -> tuple:
        """What ±1 of each action means physically (the frame's action bars)."""
        return tuple(f"{n} ±{_short(s)}" for n, s in zip(self.action_names, self.action_scale))

    def top_view(self, t, x, u):
        """A second view of the flier, ``{"lines": [(points (k, 2) [m], kind)], "metres_across",
        "title"}``, or None (side view only)."""
        return None

    def check_randomize(self, spec) -> dict:
        """Validated ``{name: range}`` (names and ranges, with the allowed interval)."""
        if spec is None:
            return {}
        if not isinstance(spec, dict):
            raise TypeError(f"randomize must be a dict {{name: range}} or None, got {type(spec).__name__}")
        out = {}
        for k, v in spec.items():
            r = self.randomizable.get(k)
            if r is None:
                raise ValueError(f"randomize: unknown parameter {k!r}; allowed: {tuple(self.randomizable)}")
            if not checks.is_number(v):
                raise TypeError(f"randomize[{k!r}] must be a number, got {type(v).__name__}")
            v = float(v)
            if not (math.isfinite(v) and 0.0 <= v <= r.max_range):
                raise ValueError(f"randomize[{k!r}] must be in [0, {r.max_range:g}] ({r.unit}), got {v!r}")
            out[k] = v
        return out


def _short(v: float) -> str:
    """A number in two significant digits, ``2.2e-4`` rather than ``0.00022``."""
    t = f"{v:.2g}" if v == 0 or 1e-2 <= abs(v) < 1e4 else f"{v:.1e}"
    if "e" in t:
        m, e = t.split("e")
        t = f"{m}e{int(e)}"
    return t


def resolve_trim(name: str, params, trim) -> TrimCycle:
    """The trim cycle an environment flies: ``trim`` if given (it must have been solved for
    ``params``), else :func:`flapenv.trimming.trim_for` (shipped, cached or solved);
    ``name`` is a cycle name of :data:`flapenv.cycles.SHIPPED` (e.g. ``"bird_climb"``)."""
    if trim is None:
        return trim_for(name, params)
    if not isinstance(trim, TrimCycle):
        raise TypeError(f"trim must be a TrimCycle or None, got {type(trim).__name__}")
    if trim.name != flier_of(name):
        raise ValueError(f"trim is a {trim.name!r} cycle, this environment flies the {flier_of(name)}")
    why = mismatch(name, trim, params, check_grid=False)
    if why is not None:
        raise ValueError(f"trim does not fit the environment's parameters: {why}")
    return trim


def build_task(spec: TaskSpec, **arguments) -> FlierTask:
    """The runtime task of a declaration: its task class with the flier's and the task's
    arguments (``params``, ``trim`` and the declared :class:`~flapenv.registry.Argument` s, already
    split from the episode arguments) and the arguments the declaration fixes."""
    cls = load_class(spec.runtime_class)  # imports the flier's model and its kernels
    announce_compile(spec.flier)
    task = cls(**arguments, **spec.fixed)
    task.name = spec.name
    task.alias = spec.alias
    return task
