"""Three-DOF hovering hawkmoth: body heave z, flap angle φ, body pitch θ (Hassan & Taha 2019).

Pure physics, no Gymnasium. Specification: ``docs/spec/hawkmoth-model.md`` ("spec §n");
paper: Hassan & Taha, *Differential-geometric-control formulation of flapping flight multi-body
dynamics*, J. Nonlinear Sci. (2019) ("paper").

Model
-----
A rigid body (mass m_b, pitch inertia I_yb) carries a symmetric wing pair hinged at its centre of
mass (x_h = 0); forward motion is restrained (u = 0), the wing pitch η is piecewise constant
(η = α_m on the forward stroke, π − α_m on the back stroke, so cos η = σ cos α_m with
σ = sign φ̇), the stroke plane is body-fixed at β_b to the body x–y plane (spec §1–2).
Everything is derived here from first principles with sympy (:func:`symbolic_derivation`):

* kinetic energy T = ½ m_v w² + ½ I_yb θ̇² + m_w w ρ̇_z + ½ Σ I_i ω_i² and potential
  V = −m_v g z − m_w g ρ_z (spec §3.1), Lagrange's equations with σ held constant;
* quasi-steady strip aerodynamics (stabilised-LEV normal force with |V| V_z linearised in the body
  states, rotational circulation from the pitch rate), integrated over the beta-function planform
  and mapped to generalised forces by virtual power (spec §4);
* σ² → 1 reduction before any smoothing (spec §2.2). It is done exactly as
  e(σ) ↦ ½(e(1) + e(−1)) + ½ σ (e(1) − e(−1)), i.e. the model is the affine interpolation of the
  forward-stroke and back-stroke models in σ; σ is then sign(φ̇) or h(φ̇) = (2/π) atan(n φ̇).

Result: M(q; σ) q̈ = rhs(q, q̇; σ) + [0, 1, 0]ᵀ τ_φ with rhs = Q_grav + Q_aero − f_c, written as
the control-affine field ẋ = Z(x) + Y(x) τ_φ(t), τ_φ = U1 cos ωt + U2 sin ωt.

State order (everywhere, including Jacobians): ``x = [z, φ, θ, w, φ̇, θ̇]`` (z, w positive down).

Flags (fields of :class:`HawkmothParams`)
-----------------------------------------
``theta_row``          "paper" (default): rows 1–2 of the consistent model, row 3 replaced by
                       I_yb θ̈ = Q_θ (the paper's M row [0, 0, I_yb], A_d63 = 0); "consistent":
                       the full symmetric Lagrangian model (spec §3.6).
``sign_My``            −1 (default, physical moment of a normal force at the quarter chord) or +1
                       (the paper's Appendix B) (spec §4.4).
``wing_mass_fraction`` m_w / m_b of the wing *pair*; 0.114 = 2 × 5.7 % (default, literal reading
                       of the paper) or 0.057 (spec §5.2).
``k``                  hinge → trailing-edge distance [m]; None → c̄ (spec §5.3).
``d_hat``              chord-normalised hinge → wing-CG distance, 0.5 (spec §5.3).
``n_smooth``           sign-smoothing constant n [s]; None → n = tan(0.495π)/(0.01 Φ ω) (spec §7.3).
``sign_mode``          "smooth" (default, σ = h(φ̇)) or "exact" (σ = sign φ̇).
``rho``, ``g``         1.225 kg/m³, 9.81 m/s² [CHOICE] (spec §5.3); rho = 0 switches the
                       aerodynamics off.
``beta_b``             stroke-plane inclination to the body x–y plane, 0 (spec §2.4).
``kappa_theta``,       non-physical factors on M_x in Q_θ and on the translational flap drag in
``kappa_D``            Q_φ; 1 (default, physical). :meth:`HawkmothParams.paper_as_printed` sets
                       them (2, 1/8) with four other settings to reproduce the paper's printed
                       numbers (docs/reproduction.md).

[CHOICE]s and where they come from: c̄ = S/R inside c(r) (spec §5.1); C_Lα from the Helmbold /
extended lifting-line formula with AR = R²/S and a_0 = 2π (spec §4.6); Δx = k − c/4,
d_ac = ¾c − k (hinge line parallel to a straight trailing edge, spec §4.1); I_y = m' d̂² I03,
I_z = I_x + I_y, products of inertia neglected, D = c̄ d̂ (paper App. D, spec §5.2); σ switch
impulse-free (spec §2.2).

API: :class:`HawkmothFlier` is the model every caller uses. It is the
:class:`flapenv.models.protocol.Flier` (``f``, ``f_and_dfdx``, the compiled RK4 ``advance``;
inputs (U1, U2), vertical gust, multiplicative mass / inertia scales) and the
:class:`flapenv.models.protocol.AveragingFlier` (the split ``ẋ = Z(x) + Y(x) τ(t)``:
``drift``, ``input_field``, their exact Jacobians, ``torque``, with a frozen stroke sign
``sigma=``), plus what the hawkmoth studies need beyond that (``stroke_sign``, ``eom_terms`` on
Taylor jets, ``f_dfdx_and_input_field`` for the variational equations, ``single_body_dfdx``).

The module-level functions are the functional layer the flier is built on, kept for the tests
(oracles and identities) and for code generation, not a second model API: :func:`ZY`,
:func:`Z`, :func:`Y`, :func:`f`, :func:`f_tau`, :func:`dZdx`, :func:`dYdx`, :func:`dfdx`,
:func:`f_dfdx` and :func:`eom` (compiled kernels, ``f(t, x, p, U=(U1, U2), sigma=None)``);
:func:`eom_terms` (the generator's lambdified kernel on generic arithmetic); the single-body
model of spec §8.5 (:func:`single_body_f`, :func:`single_body_dfdx`); :func:`torque`,
:func:`sign_function`; :func:`energy` (T + V), :func:`aero_loads`,
:func:`generalized_aero_forces`, :func:`section_kinematics`; and the sympy objects
(:func:`symbolic_derivation`, :func:`symbolic_fields`) for exact Lie brackets.

Evaluation. The numerical functions and :class:`HawkmothFlier` run compiled numba kernels
(:mod:`flapenv.models._hawkmoth_numba`) on straight-line code generated from the sympy
derivation and committed (:mod:`flapenv.models._hawkmoth_kernels`; regenerate with
``python -m flapenv.models._hawkmoth_codegen``, a test fails when it is stale). They need neither
sympy nor the derivation at run time; numba compiles them once (a few seconds) into its on-disk
cache (:mod:`flapenv.models._jit`). The lambdified sympy kernel (:class:`_FastKernel`, behind
:func:`eom_terms`) is the generator's input and, with :mod:`flapenv.models._hawkmoth_oracle`,
the tests' reference; :func:`eom_terms`, :func:`energy`, the loads and the single-body model
still evaluate it (derivation and lambdification lazily on first use, ≈ 1–2 s per process).
Importing this module imports neither sympy nor numba.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.special import beta as _beta_fn

from flapenv.checks import is_number, number

from ._threads import for_blocks, n_blocks, resolve_threads
from .protocol import AdvanceResult, as_mods, batch_inputs, check_state, count, rk4_advance_wind

__all__ = [
    "HawkmothParams",
    "HawkmothFlier",
    "STATE_NAMES",
    "THETA_ROWS",
    "KERNEL_VARIANTS",
    "SIGN_MODES",
    "C_BAR_PAPER",
    "torque",
    "sign_function",
    "Z",
    "Y",
    "ZY",
    "f",
    "f_tau",
    "f_dfdx",
    "eom_terms",
    "dZdx",
    "dYdx",
    "dfdx",
    "eom",
    "energy",
    "aero_loads",
    "generalized_aero_forces",
    "section_kinematics",
    "single_body_f",
    "single_body_dfdx",
    "symbolic_derivation",
    "symbolic_fields",
    "SymbolicDerivation",
]

#: State components, in order.
STATE_NAMES = ("z", "phi", "theta", "w", "phi_dot", "theta_dot")
THETA_ROWS = ("paper", "consistent")
#: Generated kernel variants: the two θ-rows with κ_θ = κ_D = 1 substituted before code
#: generation (the physical model: every default computation runs exactly this arithmetic),
#: and the same rows with κ_θ, κ_D kept as parameters (used only when one of them is not 1).
KERNEL_VARIANTS = THETA_ROWS + tuple(f"{row}_kappa" for row in THETA_ROWS)
SIGN_MODES = ("smooth", "exact")
AR_CONVENTIONS = ("semi", "full")
#: The paper's rounded mean chord (App. D) [m]; not used: c̄ = S/R instead (spec §5.1 [CHOICE]).
C_BAR_PAPER = 0.0183
#: Stroke-plane-angle bound: |beta_b| < pi/2 keeps the stroke plane recognisably horizontal.
_BETA_MAX = math.pi / 2


# ---------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------


def _real(obj, name, lo=None, hi=None, lo_open=True, hi_open=True, allow_none=False):
    """Validate a real field in place (stored as float); range message names the field."""
    value = getattr(obj, name)
    if value is None and allow_none:
        return
    if not is_number(value):
        raise TypeError(f"HawkmothParams.{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    lo_ok = lo is None or (value > lo if lo_open else value >= lo)
    hi_ok = hi is None or (value < hi if hi_open else value <= hi)
    if not (math.isfinite(value) and lo_ok and hi_ok):
        rng = (
            ("(" if lo_open else "[") + ("-inf" if lo is None else f"{lo:g}") + ", "
            + ("inf" if hi is None else f"{hi:g}") + (")" if hi_open else "]")
        )
        extra = " or None" if allow_none else ""
        raise ValueError(f"HawkmothParams.{name} must be in {rng}{extra}, got {value!r}")
    object.__setattr__(obj, name, value)


def _choice(obj, name, allowed):
    value = getattr(obj, name)
    if value not in allowed:
        raise ValueError(f"HawkmothParams.{name} must be one of {allowed}, got {value!r}")


@dataclass(frozen=True)
class HawkmothParams:
    """Parameters of the three-DOF hawkmoth (SI units; degrees only where the name says ``_deg``).

    Defaults are the paper's Appendix D values and the spec's [CHOICE]s. Every derived quantity is
    a property computed from these fields.

    Attributes
    ----------
    R : float
        Wing semi-span [m]. Paper App. D: 51.9 mm.
    S : float
        Area of one wing [m²]. Paper App. D: 947.8 mm².
    r1_hat, r2_hat : float
        Non-dimensional first and second radius moments of the wing area [-]. App. D: 0.44, 0.525.
    f_hz : float
        Flapping frequency [Hz]. App. D: 26.3.
    Phi_deg : float
        Stroke amplitude [deg]. App. D: 60.5. Not a model input: only sets the default n.
    alpha_m_deg : float
        Mean angle of attack α_m [deg]. App. D: 30.
    m_b : float
        Body mass [kg]. App. D: 1.648 g.
    I_yb : float
        Body pitch inertia about its CM [kg m²]. App. D: 2080 mg cm².
    wing_mass_fraction : float
        Mass of the wing *pair* over m_b [-], in (0, 1]. [CHOICE] spec §5.2: 0.114 = 2 × 5.7 %
        (paper: 5.7 % per wing); alternative 0.057.
    d_hat : float
        Chord-normalised hinge → wing-CG-line distance [-], in [0, 1]. [CHOICE] spec §5.3: 0.5.
    k : float or None
        Hinge-line → straight-trailing-edge distance [m] (the paper's c_r (1 − x_or)); None → c̄.
        [CHOICE] spec §5.3.
    rho : float
        Air density [kg/m³], >= 0 (0 switches aerodynamics off). [CHOICE] spec §5.3: ISA 1.225.
    g : float
        Gravitational acceleration [m/s²], >= 0. [CHOICE] spec §5.3: 9.81.
    beta_b : float
        Stroke-plane inclination to the body x–y plane [rad]. [CHOICE] spec §2.4: 0.
    a0 : float
        2-D lift-curve slope used in the Helmbold formula [1/rad]. [CHOICE] spec §4.6: 2π.
    ar_convention : {"semi", "full"}
        Aspect ratio in the Helmbold formula: "semi" (default) AR = R²/S of one wing (spec §4.6,
        C_Lα = 3.261); "full" AR = (2R)²/(2S) = 2R²/S (the full-span convention the spec rejects,
        C_Lα = 4.45). [CHOICE] spec §4.6, kept as a flag for the sensitivity study.
    n_smooth : float or None
        Sign-smoothing constant n [s] of h(φ̇) = (2/π) atan(n φ̇); None → computed from Φ and ω
        (spec §7.3), see :attr:`n`.
    theta_row : {"paper", "consistent"}
        θ-equation variant (spec §3.6). Default "paper".
    sign_My : {-1, +1}
        Sign of the pitching moment about y_w (spec §4.4). Default −1 (physical).
    sign_mode : {"smooth", "exact"}
        σ = h(φ̇) or σ = sign(φ̇) (spec §7.3). Default "smooth".
    kappa_theta : float
        Factor κ_θ on the M_x term of the pitch generalised force,
        Q_θ = −κ_θ M_x cos η sin φ + M_y cos φ − M_z sin η sin φ [-], finite, >= 0.
        [CHOICE] 1, the physical value: virtual power gives Q_θ = M · ∂ω/∂θ̇ with each load
        counted once. κ_θ = 2 counts the lift's rolling moment M_x (its moment about the body's
        centre of mass through the stroke) twice; it is one of the six settings with which the
        paper's printed numbers are reproduced (:meth:`paper_as_printed`), not a physical model.
    kappa_D : float
        Factor κ_D on the translational part of the flap drag in the flapping generalised force,
        Q_φ = (κ_D M_x⁽⁰⁾ + M_x − M_x⁽⁰⁾) sin η − M_z cos η with
        M_x⁽⁰⁾ = −½ ρ C_Lα I31 sin η φ̇|φ̇| (M_x at w = θ̇ = 0) [-], finite, >= 0.
        [CHOICE] 1, the physical value (the same virtual power, the drag torque of the normal
        force at full size). κ_D = 1/8 cuts that drag torque to an eighth: the other non-physical
        setting of :meth:`paper_as_printed`.
    """

    # --- paper, Appendix D ---
    R: float = 0.0519  # m, App. D
    S: float = 9.478e-4  # m^2, one wing, App. D
    r1_hat: float = 0.44  # -, App. D
    r2_hat: float = 0.525  # -, App. D
    f_hz: float = 26.3  # Hz, App. D
    Phi_deg: float = 60.5  # deg, App. D (only used for n)
    alpha_m_deg: float = 30.0  # deg, App. D
    m_b: float = 1.648e-3  # kg, App. D
    I_yb: float = 2.080e-7  # kg m^2, App. D (2080 mg cm^2)
    # --- spec [CHOICE]s ---
    wing_mass_fraction: float = 0.114  # -, spec §5.2 [CHOICE]: 2 x 5.7 % (pair)
    d_hat: float = 0.5  # -, spec §5.3 [CHOICE]
    k: Optional[float] = None  # m, spec §5.3 [CHOICE]: None -> c_bar
    rho: float = 1.225  # kg/m^3, spec §5.3 [CHOICE] (ISA)
    g: float = 9.81  # m/s^2, spec §5.3 [CHOICE]
    beta_b: float = 0.0  # rad, spec §2.4 [CHOICE]
    a0: float = 2.0 * math.pi  # 1/rad, spec §4.6 [CHOICE]
    ar_convention: str = "semi"  # spec §4.6 [CHOICE]: AR = R^2/S ("semi") or 2R^2/S ("full")
    n_smooth: Optional[float] = None  # s, spec §7.3 [CHOICE]: None -> from Phi and omega
    # --- flags ---
    theta_row: str = "paper"  # spec §3.6
    sign_My: int = -1  # spec §4.4
    sign_mode: str = "smooth"  # spec §7.3
    # --- non-physical factors (1 = physical) for reproducing the paper's printed numbers ---
    kappa_theta: float = 1.0  # -, [CHOICE] 1 (virtual power); paper_as_printed(): 2
    kappa_D: float = 1.0  # -, [CHOICE] 1 (virtual power); paper_as_printed(): 1/8

    def __post_init__(self):
        for name in ("R", "S", "f_hz", "m_b", "I_yb", "a0"):
            _real(self, name, lo=0.0)
        _real(self, "r1_hat", 0.0, 1.0)
        _real(self, "r2_hat", self.r1_hat, 1.0)
        _real(self, "Phi_deg", 0.0, 180.0, hi_open=False)
        _real(self, "alpha_m_deg", 0.0, 90.0)
        _real(self, "wing_mass_fraction", 0.0, 1.0, hi_open=False)
        _real(self, "d_hat", 0.0, 1.0, lo_open=False, hi_open=False)
        _real(self, "k", lo=0.0, allow_none=True)
        _real(self, "rho", lo=0.0, lo_open=False)
        _real(self, "g", lo=0.0, lo_open=False)
        _real(self, "beta_b", -_BETA_MAX, _BETA_MAX)
        _real(self, "n_smooth", lo=0.0, allow_none=True)
        _real(self, "kappa_theta", lo=0.0, lo_open=False)
        _real(self, "kappa_D", lo=0.0, lo_open=False)
        _choice(self, "theta_row", THETA_ROWS)
        _choice(self, "sign_mode", SIGN_MODES)
        _choice(self, "ar_convention", AR_CONVENTIONS)
        if isinstance(self.sign_My, bool) or self.sign_My not in (-1, 1):
            raise ValueError(f"HawkmothParams.sign_My must be -1 or +1, got {self.sign_My!r}")
        object.__setattr__(self, "sign_My", int(self.sign_My))
        # Beta planform: I_m3 needs n(lambda - 1) + 1 > 0 and n(gamma - 1) + 1 > 0 for n = 3.
        if not (self.lam > 2.0 / 3.0 and self.gam > 2.0 / 3.0):
            raise ValueError(
                "HawkmothParams.r2_hat must give planform exponents lambda, gamma > 2/3 "
                f"(r2_hat^2 - r1_hat^2 < 0.6 r1_hat (1 - r1_hat) roughly); got lambda = "
                f"{self.lam:.4g}, gamma = {self.gam:.4g} for r1_hat = {self.r1_hat}, "
                f"r2_hat = {self.r2_hat}"
            )

    # --- angles, time scales ---
    @property
    def alpha_m(self) -> float:
        """Mean angle of attack α_m [rad]."""
        return math.radians(self.alpha_m_deg)

    @property
    def Phi(self) -> float:
        """Stroke amplitude Φ [rad]."""
        return math.radians(self.Phi_deg)

    @property
    def omega(self) -> float:
        """Flapping angular frequency ω = 2π f [rad/s]."""
        return 2.0 * math.pi * self.f_hz

    @property
    def period(self) -> float:
        """Flapping period T = 1/f [s]."""
        return 1.0 / self.f_hz

    @functools.cached_property
    def n(self) -> float:
        """Effective sign-smoothing constant [s]: ``n_smooth`` or, if None, h(0.01 Φ ω) = 0.99,
        i.e. n = tan(0.495 π) / (0.01 Φ ω) (spec §7.3)."""
        if self.n_smooth is not None:
            return self.n_smooth
        return math.tan(0.495 * math.pi) / (0.01 * self.Phi * self.omega)

    # --- planform (spec §5.1) ---
    @property
    def c_bar(self) -> float:
        """Mean chord used in c(r): S / R [m] (spec §5.1 [CHOICE]; the paper's 18.3 mm is
        :data:`C_BAR_PAPER`)."""
        return self.S / self.R

    @functools.cached_property
    def lam(self) -> float:
        """Beta-planform exponent λ [-] (paper App. D)."""
        r1, r2 = self.r1_hat, self.r2_hat
        return r1 * (r1 * (1.0 - r1) / (r2**2 - r1**2) - 1.0)

    @functools.cached_property
    def gam(self) -> float:
        """Beta-planform exponent γ [-] (paper App. D)."""
        r1, r2 = self.r1_hat, self.r2_hat
        return (1.0 - r1) * (r1 * (1.0 - r1) / (r2**2 - r1**2) - 1.0)

    @functools.cached_property
    def B_planform(self) -> float:
        """Euler beta function B(λ, γ) normalising c(r) [-]."""
        return float(_beta_fn(self.lam, self.gam))

    def chord(self, r):
        """Chord c(r) = (c̄/B) (r/R)^(λ−1) (1 − r/R)^(γ−1) [m] at span r [m] (0 < r < R)."""
        u = np.asarray(r, dtype=float) / self.R
        return self.c_bar / self.B_planform * u ** (self.lam - 1.0) * (1.0 - u) ** (self.gam - 1.0)

    def I_mn(self, m: int, n: int) -> float:
        """Planform integral I_mn = 2 ∫_0^R r^m c(r)^n dr [m^(m+n+1)] (both wings), closed form
        2 (c̄/B)^n R^(m+1) B(m + n(λ−1) + 1, n(γ−1) + 1) (spec §5.1)."""
        a = m + n * (self.lam - 1.0) + 1.0
        b = n * (self.gam - 1.0) + 1.0
        if a <= 0 or b <= 0:
            raise ValueError(f"I_mn diverges for m={m}, n={n} with this planform")
        return 2.0 * (self.c_bar / self.B_planform) ** n * self.R ** (m + 1) * float(_beta_fn(a, b))

    # --- mass properties (spec §5.2) ---
    @property
    def m_w(self) -> float:
        """Mass of the wing pair [kg]."""
        return self.wing_mass_fraction * self.m_b

    @property
    def m_v(self) -> float:
        """Vehicle mass m_b + m_w [kg]."""
        return self.m_b + self.m_w

    @property
    def m_prime(self) -> float:
        """Areal density m' = m_w / (2 S) [kg/m²]."""
        return self.m_w / (2.0 * self.S)

    @functools.cached_property
    def I_x(self) -> float:
        """Wing-pair inertia about x_w through the hinge, m' I21 [kg m²]."""
        return self.m_prime * self.I_mn(2, 1)

    @functools.cached_property
    def I_y(self) -> float:
        """Wing-pair inertia about y_w (hinge line), m' d̂² I03 [kg m²]."""
        return self.m_prime * self.d_hat**2 * self.I_mn(0, 3)

    @property
    def I_z(self) -> float:
        """Wing-pair inertia about z_w, I_x + I_y (thin plate) [kg m²]."""
        return self.I_x + self.I_y

    @functools.cached_property
    def I_F(self) -> float:
        """Flapping inertia I_x sin²α_m + I_z cos²α_m [kg m²] (paper)."""
        return self.I_x * math.sin(self.alpha_m) ** 2 + self.I_z * math.cos(self.alpha_m) ** 2

    @functools.cached_property
    def r_cg(self) -> float:
        """Spanwise wing-CG position I11 / (2 S) [m]."""
        return self.I_mn(1, 1) / (2.0 * self.S)

    @property
    def D(self) -> float:
        """Chordwise hinge → wing-CG distance c̄ d̂ [m] (towards the trailing edge)."""
        return self.c_bar * self.d_hat

    @property
    def k_hinge(self) -> float:
        """Effective hinge → trailing-edge distance k [m]: ``k`` or c̄ (spec §5.3)."""
        return self.c_bar if self.k is None else self.k

    # --- aerodynamics (spec §4.6, §7.2) ---
    @property
    def AR(self) -> float:
        """Aspect ratio used for C_Lα [-]: R² / S of one wing (``ar_convention="semi"``, spec §4.6)
        or 2R²/S (``"full"``)."""
        return self.R**2 / self.S * (2.0 if self.ar_convention == "full" else 1.0)

    @functools.cached_property
    def C_La(self) -> float:
        """3-D lift slope C_Lα [1/rad], Helmbold: π AR / (1 + sqrt((π AR / a0)² + 1))."""
        x = math.pi * self.AR
        return x / (1.0 + math.sqrt((x / self.a0) ** 2 + 1.0))

    @property
    def A_lift(self) -> float:
        """Coefficient A of C_L = A sin 2α: C_Lα / 2 [-]."""
        return 0.5 * self.C_La

    @functools.cached_property
    def k_L(self) -> float:
        """Lift constant k_L = ρ C_Lα I21 sin α_m cos α_m / (2 m_v) [m] (paper §4.1)."""
        a = self.alpha_m
        return self.rho * self.C_La * self.I_mn(2, 1) * math.sin(a) * math.cos(a) / (2.0 * self.m_v)

    @functools.cached_property
    def flap_rate_balance(self) -> float:
        """Flapping-velocity amplitude √(2g/k_L) whose mean lift equals the weight [rad/s]."""
        return math.sqrt(2.0 * self.g / self.k_L) if self.k_L > 0 else math.inf

    @property
    def phi_amp_balance(self) -> float:
        """Flap-angle amplitude √(2g/k_L)/ω for weight support [rad] (spec §8.5)."""
        return self.flap_rate_balance / self.omega

    @functools.cached_property
    def U_dagger(self) -> float:
        """Reference torque amplitude U† = √(2 g I_F² ω² / k_L) [N m] (paper §4.1, spec §7.2)."""
        return self.I_F * self.omega * self.flap_rate_balance

    # --- values of the symbols of the derivation ---
    @functools.cached_property
    def _symbol_values(self) -> dict:
        a = self.alpha_m
        vals = {
            "m_v": self.m_v, "m_w": self.m_w, "D": self.D, "r_cg": self.r_cg,
            "I_x": self.I_x, "I_y": self.I_y, "I_z": self.I_z, "I_yb": self.I_yb,
            "g": self.g, "s_a": math.sin(a), "c_a": math.cos(a), "beta_b": self.beta_b,
            "rho": self.rho, "C_La": self.C_La, "k": self.k_hinge, "s_My": float(self.sign_My),
            "kap_th": self.kappa_theta, "kap_D": self.kappa_D,
        }
        for m in range(4):
            for n in range(1, 4):
                vals[f"I_{m}{n}"] = self.I_mn(m, n)
        return vals

    @property
    def kernel_variant(self) -> str:
        """Name of the generated kernel variant (:data:`KERNEL_VARIANTS`): the θ-row, with
        suffix ``_kappa`` only when κ_θ or κ_D differs from 1."""
        physical = self.kappa_theta == 1.0 and self.kappa_D == 1.0
        return self.theta_row if physical else f"{self.theta_row}_kappa"

    @classmethod
    def paper_as_printed(cls, **changes) -> "HawkmothParams":
        """The parameter set with which the paper's printed averaged matrix (eq. 26) and shooting
        results are reproduced (``docs/reproduction.md``, "The paper's printed numbers").

        Six settings, changed together: ``sign_My = +1`` (the paper's Appendix B);
        ``k = 0.44 c̄`` (hinge line at 56 % chord); ``d_hat = 0`` (wing centre of mass on the
        hinge line); ``wing_mass_fraction = 0.057`` (5.7 % of m_b for the pair); and the two
        non-physical factors ``kappa_theta = 2`` and ``kappa_D = 1/8``. ``changes`` override
        fields (e.g. ``theta_row``), as in :func:`dataclasses.replace`.
        """
        c_bar = changes.get("S", cls.S) / changes.get("R", cls.R)  # c̄ = S / R (spec §5.1)
        base = dict(sign_My=1, k=0.44 * c_bar, d_hat=0.0, wing_mass_fraction=0.057,
                    kappa_theta=2.0, kappa_D=0.125)
        base.update(changes)
        return cls(**base)

    @functools.cached_property
    def _kernel_data(self):
        """(kernel-variant index, sign-mode index, K, C) for the compiled kernels: K the
        generated constants (``_hawkmoth_kernels.kappa_<variant>``), C = [m_b, m_b g, I_yb, ω,
        n, β_b]."""
        from . import _hawkmoth_kernels as gen

        var = self.kernel_variant
        vals = self._symbol_values
        args = [vals[n] for n in getattr(gen, f"KAPPA_ARGS_{var}")]
        K = np.array([float(v) for v in getattr(gen, f"kappa_{var}")(*args)])
        C = np.array([self.m_b, self.m_b * self.g, self.I_yb, self.omega, self.n, self.beta_b])
        return KERNEL_VARIANTS.index(var), SIGN_MODES.index(self.sign_mode), K, C


def _params(p) -> HawkmothParams:
    if p is None:
        return _DEFAULT
    if not isinstance(p, HawkmothParams):
        raise TypeError(f"p must be a HawkmothParams or None, got {type(p).__name__}")
    return p


_DEFAULT = HawkmothParams()


# ---------------------------------------------------------------------------------------------
# Symbolic derivation (lazy, once per process)
# ---------------------------------------------------------------------------------------------


class SymbolicDerivation:
    """The model derived from first principles with sympy (σ kept as a symbol, reduced σ² = 1).

    Attributes
    ----------
    x : tuple of Symbol
        (z, phi, theta, w, phi_dot, theta_dot).
    qdd : tuple of Symbol
        (z_ddot, phi_ddot, theta_ddot).
    sigma : Symbol
        Stroke sign σ (cos η = σ cos α_m).
    params : dict
        Parameter symbols by name (names of ``HawkmothParams._symbol_values``): m_v, m_w, D, r_cg,
        I_x, I_y, I_z, I_yb, g, s_a, c_a (sin, cos α_m), beta_b, rho, C_La, k, s_My, kap_th,
        kap_D (the factors κ_θ, κ_D of :class:`HawkmothParams`), I_mn.
    omega_w : Matrix
        Wing angular velocity, wing components.
    rho_z : Expr
        Downward inertial component of hinge → wing-CG vector.
    T, V : Expr
        Kinetic and potential energy.
    M, f_c, Q_grav, Q_aero : Matrix
        Consistent-Lagrangian inertia matrix and vectors (spec §3.2–3.5 notation).
    Q_torque : Matrix
        Generalised force of a unit flap torque (= (0, s_a² + c_a², 0) = e_φ).
    loads : dict
        Wing-pair loads F_x, F_z, M_x, M_y, M_z (wing frame, about the hinge).
    r, V_x, V_z, omega_y, VVz, VVz_lin : Symbol / Expr
        Span coordinate, section kinematics, exact and linearised |V| V_z (spec §4.2–4.3).
    """

    def __init__(self):
        import sympy as sp

        self.sp = sp
        z, phi, th, w, phid, thd = sp.symbols("z phi theta w phi_dot theta_dot", real=True)
        acc = sp.symbols("z_ddot phi_ddot theta_ddot", real=True)
        sigma, eta = sp.symbols("sigma eta", real=True)
        r, c = sp.symbols("r c", positive=True)
        names = "m_v m_w D r_cg I_x I_y I_z I_yb g s_a c_a beta_b rho C_La k s_My kap_th kap_D"
        P = {s.name: s for s in sp.symbols(names, real=True)}
        for m in range(4):
            for n in range(1, 4):
                P[f"I_{m}{n}"] = sp.Symbol(f"I_{m}{n}", real=True)
        self.x, self.qdd, self.sigma, self.params, self.r = (z, phi, th, w, phid, thd), acc, sigma, P, r
        q, v = (z, phi, th), (w, phid, thd)
        s_a, c_a = P["s_a"], P["c_a"]

        def Ry(a):
            return sp.Matrix([[sp.cos(a), 0, -sp.sin(a)], [0, 1, 0], [sp.sin(a), 0, sp.cos(a)]])

        # Frames (spec §1): C_wI = R_eta R_phi Ry(beta_b) Ry(theta); the stroke plane is body-fixed,
        # so Ry(beta_b) Ry(theta) = Ry(theta + beta_b).
        R_phi = sp.Matrix([[sp.cos(phi), -sp.sin(phi), 0], [sp.sin(phi), sp.cos(phi), 0], [0, 0, 1]])
        C_ws = Ry(eta) * R_phi
        C_wI = C_ws * Ry(th + P["beta_b"])
        # Angular velocity by the addition theorem: body theta_dot j_b (= j_s), wing -phi_dot k_s.
        omega_w = C_ws * sp.Matrix([0, thd, -phid])
        eta_sub = {sp.sin(eta): s_a, sp.cos(eta): sigma * c_a}
        om = omega_w.xreplace(eta_sub)
        self.omega_w = om
        self.C_wI_eta, self.eta = C_wI, eta  # kept for kinematic checks (eta still symbolic)

        def ddt(e):
            return sum(sp.diff(e, a) * b for a, b in zip(q + v, v + acc))

        red = self._reduce_sigma
        # Wing CG relative to the hinge: (-D, r_cg, 0) in wing axes (spec §2.3).
        rho_z = (C_wI.T * sp.Matrix([-P["D"], P["r_cg"], 0]))[2].xreplace(eta_sub)
        self.rho_z = red(rho_z)
        T = (
            (P["m_v"] * w**2 + P["I_yb"] * thd**2) / 2
            + P["m_w"] * w * ddt(rho_z)
            + (P["I_x"] * om[0] ** 2 + P["I_y"] * om[1] ** 2 + P["I_z"] * om[2] ** 2) / 2
        )
        self.T = red(T)
        self.V = red(-P["m_v"] * P["g"] * z - P["m_w"] * P["g"] * rho_z)
        # Lagrange: d/dt dT/dv - dT/dq = M qdd + f_c (sigma constant: impulse-free switch).
        E = [red(ddt(sp.diff(self.T, vi)) - sp.diff(self.T, qi)) for qi, vi in zip(q, v)]
        self.M = sp.Matrix(3, 3, lambda i, j: sp.diff(E[i], acc[j]))
        self.f_c = sp.Matrix([red(e.subs({a: 0 for a in acc})) for e in E])
        self.Q_grav = sp.Matrix([red(-sp.diff(self.V, qi)) for qi in q])

        # Aerodynamics (spec §4). Hinge velocity (0, 0, w) inertial -> wing axes.
        V_h = (C_wI * sp.Matrix([0, 0, w])).xreplace(eta_sub)
        V_sec = V_h + om.cross(sp.Matrix([0, r, 0]))  # hinge-line point at span r
        Vx, Vz, omy = V_sec[0], V_sec[2], om[1]
        base = {w: 0, thd: 0}
        Vx0, Vz0 = Vx.subs(base), Vz.subs(base)
        absV0 = r * sigma * phid  # |V| at w = theta_dot = 0: r |phi_dot| = r sigma phi_dot
        # Unit vector of the base velocity; the factor sigma^2 (= 1) clears 1/sigma.
        ex = red(sp.cancel(Vx0 / absV0 * sigma**2))
        ez = red(sp.cancel(Vz0 / absV0 * sigma**2))
        # First-order Taylor in (w, theta_dot): d(|V| V_z) = V_z (e . dV) + |V| dV_z.
        VVz_lin = red(absV0 * Vz0 + Vz0 * (ex * (Vx - Vx0) + ez * (Vz - Vz0)) + absV0 * (Vz - Vz0))
        self.V_x, self.V_z, self.omega_y = Vx, Vz, omy
        self.VVz = sp.sqrt(Vx**2 + Vz**2) * Vz
        self.VVz_lin = VVz_lin
        rho, CLa, k = P["rho"], P["C_La"], P["k"]
        dx = k - c / 4  # hinge -> 3/4 chord (spec §4.1)
        dac = 3 * c / 4 - k  # hinge -> 1/4 chord, along +x_w
        Fz_p = -rho * CLa * c * VVz_lin / 2 - sp.pi * rho * c * dx * Vx * omy
        Fx_p = sp.pi * rho * c * dx * Vz * omy

        def span(e):  # 2 * integral over the span of a polynomial in (r, c) -> I_mn
            poly = sp.Poly(sp.expand(e), r, c)
            return sum((coef * P[f"I_{m}{n}"] for (m, n), coef in poly.terms()), sp.S(0))

        loads = {
            "F_x": span(Fx_p),
            "F_z": span(Fz_p),
            "M_x": span(Fz_p * r),
            "M_y": P["s_My"] * span(Fz_p * dac),
            "M_z": -span(Fx_p * r),
        }
        self.loads = loads
        F = sp.Matrix([loads["F_x"], 0, loads["F_z"]])
        Mm = sp.Matrix([loads["M_x"], loads["M_y"], loads["M_z"]])
        # The moment each generalised force sees: the loads themselves, except for the
        # non-physical factors kappa_theta (on M_x in Q_theta) and kappa_D (on the translational
        # flap drag M_x0 = -1/2 rho C_La I_31 s_a phi_dot |phi_dot| in Q_phi), both 1 physically.
        Mx0 = -rho * CLa * P["I_31"] * s_a * sigma * phid**2 / 2
        self.M_x0 = Mx0
        M_seen = {
            w: Mm,
            phid: sp.Matrix([loads["M_x"] + (P["kap_D"] - 1) * Mx0, loads["M_y"], loads["M_z"]]),
            thd: sp.Matrix([P["kap_th"] * loads["M_x"], loads["M_y"], loads["M_z"]]),
        }
        # Virtual power: Q_j = F . dv_hinge/dv_j + M . domega/dv_j.
        self.Q_aero = sp.Matrix([red(F.dot(sp.diff(V_h, vi)) + M_seen[vi].dot(sp.diff(om, vi))) for vi in v])
        # Flap torque per unit tau: -k_s on the wing, +k_s on the body (body omega = theta_dot j_s).
        k_s_w = (C_ws * sp.Matrix([0, 0, 1])).xreplace(eta_sub)
        om_b_s = sp.Matrix([0, thd, 0])
        self.Q_torque = sp.Matrix(
            [red(-k_s_w.dot(sp.diff(om, vi)) + sp.Matrix([0, 0, 1]).dot(sp.diff(om_b_s, vi))) for vi in v]
        )

    def _reduce_sigma(self, e):
        """Exact σ² = 1 reduction: e(σ) -> ½(e(1)+e(−1)) + ½σ(e(1)−e(−1))."""
        sp, s = self.sp, self.sigma
        e = self.sp.sympify(e)
        if s not in e.free_symbols:
            return sp.expand(e)
        ep, em = e.subs(s, 1), e.subs(s, -1)
        return sp.expand((ep + em) / 2) + s * sp.expand((ep - em) / 2)

    def variant(self, theta_row: str):
        """Inertia matrix and right-hand side (M, rhs), M q̈ = rhs + [0,1,0]ᵀ τ, for a θ-row variant."""
        sp = self.sp
        rhs = self.Q_grav + self.Q_aero - self.f_c
        if theta_row == "consistent":
            return self.M, rhs
        if theta_row == "paper":
            M = self.M.copy()
            M[2, :] = sp.Matrix([[0, 0, self.params["I_yb"]]])
            rhs = rhs.copy()
            rhs[2] = self.Q_aero[2]
            return M, rhs
        raise ValueError(f"theta_row must be one of {THETA_ROWS}, got {theta_row!r}")


@functools.lru_cache(maxsize=None)
def symbolic_derivation() -> SymbolicDerivation:
    """The sympy derivation of the model (built once per process, ≈ 1 s)."""
    return SymbolicDerivation()


# ---------------------------------------------------------------------------------------------
# Code generation: polynomials in trig/velocity atoms with parameter coefficients folded into
# per-parameter-set constants, so the batched code never multiplies parameters into arrays.
# ---------------------------------------------------------------------------------------------


def _cse(exprs):
    """Common-subexpression elimination for lambdify; order='none' is ~5x faster to build."""
    return symbolic_derivation().sp.cse(exprs, order="none")


class _FastKernel:
    """Lambdified polynomial kernel in the atoms (sφ, cφ, sθ, cθ, w, φ̇, θ̇, σ) [θ → θ + β_b].

    Each output expression is expanded as a polynomial in the atoms; its coefficients (parameter
    expressions) are replaced by constants K_i, evaluated once per parameter set. ``values``
    returns the expressions; ``full`` (generated on first use) also their derivatives w.r.t.
    ``deriv_vars``, in blocks of ``len(exprs)``; identically zero outputs are the int 0.
    """

    def __init__(self, exprs, deriv_vars=()):
        d = symbolic_derivation()
        sp = d.sp
        z, phi, th, w, phid, thd = d.x
        P = d.params
        sphi, cphi, sth, cth, sig = sp.symbols("sphi cphi sth cth sig", real=True)
        self._atoms = atoms = (sphi, cphi, sth, cth, w, phid, thd, sig)
        trig = {
            sp.sin(phi): sphi, sp.cos(phi): cphi,
            sp.sin(th + P["beta_b"]): sth, sp.cos(th + P["beta_b"]): cth, d.sigma: sig,
        }
        kappa = {}

        def fold(e):
            e = sp.expand(sp.sympify(e).xreplace(trig))
            left = e.free_symbols & {z, phi, th, d.sigma}
            if left:
                raise RuntimeError(f"kernel expression not polynomial in the atoms: {left}")
            out = sp.S(0)
            for mon, coef in sp.Poly(e, *atoms).terms():
                if coef not in kappa:
                    kappa[coef] = sp.Symbol(f"K{len(kappa)}")
                out += kappa[coef] * sp.Mul(*[a**k for a, k in zip(atoms, mon)])
            return out

        self._folded = [fold(e) for e in exprs]
        self._deriv_vars = tuple(deriv_vars)
        self._ks = tuple(kappa.values())
        self._values_fn = self._lambdify(self._folded)
        self._full_fn = None
        pnames = sorted({s.name for cf in kappa for s in cf.free_symbols})
        self._pnames = pnames
        self._kappa_exprs = list(kappa.keys())
        self._kappa_fn = sp.lambdify([P[n] for n in pnames], self._kappa_exprs, modules="math")
        self._cache = {}

    def collected(self, outs):
        """``outs`` grouped by velocity/σ monomials (fewer array products): the exact form that
        is lambdified here and printed by :mod:`flapenv.models._hawkmoth_codegen`."""
        sp = symbolic_derivation().sp
        vel = self._atoms[4:]  # w, phi_dot, theta_dot, sigma

        def collect(e):
            if not (e.free_symbols & set(vel)):
                return e
            terms = sp.Poly(e, *vel).terms()
            return sp.Add(*[sp.Mul(*[a**k for a, k in zip(vel, mon)]) * cf for mon, cf in terms])

        return [collect(e) for e in outs]

    def _lambdify(self, outs):
        sp = symbolic_derivation().sp
        return sp.lambdify(self._atoms + self._ks, self.collected(outs), modules="numpy", cse=_cse)

    def full_exprs(self):
        """The folded outputs followed by their derivatives w.r.t. ``deriv_vars`` (blocks)."""
        sp = symbolic_derivation().sp
        sphi, cphi, sth, cth, w, phid, thd, sig = self._atoms
        by_name = {"w": w, "phi_dot": phid, "theta_dot": thd, "sigma": sig}

        def deriv(e, var):  # d/d(phi) acts on (sin, cos) atoms by the chain rule
            if var == "phi":
                return sp.expand(sp.diff(e, sphi) * cphi - sp.diff(e, cphi) * sphi)
            if var == "theta":
                return sp.expand(sp.diff(e, sth) * cth - sp.diff(e, cth) * sth)
            return sp.diff(e, by_name[var])

        outs = list(self._folded)
        for var in self._deriv_vars:
            outs += [deriv(e, var) for e in self._folded]
        return outs

    def _build_full(self):
        self._full_fn = self._lambdify(self.full_exprs())

    def kappa(self, p: HawkmothParams):
        """Constants K_i for ``p`` (cached per parameter object)."""
        hit = self._cache.get(id(p))
        if hit is not None and hit[0] is p:
            return hit[1]
        vals = p._symbol_values
        kv = tuple(float(v) for v in self._kappa_fn(*[vals[n] for n in self._pnames]))
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[id(p)] = (p, kv)
        return kv

    def values(self, p, *atoms):
        return self._values_fn(*atoms, *self.kappa(p))

    def full(self, p, *atoms):
        if self._full_fn is None:
            self._build_full()
        return self._full_fn(*atoms, *self.kappa(p))


_M_IDX = [(i, j) for i in range(3) for j in range(3)]
_JAC_VARS = ("phi", "theta", "w", "phi_dot", "theta_dot", "sigma")


def _physical_kappa(exprs):
    """``exprs`` with κ_θ = κ_D = 1 substituted (the kernels of the physical model: the
    expressions, and so the generated arithmetic, of a derivation without the factors)."""
    P = symbolic_derivation().params
    one = {P["kap_th"]: 1, P["kap_D"]: 1}
    return [symbolic_derivation().sp.sympify(e).xreplace(one) for e in exprs]


@functools.lru_cache(maxsize=None)
def _eom_kernel(variant: str) -> _FastKernel:
    """Kernel of [M_ij (9, row-major), rhs_i (3)] of a :data:`KERNEL_VARIANTS` member (a θ-row
    name is the κ = 1 variant); ``full`` adds their derivatives w.r.t. (φ, θ, w, φ̇, θ̇, σ) in
    blocks of 12 in that order."""
    if variant not in KERNEL_VARIANTS:
        raise ValueError(f"variant must be one of {KERNEL_VARIANTS}, got {variant!r}")
    M, rhs = symbolic_derivation().variant(variant.removesuffix("_kappa"))
    exprs = [M[i, j] for i, j in _M_IDX] + list(rhs)
    if not variant.endswith("_kappa"):
        exprs = _physical_kappa(exprs)
    return _FastKernel(exprs, deriv_vars=_JAC_VARS)


@functools.lru_cache(maxsize=None)
def _qaero_kernel(kappa: bool = False) -> _FastKernel:
    """Kernel of Q_aero (3); ``full`` adds its derivatives w.r.t. (θ, w, θ̇). ``kappa``: keep
    κ_θ, κ_D as parameters (else substituted by 1)."""
    exprs = list(symbolic_derivation().Q_aero)
    if not kappa:
        exprs = _physical_kappa(exprs)
    return _FastKernel(exprs, deriv_vars=("theta", "w", "theta_dot"))


def _lambdify_with_params(exprs, extra_args=()):
    d = symbolic_derivation()
    sp = d.sp
    pnames = sorted(d.params)
    args = tuple(extra_args) + d.x + (d.sigma,) + tuple(d.params[n] for n in pnames)
    fn = sp.lambdify(args, list(exprs), modules="numpy", cse=_cse)
    return fn, pnames


@functools.lru_cache(maxsize=None)
def _energy_fn():
    d = symbolic_derivation()
    return _lambdify_with_params([d.T + d.V])


@functools.lru_cache(maxsize=None)
def _loads_fn():
    d = symbolic_derivation()
    L = d.loads
    return _lambdify_with_params([L["F_x"], L["F_z"], L["M_x"], L["M_y"], L["M_z"]] + list(d.Q_aero))


@functools.lru_cache(maxsize=None)
def _section_fn():
    d = symbolic_derivation()
    return _lambdify_with_params([d.V_x, d.V_z, d.omega_y, d.VVz, d.VVz_lin], extra_args=(d.r,))


def _call_with_params(fn_pnames, p, *args):
    fn, pnames = fn_pnames
    vals = p._symbol_values
    return fn(*args, *[vals[n] for n in pnames])


# ---------------------------------------------------------------------------------------------
# Numerical evaluation
# ---------------------------------------------------------------------------------------------


def torque(t, U1, U2, omega):
    """Flap torque τ_φ(t) = U1 cos ωt + U2 sin ωt [N m] (paper eq. 23). Broadcasts."""
    wt = omega * np.asarray(t, dtype=float)
    return U1 * np.cos(wt) + U2 * np.sin(wt)


def sign_function(phi_dot, p=None):
    """σ(φ̇) and dσ/dφ̇ for ``p.sign_mode``: h = (2/π) atan(n φ̇) or sign (derivative 0 a.e.)."""
    p = _params(p)
    phid = np.asarray(phi_dot, dtype=float)
    if p.sign_mode == "exact":
        return np.sign(phid), np.zeros_like(phid)
    n = p.n
    return (2.0 / math.pi) * np.arctan(n * phid), (2.0 * n / math.pi) / (1.0 + (n * phid) ** 2)


def _state(x):
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != 6:
        raise ValueError(
            f"x must have shape (..., 6) = [z, phi, theta, w, phi_dot, theta_dot], got {np.shape(x)}"
        )
    return x


def _stack(parts, shape):
    out = np.empty(shape + (len(parts),))
    for j, v in enumerate(parts):
        out[..., j] = v
    return out


# The compiled kernels (flapenv.models._hawkmoth_numba, on the generated _hawkmoth_kernels) are
# imported on first use: importing this module imports neither numba nor sympy.
_NB = None


def _nb():
    global _NB
    if _NB is None:
        from . import _hawkmoth_numba

        _NB = _hawkmoth_numba
    return _NB


#: Columns of the per-member input array of the compiled field / Jacobian kernels.
_IN_COLS = ("t", "U1", "U2", "w_gust", "d_mass", "d_inertia", "sigma")
_IN_INDEX = {k: j for j, k in enumerate(_IN_COLS)}


def _batch(x, **cols):
    """Batch shape, states (N, 6) and the per-member inputs (N, 7) for the compiled kernels.

    ``cols``: values (broadcastable to the batch) for the columns of :data:`_IN_COLS`; missing or
    None → 0 (σ is only read when frozen).
    """
    shape = x.shape[:-1]
    vals = []
    for k, v in cols.items():
        if v is None:
            continue
        s_ = np.shape(v)
        if s_ != shape and s_ != ():
            shape = np.broadcast_shapes(shape, s_)
        vals.append((_IN_INDEX[k], v))
    n = math.prod(shape)
    X = x if x.shape[:-1] == shape else np.broadcast_to(x, shape + (6,))
    X = np.ascontiguousarray(X, dtype=float).reshape(n, 6)
    IN = np.zeros((n, len(_IN_COLS)))
    view = IN.reshape(shape + (len(_IN_COLS),))
    for j, v in vals:
        view[..., j] = v
    return shape, X, IN


def _sign_mode(p, sigma):
    """Kernel sign mode: 0 smooth, 1 exact, 2 frozen σ (from ``sigma``)."""
    return p._kernel_data[1] if sigma is None else 2


def _values_call(p, x, sigma):
    row, mode, K, C = p._kernel_data
    shape, X, IN = _batch(x, sigma=sigma)
    out = np.empty((X.shape[0], 12))
    _nb().values_batch(row, _sign_mode(p, sigma), X, IN, C, K, out)
    return shape, out


def _field_call(p, x, sigma=None, **cols):
    row, mode, K, C = p._kernel_data
    shape, X, IN = _batch(x, sigma=sigma, **cols)
    out = np.empty((X.shape[0], 6))
    _nb().field_batch(row, _sign_mode(p, sigma), X, IN, C, K, out)
    return out.reshape(shape + (6,))


def _jac_call(p, x, sigma, part, froute=0, **cols):
    row, mode, K, C = p._kernel_data
    shape, X, IN = _batch(x, sigma=sigma, **cols)
    n = X.shape[0]
    J, F, Yv = np.empty((n, 6, 6)), np.empty((n, 6)), np.empty((n, 6))
    _nb().jac_batch(row, _sign_mode(p, sigma), X, IN, C, K, part, froute, J, F, Yv)
    return J.reshape(shape + (6, 6)), F.reshape(shape + (6,)), Yv.reshape(shape + (6,))


def ZY(x, p=None, sigma=None):
    """Drift Z(x) and input field Y(x), each shaped (..., 6), in one pass.

    Parameters
    ----------
    x : array_like, shape (..., 6)
        States [z, φ, θ, w, φ̇, θ̇].
    p : HawkmothParams or None
        Parameters (None: defaults).
    sigma : array_like or None
        Override of the stroke sign σ (e.g. ±1 held fixed); None uses ``p.sign_mode``.
    """
    p = _params(p)
    x = _state(x)
    row, mode, K, C = p._kernel_data
    shape, X, IN = _batch(x, sigma=sigma)
    n = X.shape[0]
    Zv, Yv = np.empty((n, 6)), np.empty((n, 6))
    _nb().zy_batch(row, _sign_mode(p, sigma), X, IN, C, K, Zv, Yv)
    return Zv.reshape(shape + (6,)), Yv.reshape(shape + (6,))


def Z(x, p=None, sigma=None):
    """Drift vector field Z(x) = [q̇; M⁻¹ rhs], shape (..., 6). See :func:`ZY`."""
    return ZY(x, p, sigma)[0]


def Y(x, p=None, sigma=None):
    """Input vector field Y(x) = [0; M⁻¹ e_φ], shape (..., 6). See :func:`ZY`."""
    return ZY(x, p, sigma)[1]


def _U(p, U):
    if U is None:
        return p.U_dagger, 0.0
    try:
        U1, U2 = U
    except (TypeError, ValueError):
        raise TypeError("U must be a pair (U1, U2) of torque amplitudes [N m]") from None
    return U1, U2


def f_tau(x, tau, p=None, sigma=None):
    """ẋ = Z(x) + Y(x) τ for a given flap torque τ [N m] (broadcastable to x.shape[:-1])."""
    p = _params(p)
    # one solve, q_ddot = M^-1 (rhs + e_phi tau); tau = U1 cos(0) + U2 sin(0) = U1 exactly
    return _field_call(p, _state(x), sigma, U1=tau)


def f(t, x, p=None, U=None, sigma=None):
    """Vector field ẋ = Z(x) + Y(x) τ(t), τ = U1 cos ωt + U2 sin ωt.

    Parameters
    ----------
    t : float or array_like
        Time [s], broadcastable to ``x.shape[:-1]``.
    x : array_like, shape (..., 6)
        States [z, φ, θ, w, φ̇, θ̇].
    p : HawkmothParams or None
    U : (U1, U2) or None
        Torque amplitudes [N m] (each broadcastable to the batch); None → (U†, 0).
    sigma : array_like or None
        Frozen stroke sign (see :func:`ZY`).
    """
    p = _params(p)
    U1, U2 = _U(p, U)
    return _field_call(p, _state(x), sigma, t=t, U1=U1, U2=U2)


def eom_terms(p, sphi, cphi, sth, cth, w, phi_dot, theta_dot, sigma, derivatives=False):
    """Entries of M (9, row-major) and rhs (3) of M q̈ = rhs + e_φ τ from the kernel atoms.

    The generated kernel is a polynomial in the atoms (sin φ, cos φ, sin θ', cos θ', w, φ̇, θ̇,
    σ) with θ' = θ + β_b, evaluated with ``+``, ``-``, ``*`` and integer powers only, so the atoms
    may be any objects supporting that arithmetic with floats (numpy arrays, or e.g. truncated
    Taylor series for exact higher derivatives along a curve). Identically zero entries come
    back as the int 0.

    Parameters
    ----------
    p : HawkmothParams or None
    sphi, cphi, sth, cth, w, phi_dot, theta_dot, sigma
        The atoms (σ is the stroke sign, not computed here).
    derivatives : bool
        Also return the derivatives of the 12 entries with respect to (φ, θ, w, φ̇, θ̇, σ),
        σ held independent of φ̇ (chain rule through σ(φ̇) is the caller's business).

    Returns
    -------
    list
        12 entries, or 12 × 7 entries (values, then one block of 12 per variable in the order
        above) with ``derivatives=True``.
    """
    p = _params(p)
    k = _eom_kernel(p.kernel_variant)
    args = (sphi, cphi, sth, cth, w, phi_dot, theta_dot, sigma)
    return list(k.full(p, *args) if derivatives else k.values(p, *args))


def dZdx(x, p=None, sigma=None):
    """Exact Jacobian ∂Z/∂x, shape (..., 6, 6), J[..., i, j] = ∂Z_i/∂x_j (through σ(φ̇) too,
    unless ``sigma`` is frozen; with ``sign_mode='exact'`` dσ/dφ̇ = 0 a.e.)."""
    return _jac_call(_params(p), _state(x), sigma, 1)[0]


def dYdx(x, p=None, sigma=None):
    """Exact Jacobian ∂Y/∂x, shape (..., 6, 6)."""
    return _jac_call(_params(p), _state(x), sigma, 2)[0]


def dfdx(t, x, p=None, U=None, sigma=None):
    """Exact Jacobian of :func:`f`: ∂Z/∂x + ∂Y/∂x τ(t), shape (..., 6, 6)."""
    p = _params(p)
    U1, U2 = _U(p, U)
    return _jac_call(p, _state(x), sigma, 0, t=t, U1=U1, U2=U2)[0]


def f_dfdx(t, x, p=None, U=None, sigma=None):
    """:func:`f`, :func:`dfdx` and :func:`Y` from one kernel evaluation (e.g. for adaptive
    integration of the variational equations). Returns (f (..., 6), J (..., 6, 6), Y (..., 6));
    here f is evaluated as Z + Y τ (equal to :func:`f` to rounding)."""
    p = _params(p)
    U1, U2 = _U(p, U)
    J, F, Yv = _jac_call(p, _state(x), sigma, 0, t=t, U1=U1, U2=U2)
    return F, J, Yv


def eom(x, p=None, sigma=None):
    """Inertia matrix M (..., 3, 3) and right-hand side rhs (..., 3) of M q̈ = rhs + e_φ τ."""
    p = _params(p)
    shape, out = _values_call(p, _state(x), sigma)
    return out[:, :9].reshape(shape + (3, 3)), np.ascontiguousarray(out[:, 9:]).reshape(shape + (3,))


# ---------------------------------------------------------------------------------------------
# The flier protocol (flapenv.models.protocol)
# ---------------------------------------------------------------------------------------------


def _finite_input(name, v, tail=()):
    """``v`` as a float array (or a finite Python float), finite, last axis ``tail[0]`` if given."""
    if not tail and (type(v) is float or is_number(v)):  # the common scalar first: a hot path
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite")
        return float(v)
    a = np.asarray(v, dtype=float)
    if tail and (a.ndim == 0 or a.shape[-1] != tail[0]):
        raise ValueError(f"{name} must have shape (..., {tail[0]}) = {tail[1]}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


class HawkmothFlier:
    """The three-DOF hawkmoth as a :class:`flapenv.models.protocol.Flier` (compiled kernels).

    States :data:`STATE_NAMES` ``[z, φ, θ, w, φ̇, θ̇]``; inputs ``u = (U1, U2)`` [N m], the
    amplitudes of the flap torque τ = U1 cos ωt + U2 sin ωt; ``u_nominal = (U†, 0)``.
    ``wind[..., 1]`` is the vertical gust [m/s, positive down]: the aerodynamics sees the
    air-relative heave velocity w − w_gust, inertia, gravity and ż = w the inertial w (exact for
    this model: w enters the right-hand side only through the aerodynamic generalised forces;
    the Coriolis terms and gravity are w-free and M depends on q and σ only). The forward component ``wind[..., 0]`` is ignored: the model restrains forward
    motion. ``mods``: multiplicative body-mass and pitch-inertia scales
    (:class:`~flapenv.models.protocol.Mods`; m_b → s m_b with the wing mass unchanged, i.e.
    M11 += (s − 1) m_b and the weight += (s − 1) m_b g; I_yb → s I_yb, M33 += (s − 1) I_yb),
    broadcast to the flattened batch (N,).

    Parameters
    ----------
    params : HawkmothParams or None
        None → the defaults (the paper's values).
    """

    name = "hawkmoth"
    state_names = STATE_NAMES
    input_names = ("U1", "U2")

    def __init__(self, params: Optional[HawkmothParams] = None):
        self.params = _params(params)

    def __repr__(self):
        return f"HawkmothFlier(theta_row={self.params.theta_row!r}, sign_mode={self.params.sign_mode!r})"

    @property
    def period(self) -> float:
        """Flapping period T [s]."""
        return self.params.period

    @property
    def u_nominal(self) -> np.ndarray:
        """(U†, 0) [N m]: the reference torque of the paper (§4.1)."""
        return np.array([self.params.U_dagger, 0.0])

    def _cols(self, t, x, u, wind, mods):
        x = check_state(x, 6, STATE_NAMES)
        t = _finite_input("t", t)
        u = self.u_nominal if u is None else _finite_input("u", u, (2, "(U1, U2) [N m]"))
        shape = x.shape[:-1]
        for name, s_ in (("t", np.shape(t)), ("u", u.shape[:-1])):
            if s_ == shape or s_ == ():
                continue
            try:
                shape = np.broadcast_shapes(shape, s_)
            except ValueError:
                raise ValueError(f"{name} must broadcast to the batch shape {shape}, got shape {s_}") from None
        cols = {"t": t, "U1": u[..., 0], "U2": u[..., 1]}
        if wind is not None:
            wind = _finite_input("wind", wind, (2, "(forward, down) [m/s]"))
            if wind.shape[:-1] not in (shape, ()):
                try:
                    shape = np.broadcast_shapes(shape, wind.shape[:-1])
                except ValueError:
                    raise ValueError(f"wind must broadcast to the batch shape {shape}, got shape {wind.shape}") from None
            cols["w_gust"] = wind[..., 1]
        if mods is not None:
            n = math.prod(shape)
            ms, is_ = as_mods(mods, n)
            cols["d_mass"] = (ms - 1.0).reshape(shape)
            cols["d_inertia"] = (is_ - 1.0).reshape(shape)
        return x, cols

    def f(self, t, x, u=None, *, wind=None, mods=None) -> np.ndarray:
        """dx/dt, shape ``(..., 6)``; ``u=None`` → :attr:`u_nominal`.

        Parameters
        ----------
        t : float or array_like
            Time [s], broadcastable to the batch.
        x : array_like, shape (..., 6)
        u : array_like (..., 2) or None
        wind : array_like (..., 2) or None
            (forward, down) air velocity [m/s]; only the vertical gust ``wind[..., 1]`` acts.
        mods : Mods, dict or None
        """
        x, cols = self._cols(t, x, u, wind, mods)
        return _field_call(self.params, x, None, **cols)

    def f_and_dfdx(self, t, x, u=None, *, wind=None, mods=None):
        """(dx/dt (..., 6), ∂f/∂x (..., 6, 6)) from one kernel evaluation; dx/dt equals
        :meth:`f` to rounding (the derivative kernel has its own common subexpressions), the
        Jacobian is exact (with the chain rule through σ(φ̇) for the smooth sign)."""
        x, cols = self._cols(t, x, u, wind, mods)
        J, F, _ = _jac_call(self.params, x, None, 0, froute=1, **cols)
        return F, J

    def dfdx(self, t, x, u=None, *, wind=None, mods=None) -> np.ndarray:
        """∂f/∂x, shape (..., 6, 6) (see :meth:`f_and_dfdx`)."""
        return self.f_and_dfdx(t, x, u, wind=wind, mods=mods)[1]

    def advance(self, t0, x, u, h: float, n_steps: int, *, wind=None, mods=None, num_threads=1):
        """``n_steps`` classical RK4 steps of size ``h`` [s], compiled, per member.

        Parameters
        ----------
        t0 : float or array_like (N,)
            Start times [s].
        x : array_like (N, 6)
            Start states.
        u : array_like (N, 2) or (2,) or None
            Torque amplitudes (U1, U2) [N m], held over the steps; None → :attr:`u_nominal`.
        h : float
            Step size [s], finite and > 0.
        n_steps : int
            Number of steps, >= 0.
        wind : array_like (N, 2), (N, n_steps, 2) or None
            Air velocity held, or per step (the caller samples it, e.g. at the step midpoints);
            the vertical component [..., 1] is the gust (positive down).
        mods : Mods, dict or None
        num_threads : int or "auto"
            Threads the members are split over (contiguous blocks); results are bit-identical
            for any count. ``"auto"``: the cores this process may use.

        Returns
        -------
        AdvanceResult
            ``x`` (N, 6) after the steps and ``ok`` (N,): False where the state turned
            non-finite (that member is frozen at its last finite state). Never raises for a
            diverging member.
        """
        x = check_state(x, 6, STATE_NAMES)
        if x.ndim != 2:
            raise ValueError(f"x must have shape (N, 6) = {list(STATE_NAMES)}, got {x.shape}")
        n = x.shape[0]
        n_steps = count("n_steps", n_steps)
        h = number("h", h, lo=0.0, lo_open=True, unit="s")
        t0a = _finite_input("t0", t0)
        try:
            t0 = np.ascontiguousarray(np.broadcast_to(t0a, (n,)))
        except ValueError:
            raise ValueError(f"t0 must broadcast to ({n},), got shape {np.shape(t0a)}") from None
        u = batch_inputs("u", self.u_nominal if u is None else _finite_input("u", u), n, 2)
        w = rk4_advance_wind(wind, n, n_steps)
        if not np.all(np.isfinite(w)):
            raise ValueError("wind must be finite")
        ms, is_ = as_mods(mods, n)
        xo, ok = self._advance_blocks(t0, np.ascontiguousarray(x), u, float(h), n_steps, w, ms - 1.0, is_ - 1.0,
                                      resolve_threads(num_threads))
        return AdvanceResult(x=xo, ok=ok)

    def advance_raw(self, t0, x, u, h, n_steps, wind, mass_scale, inertia_scale, num_threads=1):
        """:meth:`advance` without argument checks, for the environments' hot loop: ``t0`` (N,),
        ``x`` (N, 6), ``u`` (N, 2), ``mass_scale``, ``inertia_scale`` (N,), ``wind``
        (N, n_steps, 2) or None, all float64 and C-contiguous, ``num_threads`` a positive int;
        returns ``(x, ok)``."""
        if wind is None:
            wind = self._zero_wind(x.shape[0], n_steps)
        return self._advance_blocks(t0, x, u, h, n_steps, wind, mass_scale - 1.0, inertia_scale - 1.0, num_threads)

    def _advance_blocks(self, t0, x, u, h, n_steps, w, dm, di, num_threads):
        row, mode, K, C = self.params._kernel_data
        n = x.shape[0]
        xo = np.empty((n, 6))
        ok = np.empty(n, dtype=np.bool_)
        kernel = _nb().advance_batch
        if n_blocks(n, num_threads) == 1:  # the scalar env's path: no slicing, no pool
            kernel(row, mode, x, t0, u, h, n_steps, w, dm, di, C, K, xo, ok)
            return xo, ok

        def block(lo, hi):
            kernel(row, mode, x[lo:hi], t0[lo:hi], u[lo:hi], h, n_steps, w[lo:hi], dm[lo:hi], di[lo:hi], C, K,
                   xo[lo:hi], ok[lo:hi])

        for_blocks(n, num_threads, block)
        return xo, ok

    # ------------------------------------------------------------------ averaging split
    # (flapenv.models.protocol.AveragingFlier: ẋ = Z(x) + Y(x) τ(t), τ = U1 cos ωt + U2 sin ωt)
    def drift(self, x, *, sigma=None) -> np.ndarray:
        """Drift field Z(x) = [q̇; M⁻¹ rhs], shape (..., 6); ``sigma``: frozen stroke sign σ
        (broadcastable to the batch, e.g. ±1) instead of σ(φ̇) of ``params.sign_mode``."""
        return ZY(x, self.params, sigma)[0]

    def input_field(self, x, *, sigma=None) -> np.ndarray:
        """Input field Y(x) = [0; M⁻¹ e_φ], shape (..., 6) (the flapping flow's generator)."""
        return ZY(x, self.params, sigma)[1]

    def drift_and_input_field(self, x, *, sigma=None):
        """(Z(x), Y(x)), each (..., 6), from one kernel pass."""
        return ZY(x, self.params, sigma)

    def drift_jacobian(self, x, *, sigma=None) -> np.ndarray:
        """Exact ∂Z/∂x, shape (..., 6, 6) (through σ(φ̇) too unless ``sigma`` is frozen)."""
        return dZdx(x, self.params, sigma)

    def input_field_jacobian(self, x, *, sigma=None) -> np.ndarray:
        """Exact ∂Y/∂x, shape (..., 6, 6)."""
        return dYdx(x, self.params, sigma)

    def torque(self, t, u=None):
        """Flap torque τ(t) = U1 cos ωt + U2 sin ωt [N m] for ``u = (U1, U2)`` (None: U†, 0)."""
        U1, U2 = self.u_nominal if u is None else np.moveaxis(np.asarray(u, dtype=float), -1, 0)
        return torque(t, U1, U2, self.params.omega)

    def f_dfdx_and_input_field(self, t, x, u=None):
        """(f (..., 6), ∂f/∂x (..., 6, 6), Y (..., 6)) from one kernel evaluation, f evaluated
        as Z + Y τ (equal to :meth:`f` to rounding): the variational equations with respect to
        the state and to a torque amplitude in one call. ``u`` as in :meth:`f`."""
        x, cols = self._cols(t, x, u, None, None)
        J, F, Yv = _jac_call(self.params, x, None, 0, **cols)
        return F, J, Yv

    def stroke_sign(self, phi_dot):
        """σ(φ̇) and dσ/dφ̇ of ``params.sign_mode`` (smoothed h = (2/π) atan(n φ̇), or sign)."""
        return sign_function(phi_dot, self.params)

    def eom_terms(self, sphi, cphi, sth, cth, w, phi_dot, theta_dot, sigma, derivatives=False):
        """The 12 entries of M and rhs on any arithmetic (e.g. Taylor jets), see :func:`eom_terms`."""
        return eom_terms(self.params, sphi, cphi, sth, cth, w, phi_dot, theta_dot, sigma, derivatives)

    def single_body_dfdx(self, t, x_sb, *, phi_mean: float = 0.0, phi_amp=None) -> np.ndarray:
        """Exact Jacobian of the servo-driven single-body model (spec §8.5), see
        :func:`single_body_dfdx`."""
        return single_body_dfdx(t, x_sb, self.params, phi_mean=phi_mean, phi_amp=phi_amp)

    def _zero_wind(self, n, n_steps):
        z = getattr(self, "_zw", None)
        if z is None or z.shape != (n, n_steps, 2):
            z = self._zw = np.zeros((n, n_steps, 2))
        return z


def _sym_args(x, p, sigma):
    x = _state(x)
    if sigma is None:
        sigma = sign_function(x[..., 4], p)[0]
    return [x[..., i] for i in range(6)] + [np.asarray(sigma, dtype=float)]


def energy(x, p=None, sigma=None):
    """Total mechanical energy T + V [J] of the consistent Lagrangian (spec §3.1), shape (...).

    Conserved by the "consistent" variant when σ is frozen, ρ = 0 and τ = 0 (spec §11.2).
    """
    p = _params(p)
    e = _call_with_params(_energy_fn(), p, *_sym_args(x, p, sigma))[0]
    return np.broadcast_to(e, _state(x).shape[:-1])


def aero_loads(x, p=None, sigma=None):
    """Wing-pair aerodynamic loads in wing axes (spec §4.4): dict F_x, F_z [N], M_x, M_y, M_z
    [N m] about the hinge, each shaped (...)."""
    p = _params(p)
    vals = _call_with_params(_loads_fn(), p, *_sym_args(x, p, sigma))
    shape = _state(x).shape[:-1]
    names = ("F_x", "F_z", "M_x", "M_y", "M_z")
    return {k: np.broadcast_to(v, shape) for k, v in zip(names, vals[:5])}


def generalized_aero_forces(x, p=None, sigma=None):
    """Generalised aerodynamic forces Q_aero = (Q_z, Q_φ, Q_θ) by virtual power, shape (..., 3)."""
    p = _params(p)
    vals = _call_with_params(_loads_fn(), p, *_sym_args(x, p, sigma))
    shape = _state(x).shape[:-1]
    return _stack(vals[5:], shape)


def section_kinematics(x, r, p=None, sigma=None):
    """Section kinematics at span r [m] (spec §4.2–4.3): dict V_x, V_z [m/s], omega_y [rad/s],
    the exact |V| V_z and its linearisation r² A2 + r A1 [m²/s²]."""
    p = _params(p)
    vals = _call_with_params(_section_fn(), p, np.asarray(r, dtype=float), *_sym_args(x, p, sigma))
    shape = np.broadcast_shapes(_state(x).shape[:-1], np.shape(r))
    names = ("V_x", "V_z", "omega_y", "VVz", "VVz_lin")
    return {k: np.broadcast_to(v, shape) for k, v in zip(names, vals)}


# ---------------------------------------------------------------------------------------------
# Single-body (servo-driven wing) model, spec §8.5
# ---------------------------------------------------------------------------------------------


def _single_body_parts(t, x_sb, p, phi_mean, phi_amp, full):
    p = _params(p)
    x_sb = np.asarray(x_sb, dtype=float)
    if x_sb.ndim == 0 or x_sb.shape[-1] != 3:
        raise ValueError(f"x_sb must have shape (..., 3) = [theta, w, theta_dot], got {x_sb.shape}")
    amp = p.phi_amp_balance if phi_amp is None else phi_amp
    wt = p.omega * np.asarray(t, dtype=float)
    phi = phi_mean - amp * np.cos(wt)
    phid = amp * p.omega * np.sin(wt)
    shape = np.broadcast_shapes(x_sb.shape[:-1], np.shape(phi))
    phi, phid = np.broadcast_to(phi, shape), np.broadcast_to(phid, shape)
    th = x_sb[..., 0] + p.beta_b
    sig, _ = sign_function(phid, p)
    kern = _qaero_kernel(p.kernel_variant.endswith("_kappa"))
    atoms = (np.sin(phi), np.cos(phi), np.sin(th), np.cos(th), x_sb[..., 1], phid, x_sb[..., 2], sig)
    out = kern.full(p, *atoms) if full else kern.values(p, *atoms)
    return p, x_sb, shape, out


def single_body_f(t, x_sb, p=None, phi_mean=0.0, phi_amp=None):
    """Single-body model ẋ_sb for x_sb = [θ, w, θ̇] with the wing servo-driven,
    φ(t) = φ̄ − Φ_a cos ωt (spec §8.5): wing inertia and wing-gravity moments dropped, m_v keeps the
    wing mass: ẇ = g + Q_z/m_v, θ̈ = Q_θ/I_yb.

    Parameters
    ----------
    t : float or array_like
        Time [s], broadcastable to ``x_sb.shape[:-1]``.
    x_sb : array_like, shape (..., 3)
    p : HawkmothParams or None
    phi_mean : float
        φ̄ [rad].
    phi_amp : float or None
        Φ_a [rad]; None → √(2g/k_L)/ω (lift balance).
    """
    p, x_sb, shape, out = _single_body_parts(t, x_sb, p, phi_mean, phi_amp, full=False)
    return _stack([x_sb[..., 2], p.g + out[0] / p.m_v, out[2] / p.I_yb], shape)


def single_body_dfdx(t, x_sb, p=None, phi_mean=0.0, phi_amp=None):
    """Exact Jacobian of :func:`single_body_f`, shape (..., 3, 3)."""
    p, x_sb, shape, out = _single_body_parts(t, x_sb, p, phi_mean, phi_amp, full=True)
    J = np.zeros(shape + (3, 3))
    J[..., 0, 2] = 1.0
    for j in range(3):  # derivative blocks: theta, w, theta_dot; each (Q_z, Q_phi, Q_theta)
        blk = out[3 * (j + 1): 3 * (j + 2)]
        J[..., 1, j] = blk[0] / p.m_v
        J[..., 2, j] = blk[2] / p.I_yb
    return J


# ---------------------------------------------------------------------------------------------
# Symbolic fields for Lie brackets
# ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def symbolic_fields(p=None):
    """Sympy drift and input fields with the parameters of ``p`` substituted.

    σ is replaced by h(φ̇) = (2/π) atan(n φ̇) (``sign_mode='smooth'``) or sign(φ̇).

    Returns
    -------
    Z_expr, Y_expr : sympy.Matrix, shape (6, 1)
        Z = [q̇; M⁻¹ rhs], Y = [0; M⁻¹ e_φ] (M⁻¹ as adjugate / determinant).
    x_symbols : tuple of sympy.Symbol
        (z, phi, theta, w, phi_dot, theta_dot).
    """
    p = _params(p)
    d = symbolic_derivation()
    sp = d.sp
    M, rhs = d.variant(p.theta_row)
    vals = p._symbol_values
    subs = {d.params[n]: sp.Float(v) for n, v in vals.items()}
    phid = d.x[4]
    h = 2 / sp.pi * sp.atan(sp.Float(p.n) * phid) if p.sign_mode == "smooth" else sp.sign(phid)
    subs[d.sigma] = h
    Mn, bn = M.xreplace(subs), rhs.xreplace(subs)
    det = Mn.det(method="berkowitz")
    adj = Mn.adjugate()
    acc = (adj * bn) / det
    yv = adj[:, 1] / det
    Z_expr = sp.Matrix([d.x[3], d.x[4], d.x[5], acc[0], acc[1], acc[2]])
    Y_expr = sp.Matrix([0, 0, 0, yv[0], yv[1], yv[2]])
    return Z_expr, Y_expr, d.x

