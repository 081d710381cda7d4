"""Deprecated path: the MPC is :mod:`controllers.designs.mpc`."""

from ._deprecated import forward, names_of
from .designs import mpc as _new

_NAMES = names_of(_new, ["PeriodicMPC", "quiet_c_stdout"])
__all__ = list(_NAMES)
__getattr__ = forward(__name__, _NAMES)
