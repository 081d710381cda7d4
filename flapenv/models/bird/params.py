"""Parameters of the longitudinal flapping-bird model (Ducci et al. 2021).

All quantities are SI (m, s, kg, rad) unless a field name says otherwise. Sources:
"spec §n" is ``docs/spec/bird-model.md``; "paper" is Ducci, Colognesi, Vitucci, Chatelain,
Ronsse, *Stability and sensitivity analysis of bird flapping flight*, J. Nonlinear Sci. 31 (2021);
"code" is the authors' reference implementation (multiflap), whose behaviour the spec restates.
Where paper and code disagree the code's value is the default (spec §14).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from flapenv.checks import is_integer, is_number

__all__ = [
    "JointLaw",
    "BodyParams",
    "WingParams",
    "GaitParams",
    "DiscretisationParams",
    "AeroParams",
    "BirdParams",
    "JOINT_NAMES",
    "CIRCULATION_MODES",
    "JACOBIAN_MODES",
    "KINEMATIC_DIFFERENCES",
]

#: Joint names in the order used everywhere (code names, axes of the wing frame W, spec §4.1).
JOINT_NAMES = (
    "shoulder_x",
    "shoulder_z",
    "shoulder_y",
    "elbow_y",
    "elbow_x",
    "wrist_y",
    "wrist_z",
)
CIRCULATION_MODES = ("direct", "parity")
JACOBIAN_MODES = ("analytic", "central", "parity")
KINEMATIC_DIFFERENCES = ("backward", "consistent")


def _check_real(obj, name, *, positive=False, nonnegative=False):
    """Validate a real-valued field in place (stored as a Python float)."""
    value = getattr(obj, name)
    if not is_number(value):
        raise TypeError(
            f"{type(obj).__name__}.{name} must be a real number, got {type(value).__name__}"
        )
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {value!r}")
    if positive and not value > 0.0:
        raise ValueError(f"{type(obj).__name__}.{name} must be > 0, got {value!r}")
    if nonnegative and not value >= 0.0:
        raise ValueError(f"{type(obj).__name__}.{name} must be >= 0, got {value!r}")
    object.__setattr__(obj, name, value)


def _check_int(obj, name, *, minimum):
    """Validate an integer field in place (stored as a Python int)."""
    value = getattr(obj, name)
    if not is_integer(value):
        raise TypeError(f"{type(obj).__name__}.{name} must be an int, got {type(value).__name__}")
    if value < minimum:
        raise ValueError(f"{type(obj).__name__}.{name} must be >= {minimum}, got {value!r}")
    object.__setattr__(obj, name, int(value))


def _check_type(obj, name, cls):
    value = getattr(obj, name)
    if not isinstance(value, cls):
        raise TypeError(
            f"{type(obj).__name__}.{name} must be a {cls.__name__}, got {type(value).__name__}"
        )


@dataclass(frozen=True)
class JointLaw:
    """Harmonic joint law q(t) = q0 + amplitude * sin(omega t + phase) (paper eq. 2).

    Attributes
    ----------
    q0 : float
        Mean angle [rad].
    amplitude : float
        Amplitude [rad].
    phase : float
        Phase [rad].
    """

    q0: float = 0.0
    amplitude: float = 0.0
    phase: float = 0.0

    def __post_init__(self):
        for name in ("q0", "amplitude", "phase"):
            _check_real(self, name)

    @classmethod
    def from_degrees(cls, q0_deg: float, amplitude_deg: float, phase_deg: float) -> "JointLaw":
        """Build a law from values in degrees."""
        return cls(math.radians(q0_deg), math.radians(amplitude_deg), math.radians(phase_deg))

    def angle(self, omega_t):
        """Joint angle [rad] at the flapping phase ``omega_t`` = omega * t [rad]."""
        import numpy as np

        return self.q0 + self.amplitude * np.sin(omega_t + self.phase)


@dataclass(frozen=True)
class BodyParams:
    """Rigid-body constants (spec §1).

    Attributes
    ----------
    mass : float
        Body mass m [kg]. Paper/code: 1.2.
    I_yy : float
        Pitch moment of inertia [kg m^2]. Code: 0.1 (hard-coded in RHS and Jacobian).
    g : float
        Gravitational acceleration [m/s^2]. Code: 9.81.
    rho : float
        Air density [kg/m^3]. Code: 1.225.
    """

    mass: float = 1.2  # paper §4 / spec §1
    I_yy: float = 0.1  # spec §1 (code constant)
    g: float = 9.81  # spec §1
    rho: float = 1.225  # spec §1

    def __post_init__(self):
        for name in ("mass", "I_yy", "g", "rho"):
            _check_real(self, name, positive=(name != "g"), nonnegative=(name == "g"))


def _default_feather_lengths():
    return (0.25, 0.225, 0.2, 0.175, 0.15, 0.125, 0.1)


def _default_feather_pitch():
    return (math.pi / 2, 3 * math.pi / 8, math.pi / 4, math.pi / 8, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class WingParams:
    """Skeleton and master feathers of one wing (spec §1, §4.4).

    Attributes
    ----------
    l_arm, l_forearm, l_hand : float
        Bone lengths [m]. Code: 0.134, 0.162, 0.084.
    r_skin : float
        Offset of the leading/trailing skin points from the bone axis [m]. Code: 0.01.
    feather_lengths : tuple of 7 floats
        Master feather lengths L_0..L_6 [m], index 0 = outermost primary. Code values
        (0.25 ... 0.1); the paper's Table differs (spec §14.2). Only L_0, L_2, L_4, L_6 matter.
    feather_pitch : tuple of 7 floats
        Feather pitch angles beta_0..beta_6 about the local y axis [rad]. Code values.
        Feather roll angles are zero in the code and are not modelled.
    b_half : float
        Half body width [m]: each wing root is shifted spanwise by +-b_half. Code: 0.05.
    """

    l_arm: float = 0.134  # spec §1
    l_forearm: float = 0.162  # spec §1
    l_hand: float = 0.084  # spec §1
    r_skin: float = 0.01  # spec §1
    feather_lengths: tuple = field(default_factory=_default_feather_lengths)  # spec §4.4 (code)
    feather_pitch: tuple = field(default_factory=_default_feather_pitch)  # spec §4.4 (code)
    b_half: float = 0.05  # spec §1

    def __post_init__(self):
        for name in ("l_arm", "l_forearm", "l_hand", "r_skin", "b_half"):
            _check_real(self, name, positive=True)
        for name in ("feather_lengths", "feather_pitch"):
            value = getattr(self, name)
            try:
                value = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise TypeError(f"WingParams.{name} must be a sequence of 7 reals") from None
            if len(value) != 7:
                raise ValueError(f"WingParams.{name} must have 7 entries, got {len(value)}")
            if not all(math.isfinite(v) for v in value):
                raise ValueError(f"WingParams.{name} entries must be finite")
            if name == "feather_lengths" and not all(v > 0 for v in value):
                raise ValueError("WingParams.feather_lengths entries must be > 0")
            object.__setattr__(self, name, value)

    @property
    def span_skeleton(self) -> float:
        """Unfolded skeleton length l_arm + l_forearm + l_hand [m]."""
        return self.l_arm + self.l_forearm + self.l_hand


@dataclass(frozen=True)
class GaitParams:
    """Prescribed wing kinematics: flapping frequency and the seven joint laws (spec §4.1).

    Default = the code column of spec §4.2 with the paper's reference flapping amplitude
    A_sx = 42 deg. Use :meth:`with_amplitude` to change A_sx.

    Attributes
    ----------
    frequency : float
        Flapping frequency f [Hz]. Code: 4 (module constant).
    shoulder_x : JointLaw
        Wing incidence at the shoulder (+ = leading edge up). (0.2, 0.014, -pi/2) rad.
    shoulder_z : JointLaw
        Flapping (+ = tip up). (0, A_sx, pi).
    shoulder_y : JointLaw
        Sweep (+ = tip forward). (-19 deg, 20 deg, +pi/2).
    elbow_y : JointLaw
        Elbow flexion. (30 deg, 30 deg, -pi/2).
    elbow_x : JointLaw
        Hand twist about the forearm axis (+ = nose-up). (0, 30 deg, -pi/2).
    wrist_y : JointLaw
        Wrist flexion (- = hand folds backward). (-30 deg, 30 deg, +pi/2).
    wrist_z : JointLaw
        Unused by the code (identically 0).
    """

    frequency: float = 4.0  # spec §1
    shoulder_x: JointLaw = field(default_factory=lambda: JointLaw(0.2, 0.014, -math.pi / 2))
    shoulder_z: JointLaw = field(default_factory=lambda: JointLaw(0.0, math.radians(42.0), math.pi))
    shoulder_y: JointLaw = field(
        default_factory=lambda: JointLaw(math.radians(-19.0), math.radians(20.0), math.pi / 2)
    )
    elbow_y: JointLaw = field(
        default_factory=lambda: JointLaw(math.pi / 6, math.radians(30.0), -math.pi / 2)
    )
    elbow_x: JointLaw = field(
        default_factory=lambda: JointLaw(0.0, math.radians(30.0), -math.pi / 2)
    )
    wrist_y: JointLaw = field(
        default_factory=lambda: JointLaw(math.radians(-30.0), math.radians(30.0), math.pi / 2)
    )
    wrist_z: JointLaw = field(default_factory=JointLaw)

    def __post_init__(self):
        _check_real(self, "frequency", positive=True)
        for name in JOINT_NAMES:
            _check_type(self, name, JointLaw)

    @property
    def omega(self) -> float:
        """Angular flapping frequency 2 pi f [rad/s]."""
        return 2.0 * math.pi * self.frequency

    @property
    def period(self) -> float:
        """Flapping period T = 1/f [s]."""
        return 1.0 / self.frequency

    @property
    def amplitude_deg(self) -> float:
        """Shoulder flapping amplitude A_sx [deg]."""
        return math.degrees(self.shoulder_z.amplitude)

    def with_amplitude(self, amplitude_deg: float) -> "GaitParams":
        """Copy with the shoulder flapping amplitude A_sx set to ``amplitude_deg`` [deg]."""
        law = dataclasses.replace(self.shoulder_z, amplitude=math.radians(float(amplitude_deg)))
        return dataclasses.replace(self, shoulder_z=law)

    def laws(self) -> tuple:
        """The seven joint laws in :data:`JOINT_NAMES` order."""
        return tuple(getattr(self, n) for n in JOINT_NAMES)


@dataclass(frozen=True)
class DiscretisationParams:
    """Lifting-line discretisation (spec §1, §6).

    Attributes
    ----------
    n_ll : int
        Points per edge and per half lifting line. Code: 16 (keep for parity, spec §6.4).
    r_smooth : float
        Smoothing radius of the edge resampling [m]. Code: 0.05.
    delta_kin : float
        Backward finite-difference step for the wing kinematic velocity [s]. Code: 2.5e-5.
    resample_in_place : bool
        Reproduce the code's in-place resampling in smoothing passes >= 2 (spec §6.1 pitfall).
        [CHOICE] True by default in both circulation modes so that the geometry is the one the
        authors' numbers (and the spec's direct-vs-parity comparisons) were computed with; a clean
        resample changes loads by <= 0.01 N.
    kinematic_difference : {"backward", "consistent"}
        ``"backward"`` (code, default): v_kin = (C(t) - C(t - delta_kin))/delta_kin always.
        The smoothing of §6.1 switches on/off discontinuously (reference gait: t/T = 0.42785 and
        0.5721 for every A_sx), so for t within delta_kin after a switch the backward difference
        spans a geometry jump and v_kin spikes (loads by up to ~60 N in a 25 us window).
        ``"consistent"`` [CHOICE]: where t and t - delta_kin differ in the number of smoothing
        passes, use the forward difference over [t, t + delta_kin] instead if that interval has
        none. Identical to ``"backward"`` everywhere else.
    max_smoothing_passes : int
        Safety cap on the resample/smooth passes of §6.1 (the code has none; 2-3 are observed).
    max_line_iterations : int
        Cap of the quarter-chord improvement iteration (code: 9).
    line_tol : float
        Stop threshold of the improvement iteration change measure (code: 0.1).
    """

    n_ll: int = 16  # spec §1
    r_smooth: float = 0.05  # spec §1
    delta_kin: float = 2.5e-5  # spec §1
    resample_in_place: bool = True  # spec §6.1 [CHOICE], see docstring
    kinematic_difference: str = "backward"  # spec §7 (code)
    max_smoothing_passes: int = 50  # [CHOICE] guard only
    max_line_iterations: int = 9  # spec §6.2
    line_tol: float = 0.1  # spec §6.2

    def __post_init__(self):
        _check_int(self, "n_ll", minimum=4)
        _check_real(self, "r_smooth", positive=True)
        _check_real(self, "delta_kin", positive=True)
        if not isinstance(self.resample_in_place, bool):
            raise TypeError("DiscretisationParams.resample_in_place must be a bool")
        if self.kinematic_difference not in KINEMATIC_DIFFERENCES:
            raise ValueError(
                f"DiscretisationParams.kinematic_difference must be one of "
                f"{KINEMATIC_DIFFERENCES}, got {self.kinematic_difference!r}")
        _check_int(self, "max_smoothing_passes", minimum=1)
        _check_int(self, "max_line_iterations", minimum=1)
        _check_real(self, "line_tol", positive=True)


@dataclass(frozen=True)
class AeroParams:
    """Aerodynamic model options (spec §8).

    Attributes
    ----------
    lift_slope : float
        Section lift slope a0 [1/rad]. Thin airfoil 2 pi (the code's polar file is unused).
    circulation : {"direct", "parity"}
        ``"direct"`` (default): the converged lifting-line circulation, solution of the dense
        16x16 system (I + D K B) Gamma = D (U o alpha), and the induced velocity of that Gamma.
        ``"parity"``: the authors' under-relaxed fixed-point iteration stopped on a relative
        change ``circulation_tol`` after at most ``circulation_max_passes`` passes, with the
        induced velocity lagging one iterate behind (spec §8). **For validation against the
        authors' code only**: it is ~1 % short of convergence and piecewise smooth in the state.
    circulation_tol : float
        Stop tolerance of the parity iteration. Code HEAD: 1e-3 (1e-2 at the "paper settings"
        commit, spec §12).
    circulation_max_passes : int
        Pass limit of the parity iteration. Code: 50.
    relaxation : float
        Under-relaxation weight of the parity iteration (code: 0.1).
    jacobian : {"analytic", "central", "parity"}
        Method of :meth:`BirdModel.dfdx`. ``"analytic"`` (default): exact derivative of the loads
        w.r.t. (u, w, q) by forward-mode differentiation through the circulation solve (through the
        same number of passes in parity mode). ``"central"``: central differences with absolute
        steps ``fd_step * (1 + |x_j|)``, all stencil states in one batched call. ``"parity"``: the
        authors' one-sided differences with relative steps 1e-3 x_j (spec §11).
    fd_step : float
        Relative-to-(1+|x|) step of the ``"central"`` Jacobian.
    """

    lift_slope: float = 2.0 * math.pi  # spec §1
    circulation: str = "direct"  # spec §12 defaults for flapenv
    circulation_tol: float = 1e-3  # spec §8 (code HEAD)
    circulation_max_passes: int = 50  # spec §8
    relaxation: float = 0.1  # spec §8
    jacobian: str = "analytic"  # [CHOICE] exact and cheapest, see docstring
    fd_step: float = 1e-6  # [CHOICE] central-difference step

    def __post_init__(self):
        _check_real(self, "lift_slope", positive=True)
        if self.circulation not in CIRCULATION_MODES:
            raise ValueError(
                f"AeroParams.circulation must be one of {CIRCULATION_MODES}, "
                f"got {self.circulation!r}"
            )
        _check_real(self, "circulation_tol", positive=True)
        _check_int(self, "circulation_max_passes", minimum=1)
        _check_real(self, "relaxation", positive=True)
        if not self.relaxation <= 1.0:
            raise ValueError(f"AeroParams.relaxation must be in (0, 1], got {self.relaxation!r}")
        if self.jacobian not in JACOBIAN_MODES:
            raise ValueError(
                f"AeroParams.jacobian must be one of {JACOBIAN_MODES}, got {self.jacobian!r}"
            )
        _check_real(self, "fd_step", positive=True)


@dataclass(frozen=True)
class BirdParams:
    """All parameters of the longitudinal bird model.

    Attributes
    ----------
    body, wing, gait, disc, aero :
        Sub-parameter groups (see their classes).
    r_sh_z : float
        z_w coordinate of the shoulder (wing-frame origin) relative to the CG [m]; z_w points
        backward, so -0.05 = 5 cm ahead of G (spec §1, paper §4). The stability-margin parameter.
    c_ref : float
        Reference (mean aerodynamic) chord used only to normalise SM and moments [m]. Paper: 0.2.

    Examples
    --------
    >>> p = BirdParams().with_amplitude(43.47)            # A_sx in degrees
    >>> p = BirdParams().with_stability_margin(-0.30)     # shoulder 6 cm ahead
    >>> p = BirdParams.authors_code()                      # parity-mode settings
    """

    body: BodyParams = field(default_factory=BodyParams)
    wing: WingParams = field(default_factory=WingParams)
    gait: GaitParams = field(default_factory=GaitParams)
    disc: DiscretisationParams = field(default_factory=DiscretisationParams)
    aero: AeroParams = field(default_factory=AeroParams)
    r_sh_z: float = -0.05  # spec §1 / paper §4 (SM = -25 %)
    c_ref: float = 0.2  # paper §4.3 normalisation constant

    def __post_init__(self):
        _check_type(self, "body", BodyParams)
        _check_type(self, "wing", WingParams)
        _check_type(self, "gait", GaitParams)
        _check_type(self, "disc", DiscretisationParams)
        _check_type(self, "aero", AeroParams)
        _check_real(self, "r_sh_z")
        _check_real(self, "c_ref", positive=True)

    # -- derived quantities ------------------------------------------------------------------
    @property
    def stability_margin(self) -> float:
        """SM = (G - O'_w)/c_ref = r_sh_z / c_ref (dimensionless; default -0.25)."""
        return self.r_sh_z / self.c_ref

    SM = stability_margin

    @property
    def period(self) -> float:
        """Flapping period T [s]."""
        return self.gait.period

    @property
    def amplitude_deg(self) -> float:
        """Shoulder flapping amplitude A_sx [deg]."""
        return self.gait.amplitude_deg

    # -- convenience copies --------------------------------------------------------------------
    def with_amplitude(self, amplitude_deg: float) -> "BirdParams":
        """Copy with A_sx = ``amplitude_deg`` [deg]."""
        return dataclasses.replace(self, gait=self.gait.with_amplitude(amplitude_deg))

    def with_stability_margin(self, sm: float) -> "BirdParams":
        """Copy with the shoulder placed at r_sh_z = sm * c_ref."""
        return dataclasses.replace(self, r_sh_z=float(sm) * self.c_ref)

    def with_aero(self, **changes) -> "BirdParams":
        """Copy with fields of :class:`AeroParams` replaced, e.g. ``circulation="parity"``."""
        return dataclasses.replace(self, aero=dataclasses.replace(self.aero, **changes))

    @classmethod
    def authors_code(cls, circulation_tol: float = 1e-3, **changes) -> "BirdParams":
        """Settings that reproduce the authors' code (parity circulation and Jacobian)."""
        aero = AeroParams(circulation="parity", circulation_tol=circulation_tol, jacobian="parity")
        return cls(aero=aero, **changes)
