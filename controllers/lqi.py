"""Deprecated path: the LQI designs are :mod:`controllers.designs.lqi`,
``steady_state_deviation`` is :func:`controllers.benchmark.episodes.steady_state_deviation`."""

from ._deprecated import forward, names_of
from .benchmark import episodes as _episodes
from .designs import lqi as _new

_NAMES = {**names_of(_new, ["INTEGRATED_OUTPUTS", "INTEGRATOR_TAU_WINGBEATS", "LQIDesign", "output_matrix",
                            "integrator_weights", "floquet_lqi", "averaged_lqi", "lqi_design"]),
          **names_of(_episodes, ["steady_state_deviation"])}
__all__ = list(_NAMES)
__getattr__ = forward(__name__, _NAMES)
