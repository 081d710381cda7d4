"""Gymnasium environments around the models' Floquet-verified trim cycles.

The env classes load lazily, so ``gym.make`` of one flier never imports (or compiles) the
other's physics.
"""

import importlib

_LAZY = {
    "FlierEnv": ".base", "FlierVectorEnv": ".base",
    "DiscreteGust": ".disturbances", "GustSchedule": ".disturbances", "Turbulence": ".disturbances",
    "HawkmothHoverEnv": ".hawkmoth", "HawkmothHoverVectorEnv": ".hawkmoth",
    "HawkmothAltitudeEnv": ".hawkmoth", "HawkmothAltitudeVectorEnv": ".hawkmoth",
    "HawkmothGustsEnv": ".hawkmoth", "HawkmothGustsVectorEnv": ".hawkmoth",
    "BirdFlightEnv": ".bird", "BirdFlightVectorEnv": ".bird",
    "BirdClimbEnv": ".bird", "BirdClimbVectorEnv": ".bird",
    "BirdGustsEnv": ".bird", "BirdGustsVectorEnv": ".bird",
}

__all__ = list(_LAZY)


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(mod, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
