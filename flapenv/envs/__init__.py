"""Gymnasium environments around the models' Floquet-verified trim cycles.

Two env classes serve every task declared in :mod:`flapenv.registry`: :class:`FlierEnv`
(scalar) and :class:`FlierVectorEnv` (native vector), both on one batched simulation core
(:mod:`.simulation`); the runtime tasks are in :mod:`.tasks`, the episode configuration in
:mod:`.config`, the manuals (:func:`flapenv.envs.manual.manual`) in :mod:`.manual`. The modules load lazily, so
``gym.make`` of one flier never imports (or compiles) the other's physics. The per-task class
names of earlier releases (``HawkmothHoverEnv``, …) are deprecated aliases.
"""

import importlib
import warnings

_LAZY = {
    "FlierEnv": ".scalar", "FlierVectorEnv": ".vector",
    "FlierTask": ".tasks", "FlierCore": ".simulation", "EnvConfig": ".config",
    "DiscreteGust": ".disturbances", "GustSchedule": ".disturbances", "Turbulence": ".disturbances",
}
_OLD = ("HawkmothHover", "HawkmothAltitude", "HawkmothGusts", "BirdFlight", "BirdClimb", "BirdGusts")
_DEPRECATED = tuple(s + suffix for s in _OLD for suffix in ("Env", "VectorEnv"))

__all__ = list(_LAZY)


def __getattr__(name):
    if name in _DEPRECATED:
        mod = importlib.import_module("._deprecated", __name__)
        alias = mod.CLASS_STEMS[name[:-len("VectorEnv")] if name.endswith("VectorEnv") else name[:-len("Env")]]
        base = "FlierVectorEnv" if name.endswith("VectorEnv") else "FlierEnv"
        warnings.warn(f"flapenv.envs.{name} is deprecated: use flapenv.envs.{base}(task={alias!r}) or "
                      "gym.make of the registered id", DeprecationWarning, stacklevel=2)
        return mod.env_class(name)
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(mod, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
