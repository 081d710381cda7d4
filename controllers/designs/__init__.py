"""Controller designs: pure functions of matrices or of a
:class:`~flapenv.envs.control.ControlModel`, returning design objects (python-control style).

* :mod:`~controllers.designs.linear`: periodic Riccati, Floquet-LQR on the cycle map, the
  sampled-data averaged LQR, closed-loop multipliers on the full model;
* :mod:`~controllers.designs.averaged`: the averaged LQR's settings and design;
* :mod:`~controllers.designs.lqi`: integral action (Floquet and averaged);
* :mod:`~controllers.designs.mpc`: constrained periodic MPC (OSQP).
"""

from .averaged import AVERAGED_DLQR_SETTINGS, AveragedSetting, averaged_design, averaged_model, input_prediction_error
from .linear import (IntervalMaps, LinearDesign, averaged_dlqr, closed_loop_monodromy, floquet_lqr, integrator_maps,
                     interval_maps, periodic_dlqr, task_weights, zoh_discretize)
from .lqi import INTEGRATED_OUTPUTS, INTEGRATOR_TAU_WINGBEATS, LQIDesign, averaged_lqi, floquet_lqi, lqi_design, output_matrix
from .mpc import PeriodicMPC

__all__ = ["AVERAGED_DLQR_SETTINGS", "AveragedSetting", "averaged_design", "averaged_model", "input_prediction_error",
           "IntervalMaps", "LinearDesign", "averaged_dlqr", "closed_loop_monodromy", "floquet_lqr", "integrator_maps",
           "interval_maps", "periodic_dlqr", "task_weights", "zoh_discretize", "INTEGRATED_OUTPUTS",
           "INTEGRATOR_TAU_WINGBEATS", "LQIDesign", "averaged_lqi", "floquet_lqi", "lqi_design", "output_matrix",
           "PeriodicMPC"]
