"""Longitudinal flapping-bird model of Ducci et al. (2021), pure physics.

State x = (u, w, q, theta) in body axes; the wings follow a prescribed 4 Hz gait; aerodynamic
loads from a quasi-steady lifting line with a straight trailing wake. See
``shared/spec/bird-model.md`` for the full specification the implementation follows.

Quick start
-----------
>>> from flapenv.models.bird import BirdModel, BirdParams
>>> model = BirdModel(BirdParams().with_amplitude(42.0))
>>> xdot = model.f(0.0, [16.0, 0.5, 0.1, 0.01])
>>> A = model.dfdx(0.0, [16.0, 0.5, 0.1, 0.01])          # (4, 4)

Uniform interface for generic analysis code: ``vector_field(t, x, p)`` and ``jacobian(t, x, p)``
with ``p`` a :class:`BirdParams`, a :class:`BirdModel` or None (bound methods ``model.f`` and
``model.dfdx`` accept and ignore ``p``).

Performance model: everything that depends only on time and gait (geometry at t and t - delta_kin,
kinematic velocity, influence matrices, the factorised lifting-line solve) is a cached *frame*
per float time (shared by all parameter sets with the same gait/wing/discretisation); the state
part is one vectorised kernel over states (..., 4). ``model.prefetch(times)`` builds the frames
of a known time grid in one vectorised pass (~7x cheaper per instant than on demand), and
``model.f_and_dfdx`` returns both from one kernel call (variational equations).

Modules: :mod:`.params` (frozen parameter dataclasses), :mod:`.kinematics` (joint laws, bones,
feathers, edges), :mod:`.lifting_line` (resampling, smoothing, quarter-chord line, merging),
:mod:`.aero` (frames, circulation, loads kernel), :mod:`.model` (public model),
:mod:`.actuated` (batched vector field with per-member flapping amplitude, shoulder offset, wind,
mass and inertia scales: :class:`ActuatedBird`, :func:`f_actuated`).
"""

from .params import (
    CIRCULATION_MODES,
    JACOBIAN_MODES,
    JOINT_NAMES,
    AeroParams,
    BirdParams,
    BodyParams,
    DiscretisationParams,
    GaitParams,
    JointLaw,
    WingParams,
)
from .model import (
    BirdGeometry,
    BirdModel,
    fixed_frame_velocities,
    get_model,
    jacobian,
    loads,
    vector_field,
    wing_to_body,
)
from .actuated import ActuatedBird, body_wind, f_actuated

__all__ = [
    "ActuatedBird",
    "AeroParams",
    "BirdGeometry",
    "BirdModel",
    "BirdParams",
    "BodyParams",
    "CIRCULATION_MODES",
    "DiscretisationParams",
    "GaitParams",
    "JACOBIAN_MODES",
    "JOINT_NAMES",
    "JointLaw",
    "WingParams",
    "body_wind",
    "f_actuated",
    "fixed_frame_velocities",
    "get_model",
    "jacobian",
    "loads",
    "vector_field",
    "wing_to_body",
]
