"""Generic numerics for periodic orbits of time-periodic vector fields.

Knows nothing of birds or moths. A vector field is ``f(t, x, p)`` with ``x`` shaped
``(..., n)`` (batched) and ``t`` broadcastable to ``x.shape[:-1]``.

Modules
-------
integrate     fixed-step RK4, variational equations, finite-difference state-transition matrices
shooting      multiple shooting + Levenberg–Marquardt with free parameters and extra conditions
              (front end; the problem, solver and result are in the private ``_shooting``)
floquet       multipliers, exponents, eigenvectors, Liouville diagnostic
averaging     direct and variation-of-constants (pullback) averaging, Lie-bracket series
equilibria    equilibria (averaged trim) and linearisation of averaged fields with inputs
continuation  secant-predictor / shooting-corrector continuation of periodic orbits
"""

import warnings

from .averaging import (
    ad_brackets, direct_average, forcing_flow, lambdify_field, lie_bracket, pullback,
    pullback_average, truncated_voc_average, two_harmonic_phi, voc_average_two_harmonic,
    voc_coefficients,
)
from .continuation import ContinuationResult, continue_orbits
from .equilibria import averaged_equilibrium, linearize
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
    "voc_average_two_harmonic", "averaged_equilibrium", "linearize",
]


def __getattr__(name):
    # ``trim`` was the old name of averaged_equilibrium (kept for one release)
    if name == "trim":
        warnings.warn("analysis.trim is deprecated; use analysis.averaged_equilibrium",
                      DeprecationWarning, stacklevel=2)
        return averaged_equilibrium
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
