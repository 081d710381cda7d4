"""The per-task env classes of earlier releases (``HawkmothHoverEnv``, ``BirdClimbVectorEnv``, …),
kept for one release as deprecated aliases of :class:`~flapenv.envs.FlierEnv` /
:class:`~flapenv.envs.FlierVectorEnv` with the task fixed (same arguments, same behaviour)."""

from __future__ import annotations

import warnings

from .. import registry
from .manual import manual
from .scalar import FlierEnv
from .vector import FlierVectorEnv

__all__ = ["CLASS_STEMS", "env_class", "module_getattr"]

#: Old class stem -> task alias (the stem + ``Env`` / ``VectorEnv`` are the old names).
CLASS_STEMS = {"HawkmothHover": "hawkmoth", "HawkmothAltitude": "hawkmoth_altitude",
               "HawkmothGusts": "hawkmoth_gusts", "BirdFlight": "bird", "BirdClimb": "bird_climb",
               "BirdGusts": "bird_gusts"}
#: the module each old name lived in
_HOME = {stem: ("flapenv.envs.hawkmoth" if stem.startswith("Hawkmoth") else "flapenv.envs.bird")
         for stem in CLASS_STEMS}
_CLASSES = {}


def _parse(name):
    for stem, alias in CLASS_STEMS.items():
        if name == stem + "Env":
            return stem, alias, False
        if name == stem + "VectorEnv":
            return stem, alias, True
    return None


def env_class(name: str) -> type:
    """The deprecated class ``name`` (a subclass of the generic env with its task fixed)."""
    stem, alias, vector = _parse(name)
    cls = _CLASSES.get(name)
    if cls is None:
        base = FlierVectorEnv if vector else FlierEnv

        def __init__(self, *args, **kwargs):
            if "task" in kwargs:
                raise TypeError(f"{name} fixes task={alias!r}; use {base.__name__}(task=...) for another task")
            base.__init__(self, *args, task=alias, **kwargs)

        doc = (f"Deprecated alias of ``{base.__name__}(task={alias!r})`` (``gym.make"
               f"{'_vec' if vector else ''}({registry.TASKS[alias].id!r})``).\n\n" + manual(alias))
        cls = type(name, (base,), {"__init__": __init__, "__doc__": doc, "__module__": _HOME[stem],
                                   "__qualname__": name})
        _CLASSES[name] = cls
    return cls


def module_getattr(module: str, names):
    """A module-level ``__getattr__`` serving the deprecated classes ``names`` with a warning."""

    def __getattr__(name):
        if name in names and _parse(name) is not None:
            stem, alias, vector = _parse(name)
            warnings.warn(f"{module}.{name} is deprecated: use flapenv.envs."
                          f"{'FlierVectorEnv' if vector else 'FlierEnv'}(task={alias!r}) or the registered id "
                          f"{registry.TASKS[alias].id!r}", DeprecationWarning, stacklevel=2)
            return env_class(name)
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__


OLD_NAMES = tuple(stem + suffix for stem in CLASS_STEMS for suffix in ("Env", "VectorEnv"))
