"""Old module paths kept for one release: each forwards its public names, with a
``DeprecationWarning`` naming the new place."""

from __future__ import annotations

import warnings

__all__ = ["forward", "names_of"]


def forward(old: str, targets: dict):
    """A module ``__getattr__`` for ``old`` serving ``targets`` (``name -> (object, new path)``)."""

    def __getattr__(name):
        try:
            obj, new = targets[name]
        except KeyError:
            raise AttributeError(f"module {old!r} has no attribute {name!r}") from None
        warnings.warn(f"{old}.{name} is deprecated; use {new}", DeprecationWarning, stacklevel=2)
        return obj

    return __getattr__


def names_of(module, names, new_module=None) -> dict:
    """``{name: (module.name, "new_module.name")}`` for ``forward``."""
    where = new_module or module.__name__
    return {n: (getattr(module, n), f"{where}.{n}") for n in names}
