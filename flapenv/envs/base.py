"""Deprecated module path: the scalar env is :mod:`flapenv.envs.scalar`, the vector env
:mod:`flapenv.envs.vector`, the episode configuration :mod:`flapenv.envs.config`, the manuals
:mod:`flapenv.envs.manual`."""

from ._shim import moved

_NAMES = {
    "FlierEnv": "flapenv.envs.scalar:FlierEnv", "FlierVectorEnv": "flapenv.envs.vector:FlierVectorEnv",
    "make_config": "flapenv.envs.config:make_config", "check_action": "flapenv.envs.config:check_action",
    "INFO_DOC": "flapenv.envs.manual:INFO_DOC", "COMMON_ARGS_DOC": "flapenv.envs.manual:COMMON_ARGS_DOC",
}
__all__ = list(_NAMES)
__getattr__ = moved(__name__, _NAMES)
