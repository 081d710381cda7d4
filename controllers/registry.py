"""The controllers, declared once: name → design → policy.

Every tool that builds a controller (the evaluator, the sweep, the video tool) reads this table,
so adding a controller is one :class:`ControllerSpec` here (its design in
:mod:`controllers.designs`, its policy in :mod:`controllers.policies`)::

    from controllers import registry
    from flapenv.envs.control import ControlModel

    model = ControlModel.from_env(gym.make("flapenv/BirdClimb-v0").unwrapped)
    spec = registry.controller("floquet_lqi")
    policy = spec.build(model)                    # design(model), then policy(design, model)
    registry.names("classical")                   # ("open_loop", "averaged_lqr", ...)
    [n for n in registry.names() if registry.controller(n).supports("bird_descend")]

Classical controllers are designed from a :class:`~flapenv.envs.control.ControlModel` (the
designs are cached by the model's cached cycle maps and averaged model, so building several
controllers of one env computes them once). Trained controllers (``kind="trained"``) are loaded
from a saved run by ``load(path)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Optional

from flapenv.registry import FLIERS, TaskSpec
from flapenv.registry import task as task_spec
from flapenv.checks import choice
from flapenv.envs.control import AVERAGERS, ControlModel

from .designs.averaged import averaged_design
from .designs.linear import floquet_lqr, task_weights
from .designs.lqi import lqi_design
from .designs.mpc import PeriodicMPC
from .policies import LinearPolicy, LQIPolicy, MPCPolicy, ZeroPolicy
from .agents.policy import SB3Policy

__all__ = ["ControllerSpec", "CONTROLLERS", "KINDS", "controller", "names", "register", "build"]

KINDS = ("classical", "trained")


@dataclass(frozen=True)
class ControllerSpec:
    """One controller.

    Attributes
    ----------
    name : str
        The key (``--controllers``, sweep methods).
    label : str
        The row label of the evaluator's tables.
    kind : str
        ``"classical"`` (designed from a ControlModel) or ``"trained"`` (loaded from a run).
    design : callable or None
        ``design(model) -> design object`` (None: the policy needs no design).
    policy : callable or None
        ``policy(design, model) -> predict()-policy`` (classical).
    load : callable or None
        ``load(path) -> predict()-policy`` of a saved run (trained).
    fliers : tuple of str
        The fliers whose tasks it supports.
    needs_averaged_model : bool
        Designed from the averaged model (only for fliers with one).
    result_key : str or None
        Its key in the evaluator's JSON (default ``name``).
    """

    name: str
    label: str
    kind: str
    design: Optional[Callable] = None
    policy: Optional[Callable] = None
    load: Optional[Callable] = None
    fliers: tuple = tuple(FLIERS)
    needs_averaged_model: bool = False
    result_key: Optional[str] = None

    def __post_init__(self):
        choice("kind", self.kind, KINDS)
        if self.kind == "classical" and self.policy is None:
            raise ValueError(f"controller {self.name!r}: a classical controller needs a policy factory")
        if self.kind == "trained" and self.load is None:
            raise ValueError(f"controller {self.name!r}: a trained controller needs a loader")

    @property
    def key(self) -> str:
        return self.result_key or self.name

    def supports(self, task) -> bool:
        """Whether it can be built for ``task`` (an alias, a full id, a TaskSpec or a ControlModel)."""
        if isinstance(task, ControlModel):
            flier = task.flier_name
        else:
            flier = (task if isinstance(task, TaskSpec) else task_spec(task)).flier
        return flier in self.fliers and (not self.needs_averaged_model or flier in AVERAGERS)

    def build(self, model: ControlModel):
        """The policy of a classical controller for ``model``."""
        if self.kind != "classical":
            raise ValueError(f"{self.name!r} is a trained controller: load it from a run with .load(path)")
        if not self.supports(model):
            raise ValueError(f"{self.name!r} does not support the {model.flier_name} flier; it supports {self.fliers}")
        design = self.design(model) if self.design is not None else None
        return self.policy(design, model)


def _floquet_lqr(model):
    return floquet_lqr(model.interval_maps(), *task_weights(model))


def _mpc_policy(mpc, model):
    return MPCPolicy(mpc, model.state_scale, name="MPC", layout=model.obs_layout)


_CONTROLLERS = {}


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add a controller (its name must be new)."""
    if spec.name in _CONTROLLERS:
        raise ValueError(f"controller {spec.name!r} is registered already")
    _CONTROLLERS[spec.name] = spec
    return spec


for _spec in (
    ControllerSpec("open_loop", "open loop", "classical", policy=lambda _, m: ZeroPolicy(m.n_action)),
    ControllerSpec("averaged_lqr", "averaged LQR", "classical", design=averaged_design,
                   policy=LinearPolicy.from_design, needs_averaged_model=True, result_key="averaged_LQR"),
    ControllerSpec("floquet_lqr", "Floquet LQR", "classical", design=_floquet_lqr, policy=LinearPolicy.from_design,
                   result_key="Floquet_LQR"),
    ControllerSpec("averaged_lqi", "averaged LQI", "classical", design=lambda m: lqi_design(m, "averaged"),
                   policy=LQIPolicy.from_design, needs_averaged_model=True),
    ControllerSpec("floquet_lqi", "floquet LQI", "classical", design=lambda m: lqi_design(m, "floquet"),
                   policy=LQIPolicy.from_design),
    ControllerSpec("mpc", "MPC", "classical", design=PeriodicMPC.from_model, policy=_mpc_policy),
    ControllerSpec("ppo", "PPO", "trained", load=SB3Policy.from_run),
    ControllerSpec("sac", "SAC", "trained", load=SB3Policy.from_run),
    ControllerSpec("td3", "TD3", "trained", load=SB3Policy.from_run),
):
    register(_spec)

#: name -> :class:`ControllerSpec`, in registration order
CONTROLLERS = MappingProxyType(_CONTROLLERS)


def controller(name: str) -> ControllerSpec:
    """The :class:`ControllerSpec` of ``name`` (ValueError listing the names)."""
    spec = _CONTROLLERS.get(name)
    if spec is None:
        raise ValueError(f"unknown controller {name!r}; one of {', '.join(_CONTROLLERS)}")
    return spec


def names(kind: Optional[str] = None, task=None) -> tuple:
    """The registered names (of one ``kind``; supporting ``task`` when given)."""
    if kind is not None:
        choice("kind", kind, KINDS)
    return tuple(n for n, s in _CONTROLLERS.items()
                 if (kind is None or s.kind == kind) and (task is None or s.supports(task)))


def build(name: str, model: ControlModel):
    """``controller(name).build(model)``."""
    return controller(name).build(model)
