"""Longitudinal flapping-bird model of Ducci et al. (2021), pure physics.

State x = (u, w, q, theta) in body axes; the wings follow a prescribed 4 Hz gait; aerodynamic
loads from a quasi-steady lifting line with a straight trailing wake. See
``docs/spec/bird-model.md`` for the full specification the implementation follows.

Quick start
-----------
>>> from flapenv.models.bird import BirdModel, BirdParams
>>> model = BirdModel(BirdParams().with_amplitude(42.0))
>>> xdot = model.f(0.0, [16.0, 0.5, 0.1, 0.01])
>>> A = model.dfdx(0.0, [16.0, 0.5, 0.1, 0.01])          # (4, 4)

Both classes are the :class:`~flapenv.models.protocol.Flier` (per-member inputs
u = (A_sx [rad], r_sh_z [m]) defaulting to the parameter set's own, wind, mass/inertia scales,
the fixed-step RK4 loop in compiled code). :class:`BirdFlier` is what environments and
controllers fly (a time grid looked up by index); :class:`BirdModel` is the same flier for the
studies (float-time tables shared across parameter sets, geometry, diagnostics, the authors'
difference Jacobians). Generic numerics (``f(t, x, p)``) take either through
:class:`~flapenv.models.protocol.FlierField`:

>>> from flapenv.models.bird import BirdFlier
>>> bird = BirdFlier()                                  # grid of 160 RK4 steps per period
>>> res = bird.advance([0.0], [[16.0, 0.5, 0.1, 0.01]], bird.u_nominal, bird.grid_step, 80)
>>> from flapenv.models.protocol import FlierField
>>> field = FlierField(model)                           # field.f(t, x, p), field.dfdx(t, x, p)

One physics: every load evaluation (both classes) runs in the compiled per-member kernel of
:mod:`.kernel` (numba; rotation of the tabulated wing shape by the member's flapping angle,
mirror-folded 8x8 lifting-line solve, loads, exact forward-mode derivatives, rigid-body field,
RK4). What depends only on time and gait is tabulated with numpy (:mod:`.tables`): per exact
float time for the analyses (``model.prefetch(times)`` builds a known grid in one vectorised
pass), by grid index for the environments (:meth:`BirdFlier.set_grid`).

Modules: :mod:`.params` (frozen parameter dataclasses), :mod:`.kinematics` (joint laws, bones,
feathers, edges), :mod:`.lifting_line` (resampling, smoothing, quarter-chord line, merging),
:mod:`.tables` (shape tables), :mod:`.kernel` (compiled physics), :mod:`.aero` (numpy geometry
frames of the full merged line, for plotting and diagnostics), :mod:`.model`
(:class:`BirdModel`), :mod:`.actuated` (:class:`BirdFlier`).

Deprecated: ``vector_field``, ``jacobian``, ``loads`` (the former ``f(t, x, p)`` functions; use
:class:`~flapenv.models.protocol.FlierField` or the model's methods).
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
    wing_to_body,
)
from .actuated import BirdFlier, body_wind
from . import model as _model

__all__ = [
    "AeroParams",
    "BirdFlier",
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
    "fixed_frame_velocities",
    "get_model",
    "wing_to_body",
]


def __getattr__(name):
    return getattr(_model, name)  # the deprecated f(t, x, p) functions (they warn)
