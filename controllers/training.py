"""Deprecated: ``train.py``'s code lives in :mod:`controllers.agents.training` (the run
directory helpers in :mod:`controllers.agents.storage`). Every name of this module still
resolves there, with a ``DeprecationWarning``, for one release."""

from __future__ import annotations

import importlib
import warnings

_STORAGE = ("RUNS", "RUN_FILES", "RunError", "RunLocked", "acquire_lock", "existing_run_files")
_RENAMED = {"strict": ("flapenv.jsonio", "jsonable")}


def __getattr__(name):
    if name in _RENAMED:
        where, attr = _RENAMED[name]
    elif name in _STORAGE:
        where, attr = "controllers.agents.storage", name
    elif not name.startswith("__"):
        where, attr = "controllers.agents.training", name
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = importlib.import_module(where)
    if not hasattr(module, attr):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(f"controllers.training.{name} is deprecated; use {where}.{attr}", DeprecationWarning, stacklevel=2)
    return getattr(module, attr)
