"""Generic numerics for periodic orbits of time-periodic vector fields.

Knows nothing of birds or moths. A vector field is ``f(t, x, p)`` with ``x`` shaped
``(..., n)`` (batched) and ``t`` broadcastable to ``x.shape[:-1]``.

Modules
-------
integrate     fixed-step RK4, variational equations, finite-difference state-transition matrices
shooting      multiple shooting + Levenberg–Marquardt with free parameters and extra conditions
floquet       multipliers, exponents, eigenvectors, Liouville diagnostic
averaging     direct and variation-of-constants (pullback) averaging, Lie brackets, trim
continuation  secant-predictor / shooting-corrector continuation of periodic orbits
"""

from .averaging import (
    ad_brackets, direct_average, forcing_flow, lambdify_field, lie_bracket, linearize, pullback,
    pullback_average, trim, truncated_voc_average, two_harmonic_phi, voc_average_two_harmonic,
    voc_coefficients,
)
from .continuation import ContinuationResult, continue_orbits
from .floquet import FloquetResult, floquet, monodromy, transport
from .integrate import Flow, fd_param_sensitivity, fd_stm, rk4, rk4_variational
from .shooting import FixedCondition, MeanCondition, ShootingResult, shoot

__all__ = [
    "Flow", "rk4", "rk4_variational", "fd_stm", "fd_param_sensitivity",
    "FloquetResult", "floquet", "monodromy", "transport",
    "MeanCondition", "FixedCondition", "ShootingResult", "shoot",
    "ContinuationResult", "continue_orbits",
    "direct_average", "voc_coefficients", "two_harmonic_phi", "lie_bracket", "lambdify_field",
    "ad_brackets", "truncated_voc_average", "forcing_flow", "pullback", "pullback_average",
    "voc_average_two_harmonic", "trim", "linearize",
]
