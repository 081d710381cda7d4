"""Deprecated module path: the task runtime is :mod:`flapenv.envs.tasks`, the episode
configuration :mod:`flapenv.envs.config`, the batched simulation :mod:`flapenv.envs.simulation`."""

from ._shim import moved

_NAMES = {
    "FlierTask": "flapenv.envs.tasks:FlierTask", "Randomizable": "flapenv.registry:Randomizable",
    "resolve_trim": "flapenv.envs.tasks:resolve_trim",
    "FlierCore": "flapenv.envs.simulation:FlierCore", "SUCCESS_RADIUS": "flapenv.envs.simulation:SUCCESS_RADIUS",
    "EnvConfig": "flapenv.envs.config:EnvConfig", "ResetOptions": "flapenv.envs.config:ResetOptions",
    "RESET_OPTIONS": "flapenv.envs.config:RESET_OPTIONS", "parse_perturbation": "flapenv.envs.config:parse_perturbation",
    "parse_size": "flapenv.envs.config:parse_size",
}
__all__ = list(_NAMES)
__getattr__ = moved(__name__, _NAMES)
