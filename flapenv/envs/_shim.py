"""Module-level ``__getattr__`` of the deprecated module paths ``flapenv.envs.core`` and
``flapenv.envs.base``: each old name warns once per access and resolves to its new home."""

from __future__ import annotations

import importlib
import warnings

__all__ = ["moved"]


def moved(module: str, names: dict):
    """``__getattr__`` for ``module`` whose ``names`` (old name -> ``"new.module:attribute"``) moved."""

    def __getattr__(name):
        target = names.get(name)
        if target is None:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        new_mod, _, attr = target.partition(":")
        warnings.warn(f"{module}.{name} is deprecated: use {new_mod}.{attr}", DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(new_mod), attr)

    return __getattr__
