"""Deprecated path: the linear designs are :mod:`controllers.designs.linear`."""

from ._deprecated import forward, names_of
from .designs import linear as _new

_NAMES = names_of(_new, ["IntervalMaps", "interval_maps", "periodic_dlqr", "floquet_lqr", "closed_loop_monodromy",
                         "LinearDesign", "zoh_discretize", "averaged_dlqr", "integrator_maps", "task_weights"])
__all__ = list(_NAMES)
__getattr__ = forward(__name__, _NAMES)
