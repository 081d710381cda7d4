"""Deprecated: the shipped cycle data type moved to :mod:`flapenv.cycles`.

Every name is still reachable here for one release (with a :class:`DeprecationWarning`), and
``python -m flapenv.trim`` still shows the shipped cycles (``python -m flapenv.cycles``).
"""

import warnings

from flapenv import cycles as _cycles


def __getattr__(name):
    if name.startswith("__") or not hasattr(_cycles, name):
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(f"flapenv.trim is deprecated, use flapenv.cycles.{name}", DeprecationWarning, stacklevel=2)
    return getattr(_cycles, name)


def __dir__():
    return sorted(set(globals()) | set(_cycles.__all__))


if __name__ == "__main__":
    warnings.warn("python -m flapenv.trim is deprecated, use python -m flapenv.cycles",
                  DeprecationWarning, stacklevel=1)
    _cycles.main()
