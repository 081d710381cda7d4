"""The declarations of the fliers and the registered tasks, keyed by alias (minimal version:
the names every tool reads; the full declarations replace it).

``TASKS`` maps each alias to its :class:`TaskSpec` in registration order, ``FLIERS`` each flier
name to its :class:`FlierSpec`; :func:`task` accepts an alias or a full id.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

__all__ = ["FlierSpec", "TaskSpec", "FLIERS", "TASKS", "ENV_IDS", "SCENARIOS", "task", "alias_of"]

#: the evaluator's scenarios, in order
SCENARIOS = ("nominal", "gust", "randomized", "large_perturbation")


@dataclass(frozen=True)
class FlierSpec:
    """One flier: its name and the decisions per wingbeat its tasks default to."""

    name: str
    decisions_per_wingbeat: int


@dataclass(frozen=True)
class TaskSpec:
    """One registered task."""

    alias: str
    id: str
    flier: str
    max_episode_steps: int
    reward_threshold: float
    decisions_per_wingbeat: int
    scenarios: tuple = SCENARIOS


FLIERS = MappingProxyType({"hawkmoth": FlierSpec("hawkmoth", 4), "bird": FlierSpec("bird", 2)})

_NO_GUST = tuple(s for s in SCENARIOS if s != "gust")  # a gust schedule is the task's own disturbance
TASKS = MappingProxyType({s.alias: s for s in (
    TaskSpec("hawkmoth", "flapenv/HawkmothHover-v0", "hawkmoth", 160, 150.0, 4),
    TaskSpec("bird", "flapenv/BirdFlight-v0", "bird", 80, 75.0, 2),
    TaskSpec("hawkmoth_altitude", "flapenv/HawkmothAltitude-v0", "hawkmoth", 160, 135.0, 4),
    TaskSpec("hawkmoth_gusts", "flapenv/HawkmothGusts-v0", "hawkmoth", 160, 145.0, 4, _NO_GUST),
    TaskSpec("bird_climb", "flapenv/BirdClimb-v0", "bird", 80, 73.0, 2),
    TaskSpec("bird_gusts", "flapenv/BirdGusts-v0", "bird", 80, 64.0, 2, _NO_GUST),
)})

ENV_IDS = tuple(s.id for s in TASKS.values())
_BY_ID = {s.id: s for s in TASKS.values()}


def task(name: str) -> TaskSpec:
    """The :class:`TaskSpec` of an alias or a full id."""
    spec = TASKS.get(name) or _BY_ID.get(name)
    if spec is None:
        raise ValueError(f"unknown task {name!r}; allowed: {', '.join(TASKS)} (or their full ids)")
    return spec


def alias_of(env_id: str) -> str:
    """The alias of a full id."""
    spec = _BY_ID.get(env_id)
    if spec is None:
        raise ValueError(f"unknown env id {env_id!r}; registered: {', '.join(ENV_IDS)}")
    return spec.alias
