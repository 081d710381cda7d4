"""Declarations of the fliers and the registered tasks, keyed by alias (minimal stand-in with
the agreed API; the full declarations replace it)."""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

__all__ = ["FlierSpec", "TaskSpec", "FLIERS", "TASKS", "ENV_IDS", "task", "alias_of"]


@dataclass(frozen=True)
class FlierSpec:
    """One flier."""

    name: str


@dataclass(frozen=True)
class TaskSpec:
    """One registered id."""

    alias: str
    id: str
    flier: str
    max_episode_steps: int
    reward_threshold: float
    decisions_per_wingbeat: int
    scenarios: tuple = ("nominal", "gust", "randomized", "large_perturbation")


_ALL = ("nominal", "gust", "randomized", "large_perturbation")
_NO_GUST = ("nominal", "randomized", "large_perturbation")

FLIERS = MappingProxyType({n: FlierSpec(n) for n in ("hawkmoth", "bird")})
TASKS = MappingProxyType({t.alias: t for t in (
    TaskSpec("hawkmoth", "flapenv/HawkmothHover-v0", "hawkmoth", 160, 150.0, 4, _ALL),
    TaskSpec("bird", "flapenv/BirdFlight-v0", "bird", 80, 75.0, 2, _ALL),
    TaskSpec("hawkmoth_altitude", "flapenv/HawkmothAltitude-v0", "hawkmoth", 160, 135.0, 4, _ALL),
    TaskSpec("hawkmoth_gusts", "flapenv/HawkmothGusts-v0", "hawkmoth", 160, 145.0, 4, _NO_GUST),
    TaskSpec("bird_climb", "flapenv/BirdClimb-v0", "bird", 80, 73.0, 2, _ALL),
    TaskSpec("bird_gusts", "flapenv/BirdGusts-v0", "bird", 80, 64.0, 2, _NO_GUST),
)})
ENV_IDS = tuple(t.id for t in TASKS.values())
_BY_ID = {t.id: t for t in TASKS.values()}


def task(name: str) -> TaskSpec:
    """The task of an alias or a full id."""
    if name in TASKS:
        return TASKS[name]
    if name in _BY_ID:
        return _BY_ID[name]
    raise ValueError(f"unknown task {name!r}; one of {list(TASKS)} (or their ids)")


def alias_of(env_id: str) -> str:
    """The alias of a full id."""
    if env_id not in _BY_ID:
        raise ValueError(f"unknown env id {env_id!r}; one of {list(ENV_IDS)}")
    return _BY_ID[env_id].alias
