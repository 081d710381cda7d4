"""Episode configuration of both environments: the validated :class:`EnvConfig`, reset options,
disturbance arguments, seeds and actions (the checks that run before anything is integrated)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .. import checks
from ..registry import TaskSpec
from .disturbances import DiscreteGust, GustSchedule, Turbulence
from .realism import Realism, parse_realism
from .tasks import build_task

__all__ = ["EnvConfig", "ResetOptions", "RESET_OPTIONS", "CONFIG_ARGUMENTS", "make_config", "parse_perturbation",
           "parse_size", "parse_disturbance", "check_seed", "check_action", "check_gusts", "task_arguments",
           "make_task_and_config", "CONFIG_DEFAULTS"]

#: Keys accepted in ``reset(options=...)`` (the vector env also takes ``reset_mask``).
RESET_OPTIONS = ("perturbation", "perturbation_direction", "phase", "randomize")
#: Episode arguments every task takes (besides its flier's and its own, and ``params``/``trim``).
CONFIG_ARGUMENTS = ("decisions_per_wingbeat", "perturbation", "perturbation_direction", "gust", "turbulence",
                    "randomize", "realism", "gust_schedule")


@dataclass(frozen=True)
class EnvConfig:
    """Episode settings common to both environments (validated)."""

    decisions_per_wingbeat: int
    perturbation: float
    perturbation_direction: object
    gust: Optional[DiscreteGust]
    turbulence: Optional[Turbulence]
    randomize: dict
    realism: Realism = Realism()
    gust_schedule: Optional[GustSchedule] = None

    DIRECTIONS = ("random", "unstable", "stable")


class ResetOptions(dict):
    """Validated reset options (what :meth:`FlierCore.parse_options` returns)."""


def parse_perturbation(direction, n: Optional[int] = None):
    """``"random"``/``"unstable"``/``"stable"`` or a finite non-zero vector of shape ``(n,)``."""
    if isinstance(direction, str):
        return checks.choice("perturbation_direction", direction, EnvConfig.DIRECTIONS)
    try:
        d = np.asarray(direction, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"perturbation_direction must be one of {EnvConfig.DIRECTIONS} or a numeric array, "
                        f"got {type(direction).__name__}") from None
    if d.ndim != 1 or not np.all(np.isfinite(d)) or not np.any(d):
        raise ValueError("perturbation_direction array must be a finite non-zero 1-D vector")
    if n is not None and d.shape != (n,):
        raise ValueError(f"perturbation_direction must have shape ({n},), got {d.shape}")
    return d


def parse_size(name, value) -> float:
    """A finite number >= 0."""
    return checks.number(name, value, lo=0.0)


def parse_disturbance(name, value, cls):
    """None/False (off), True (defaults), a dict of keyword arguments, or an instance of ``cls``."""
    if value is None or value is False:
        return None
    if value is True:
        return cls()
    if isinstance(value, dict):
        try:
            return cls(**value)
        except TypeError as e:  # unknown keyword
            raise TypeError(f"{name}: {e}") from None
    if isinstance(value, cls):
        return value
    raise TypeError(f"{name} must be None, True, a dict or a {cls.__name__}, got {type(value).__name__}")


def make_config(task, *, decisions_per_wingbeat, perturbation, perturbation_direction, gust, turbulence,
                randomize, realism=None, gust_schedule=None) -> EnvConfig:
    """The validated :class:`EnvConfig` of ``task`` (a :class:`~flapenv.envs.task.FlierTask`)."""
    D = checks.integer("decisions_per_wingbeat", decisions_per_wingbeat, lo=1)
    pert = parse_size("perturbation", perturbation)
    direction = parse_perturbation(perturbation_direction, task.n_state)
    gust = parse_disturbance("gust", gust, DiscreteGust)
    turbulence = parse_disturbance("turbulence", turbulence, Turbulence)
    gust_schedule = parse_disturbance("gust_schedule", gust_schedule, GustSchedule)
    for name, g in (("gust", gust), ("gust_schedule", gust_schedule)):
        if g is not None and (1 if g.direction == "vertical" else 0) not in task.wind_components:
            raise ValueError(f"{name}: the {task.name} model does not feel {g.direction} wind: allowed directions are "
                             + ", ".join(("horizontal", "vertical")[c] for c in task.wind_components))
    randomize = task.check_randomize(randomize)
    realism = parse_realism(realism, task.state_names)
    return EnvConfig(D, pert, direction, gust, turbulence, randomize, realism, gust_schedule)


def check_gusts(cfg: EnvConfig, core, max_episode_steps: Optional[int]):
    """Refuse gusts the flier would never feel (ValueError naming the numbers): a gust shorter
    than one RK4 step ``core.h`` (the wind is sampled at the steps' midpoints, so it may fall
    between two samples), a single gust that begins only after the episode of
    ``max_episode_steps`` decisions (of ``core.dt`` each) has ended, or a schedule whose first
    window opens after it (None: no episode limit, only the first check)."""
    h = core.h
    T = None if max_episode_steps is None else max_episode_steps * core.dt
    g, gs = cfg.gust, cfg.gust_schedule
    for name, gust in (("gust", g), ("gust_schedule", gs)):
        if gust is not None and gust.duration < h:
            raise ValueError(f"{name} duration {gust.duration:g} s is shorter than one integration step ({h:.6g} s = "
                             f"1/{core.nodes} wingbeat): it would never be felt; give at least {h:.6g} s")
    if T is None:
        return
    when = f"the episode ends at {T:.6g} s ({max_episode_steps} decisions of {core.dt:.6g} s)"
    if g is not None:
        first = g.start if g.start is not None else g.start_range[0]
        if first >= T:
            what = f"start {g.start:g} s" if g.start is not None else f"start_range {tuple(g.start_range)} s"
            raise ValueError(f"gust {what} begins after {when}: it would never be felt")
    if gs is not None and gs.first >= T:  # a schedule partly past the end still has gusts to feel
        raise ValueError(f"gust_schedule: its first gust window opens at first = {gs.first:g} s, after {when}: none "
                         f"of its {gs.count} gusts would be felt; lower first")


def check_seed(seed):
    """None or an integer >= 0."""
    if seed is not None:
        checks.integer("seed", seed, lo=0)


def check_action(task, action, shape) -> np.ndarray:
    """The action as float64 of ``shape``; non-finite actions are rejected before anything is
    integrated (ValueError naming the members), so no NaN ever reaches the physics."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"action must be numeric with shape {shape}, got {type(action).__name__}") from None
    if a.shape != shape:
        if a.size == int(np.prod(shape)) and len(shape) == 1:
            a = a.reshape(shape)
        else:
            raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a.reshape(-1, task.n_action)), axis=1))
        raise ValueError(f"action must be finite (NaN/inf rejected before integration); non-finite in member(s) "
                         f"{bad.tolist()}")
    return a


#: Defaults of the episode arguments (a task's declaration sets ``decisions_per_wingbeat`` and
#: ``gust_schedule``).
CONFIG_DEFAULTS = {"perturbation": 0.5, "perturbation_direction": "random", "gust": None, "turbulence": None,
                   "randomize": None, "realism": None}


def task_arguments(spec: TaskSpec) -> dict:
    """``{name: default}`` of every argument the task accepts besides the rendering ones."""
    out = {"decisions_per_wingbeat": spec.decisions_per_wingbeat, **CONFIG_DEFAULTS,
           "gust_schedule": None if spec.gust_schedule is None else dict(spec.gust_schedule),
           "params": None, "trim": None}
    for a in spec.flier_spec.arguments + spec.arguments:
        out[a.name] = a.default
    return out


def make_task_and_config(spec: TaskSpec, options: dict):
    """The runtime task and the episode configuration of ``spec`` with ``options`` (keyword
    arguments of the env; an unknown one is a ``TypeError`` listing the allowed names)."""
    allowed = task_arguments(spec)
    unknown = [k for k in options if k not in allowed]
    if unknown:
        raise TypeError(f"{spec.id}: unknown argument(s) {unknown}; allowed: {tuple(allowed)} and the "
                        f"rendering/vector arguments of the env class")
    values = {**allowed, **options}
    declared = {a.name: a for a in spec.flier_spec.arguments + spec.arguments}
    task_kw = {"params": values["params"], "trim": values["trim"]}
    for name, a in declared.items():
        task_kw[name] = a.check(values[name])
    task = build_task(spec, **task_kw)
    cfg = make_config(task, **{k: values[k] for k in CONFIG_ARGUMENTS})
    return task, cfg
