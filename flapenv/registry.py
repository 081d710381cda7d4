"""The declarations: one :class:`FlierSpec` per flier and one :class:`TaskSpec` per registered id.

Everything that says *which* flier or task something is lives here, as data: the env classes
(:class:`flapenv.envs.FlierEnv`, :class:`flapenv.envs.FlierVectorEnv`) build a task from its
declaration, ``import flapenv`` registers every declared id with ``kwargs={"task": alias}``, the
manuals (:func:`flapenv.envs.manual.manual`) are rendered from the declarations, and the
command-line tools take their aliases from :data:`TASKS`. Adding a task is one more
:class:`TaskSpec` in :data:`TASKS`.

This module is a leaf: it imports nothing from the models or the envs (classes are named by
``"module:attribute"`` paths), so every layer may read it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping, Optional

from . import checks

__all__ = ["Argument", "Randomizable", "FlierSpec", "TaskSpec", "FLIERS", "TASKS", "ENV_IDS", "task", "alias_of",
           "SCENARIOS"]

#: The evaluator's scenarios (``controllers`` decides their disturbances); a task lists those
#: that apply to it (:attr:`TaskSpec.scenarios`).
SCENARIOS = ("nominal", "gust", "randomized", "large_perturbation")


def _thaw(v):
    return dict(v) if isinstance(v, MappingProxyType) else v


def _rebuild(cls, fields):
    return cls(**fields)


class _Picklable:
    """Declarations hold read-only mappings (``MappingProxyType``, which pickle refuses): they
    pickle as their fields with plain dicts and freeze again on load."""

    def __reduce__(self):
        return _rebuild, (type(self), {f.name: _thaw(getattr(self, f.name)) for f in dataclasses.fields(self)})


@dataclass(frozen=True)
class Argument:
    """A constructor argument of a flier or task, with its default and allowed values.

    Attributes
    ----------
    name : str
    default : object
    doc : str
        What it means (the manual's text after ``name=default``).
    lo, hi : float or None
        Closed bounds of a number (``lo_open``: ``lo`` excluded).
    choices : tuple or None
        Allowed values of a choice (then ``lo``/``hi`` are unused).
    unit : str
    """

    name: str
    default: Any
    doc: str
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    choices: Optional[tuple] = None
    unit: str = ""

    def check(self, value):
        """``value`` validated (a ``TypeError``/``ValueError`` naming the argument and the range)."""
        if self.choices is not None:
            if not isinstance(value, str):
                raise ValueError(f"{self.name} must be one of {self.choices}, got {value!r}")
            return checks.choice(self.name, value, self.choices)
        return checks.number(self.name, value, lo=self.lo, hi=self.hi, lo_open=self.lo_open, unit=self.unit)


@dataclass(frozen=True)
class Randomizable:
    """A parameter an episode may randomise: uniform in ``±range`` about nominal.

    Attributes
    ----------
    target : str
        ``"mass_scale"`` / ``"inertia_scale"`` (relative: the scale is ``1 + δ``) or
        ``"input:<i>"`` (absolute offset added to model input ``i``).
    max_range : float
        Largest accepted range (validated at construction).
    unit : str
        For messages and docs.
    """

    target: str
    max_range: float
    unit: str = "relative"


@dataclass(frozen=True)
class FlierSpec(_Picklable):
    """What an environment needs to know about one flier.

    Attributes
    ----------
    name : str
        ``"hawkmoth"`` / ``"bird"`` (also the shipped cycle of its regulation task).
    task_class : str
        ``"module:Class"`` of the runtime task (a :class:`flapenv.envs.tasks.FlierTask`).
    params_class, flier_class : str
        ``"module:Class"`` of the model's parameters and its :class:`~flapenv.models.protocol.Flier`.
    state_names, action_names : tuple of str
    state_labels, state_meanings, state_units, action_labels, action_ranges : tuple of str
        Manual texts per state / action (symbol, what the deviation is, its scale's unit; the
        physical range of an action, a template over the flier's arguments and ``params_values``).
    params_values : Mapping[str, str]
        Template name -> attribute of the default parameters, for the manual.
    state_scale, envelope, reward_weights : tuple of float
        Typical deviation (observation normalisation, reward), termination envelope and reward
        weights per state.
    effort_weight : float
    randomizable : Mapping[str, Randomizable]
    wind_components : tuple of int
        Wind components the model feels (0 forward, 1 down).
    decisions_per_wingbeat : int
        Default control decisions per wingbeat.
    arguments : tuple of Argument
        The flier's own constructor arguments (action authority).
    trim_adjusts : str
        Manual text: which inputs/parameters the trim solve sets (what ``params=`` cannot fix).
    render_scale : float
        Metres across a rendered frame.
    render_slow_motion : float
        Default slow-motion factor of videos; ``render_slow_motion_doc`` says why.
    description, action_doc, observation_note, randomize_doc : str
        Manual prose.
    """

    name: str
    title: str
    task_class: str
    params_class: str
    flier_class: str
    state_names: tuple
    state_labels: tuple
    state_meanings: tuple
    state_units: tuple
    action_names: tuple
    action_labels: tuple
    action_ranges: tuple
    state_scale: tuple
    envelope: tuple
    reward_weights: tuple
    randomizable: Mapping
    wind_components: tuple
    decisions_per_wingbeat: int
    arguments: tuple
    trim_adjusts: str
    render_scale: float
    render_slow_motion: float
    render_slow_motion_doc: str
    description: str
    action_doc: str
    observation_note: str
    randomize_doc: str
    gust_doc: str
    turbulence_doc: str
    params_values: Mapping = field(default_factory=dict)
    effort_weight: float = 0.05

    def __post_init__(self):
        for name in ("randomizable", "params_values"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))

    @property
    def cycle(self) -> str:
        """The shipped cycle of its regulation task."""
        return self.name

    @property
    def n_state(self) -> int:
        return len(self.state_names)

    @property
    def n_action(self) -> int:
        return len(self.action_names)


@dataclass(frozen=True)
class TaskSpec(_Picklable):
    """One registered id.

    Attributes
    ----------
    alias, id : str
        ``"hawkmoth_altitude"``, ``"flapenv/HawkmothAltitude-v0"``.
    flier : str
        Key of :data:`FLIERS`.
    name : str
        Runtime task name (window titles, messages).
    summary : str
        One line: what the task is.
    task_class : str or None
        ``"module:Class"`` of the runtime task; None: the flier's.
    start_cycle, target_cycle : str
        Shipped cycles an episode starts on and regulates to (equal for regulation tasks;
        the hawkmoth's altitude target is the hover cycle shifted by ``climb_m``).
    arguments : tuple of Argument
        Task-specific constructor arguments.
    fixed : Mapping
        Task-class arguments the id fixes (not user-settable).
    gust_schedule : Mapping or None
        Default gust schedule (keyword arguments of
        :class:`~flapenv.envs.disturbances.GustSchedule`).
    max_episode_steps : int
    reward_threshold : float
    decisions_per_wingbeat : int or None
        Default decisions per wingbeat (None: the flier's).
    scenarios : tuple of str
        Evaluator scenarios that apply (:data:`SCENARIOS`).
    target_shift : str or None
        The argument by which the target is the target cycle moved (the altitude change).
    description : str
        The manual's task paragraph (empty for the regulation tasks).
    notes : Mapping
        Manual sentences per section (``"observation"``, ``"reward"``, ``"start"``, ``"trim"``,
        ``"action"``, ``"start"``, an argument's name) replacing or extending the regulation wording.
    """

    alias: str
    id: str
    flier: str
    name: str
    summary: str
    start_cycle: str
    target_cycle: str
    max_episode_steps: int
    reward_threshold: float
    task_class: Optional[str] = None
    arguments: tuple = ()
    fixed: Mapping = field(default_factory=dict)
    gust_schedule: Optional[Mapping] = None
    decisions_per_wingbeat: Optional[int] = None
    scenarios: tuple = SCENARIOS
    target_shift: Optional[str] = None
    description: str = ""
    notes: Mapping = field(default_factory=dict)

    def __post_init__(self):
        D = self.decisions_per_wingbeat
        object.__setattr__(self, "decisions_per_wingbeat", FLIERS[self.flier].decisions_per_wingbeat if D is None
                           else D)
        object.__setattr__(self, "fixed", MappingProxyType(dict(self.fixed)))
        object.__setattr__(self, "notes", MappingProxyType(dict(self.notes)))
        if self.gust_schedule is not None:
            object.__setattr__(self, "gust_schedule", MappingProxyType(dict(self.gust_schedule)))
        unknown = set(self.scenarios) - set(SCENARIOS)
        if unknown:
            raise ValueError(f"{self.alias}: unknown scenarios {sorted(unknown)}; allowed: {SCENARIOS}")

    @property
    def flier_spec(self) -> FlierSpec:
        return FLIERS[self.flier]

    @property
    def runtime_class(self) -> str:
        return self.task_class or FLIERS[self.flier].task_class

    @property
    def is_transition(self) -> bool:
        """Episodes start on another cycle than the one they regulate to."""
        return self.start_cycle != self.target_cycle or self.target_shift is not None


# -- the fliers ----------------------------------------------------------------------------------
_HAWKMOTH = FlierSpec(
    name="hawkmoth",
    title="Hovering hawkmoth",
    task_class="flapenv.envs.tasks.hawkmoth:HawkmothTask",
    params_class="flapenv.models.hawkmoth:HawkmothParams",
    flier_class="flapenv.models.hawkmoth:HawkmothFlier",
    state_names=("z", "phi", "theta", "w", "phi_dot", "theta_dot"),
    state_labels=("z", "φ", "θ", "w", "φ̇", "θ̇"),
    state_meanings=("heave position", "flap-angle", "pitch", "heave-velocity", "flap-rate", "pitch-rate"),
    state_units=("m", "rad", "rad", "m/s", "rad/s", "rad/s"),
    action_names=("dU1", "dU2"),
    action_labels=("dU1 (cosine harmonic)", "dU2 (sine harmonic)"),
    action_ranges=("±{action_fraction:g} U† = ±{dU:.2g} N·m", "±{action_fraction:g} U†"),
    params_values=MappingProxyType({"U_dagger": "U_dagger"}),
    state_scale=(0.01, 0.1, 0.1, 0.1, 10.0, 2.0),
    # z [m], φ [rad], θ [rad], w [m/s], φ̇ [rad/s], θ̇ [rad/s]
    envelope=(0.05, 0.6, 0.6, 1.0, 80.0, 25.0),
    # body states weigh more than the driven wing states
    reward_weights=(1.0, 0.1, 1.0, 0.5, 0.1, 0.5),
    # relative ± ranges of body mass and pitch inertia; beyond ±50 % the hover cycle of the
    # nominal animal is no longer a meaningful reference
    randomizable=MappingProxyType({"mass": Randomizable("mass_scale", 0.5),
                                   "inertia": Randomizable("inertia_scale", 0.5)}),
    wind_components=(1,),  # forward motion is restrained: vertical gusts only
    decisions_per_wingbeat=4,
    arguments=(Argument("action_fraction", 0.05, "torque authority as a fraction of U†", lo=0.0, hi=1.0,
                        lo_open=True),
               # the averaging-vs-Floquet axis (docs/reproduction.md): the paper's 26.3 Hz times this
               # factor, the smoothing constant n held at its 1x value, the hover cycle re-solved and
               # cached for the factor; 0.35-30x: where the hover cycle is solved from the default guess
               # (near 0.3x that shooting does not converge, docs/reproduction.md)
               Argument("frequency_factor", 1.0, "flapping frequency as a multiple of the paper's 26.3 Hz "
                        "(n held; the hover cycle solved and cached for it, as for ``params``)", lo=0.35,
                        hi=30.0)),
    trim_adjusts="the hover solve sets the torque harmonics ``(U1, U2)`` (inputs, not parameters; "
                 "U2 = 0 by the pure-cosine gauge): every ``params`` field is flown as given. "
                 "``env.unwrapped.task.u_trim`` (= ``trim.inputs``) is what is flown at zero action, and "
                 "``env.unwrapped.task.flier.u_nominal`` reports it too (the paper's reference torque U† "
                 "stays ``params.U_dagger``)",
    render_scale=0.16,
    render_slow_motion=10.0,
    render_slow_motion_doc="a 38 ms wingbeat lasts 0.38 s on screen",
    description="""The three-DOF hovering hawkmoth of Hassan & Taha (J. Nonlinear Sci. 2019): body heave ``z``
and pitch ``θ`` plus the flapping wing (flap angle ``φ``) as a third body, wing inertia
included, flapping driven by the torque ``τ = U1 cos ωt + U2 sin ωt`` (f = 26.3 Hz). The env
integrates the **full time-periodic model** (``flapenv.models.hawkmoth``, fixed-step RK4 on
the trim cycle's own grid of {grid} steps per wingbeat) around its hover cycle, a periodic orbit
found by shooting and verified by Floquet analysis (one unstable oscillatory pair, |μ| ≈ 1.6
per wingbeat; shipped in ``flapenv/data/hawkmoth_trim.npz``).""",
    action_doc="""modulation of the torque harmonics about trim,
``U1 = U1* + a[0]·{action_fraction:g} U†``, ``U2 = U2* + a[1]·{action_fraction:g} U†`` (U† = {U_dagger:.4g} N·m, the paper's
reference torque), held over each control interval. Why ±5 % of U† by default: lift scales
with the square of the flapping-velocity amplitude, so ±5 % torque is about ±10 % lift
(±1 m/s² of vertical acceleration authority), a stroke-amplitude change of ±3°, well inside the
quasi-steady regime of the model and ten times what an LQR needs to hold the default
perturbations.""",
    observation_note="""These are what the animal senses: its body attitude and rates (antennae/halteres-like
mechanosensing), its wing angle and rate (proprioception), and its position relative to a
hover point (vision).""",
    randomize_doc="relative ± ranges of body mass and pitch inertia per episode",
    gust_doc="vertical gusts only: the model restrains forward motion",
    turbulence_doc="vertical component used",
)

_BIRD = FlierSpec(
    name="bird",
    title="Flapping bird in level flight",
    task_class="flapenv.envs.tasks.bird:BirdTask",
    params_class="flapenv.models.bird:BirdParams",
    flier_class="flapenv.models.bird:BirdFlier",
    state_names=("u", "w", "q", "theta"),
    state_labels=("u", "w", "q", "θ"),
    state_meanings=("forward body-axis velocity", "downward body-axis velocity", "pitch-rate", "pitch"),
    state_units=("m/s", "m/s", "rad/s", "rad"),
    action_names=("dA_sx", "dr_sh_z"),
    action_labels=("dA_sx: shoulder flapping amplitude", "dr_sh_z: shoulder (wing-root) fore–aft position"),
    action_ranges=("A_sx* ± {amplitude_range_deg:g}°", "{r_sh_z_cm:g} cm ± {root_range_cm:g} cm (ahead of the CG)"),
    params_values=MappingProxyType({"r_sh_z": "r_sh_z"}),
    state_scale=(0.5, 0.5, 0.5, 0.05),  # u, w [m/s], q [rad/s], θ [rad]
    envelope=(5.0, 5.0, 5.0, 0.5),
    reward_weights=(1.0, 1.0, 0.5, 1.0),
    randomizable=MappingProxyType({
        "mass": Randomizable("mass_scale", 0.5),
        "inertia": Randomizable("inertia_scale", 0.5),
        # shoulder position offset [m]: ±2 cm keeps the wing root inside the paper's SM study
        "root_offset": Randomizable("input:1", 0.02, "metres"),
    }),
    wind_components=(0, 1),
    decisions_per_wingbeat=2,
    arguments=(
        # ±3° stays inside the paper's 40°…46° amplitude family around level flight at 43.3°
        Argument("amplitude_range_deg", 3.0, "flapping-amplitude authority [deg]", lo=0.0, hi=10.0, lo_open=True),
        # ±1 cm (±5 % SM) stays inside the paper's stability-margin study
        Argument("root_range_m", 0.01, "shoulder-position authority [m]", lo=0.0, hi=0.03, lo_open=True),
    ),
    trim_adjusts="the level-flight solve sets the shoulder flapping amplitude ``A_sx`` (the "
                 "``params.gait.shoulder_z.amplitude`` field): the amplitude in ``params`` is replaced by the "
                 "solved one (a ``UserWarning`` says so when it differs from the value passed), and "
                 "``env.unwrapped.task.flier.params``/``u_nominal`` report the amplitude flown",
    render_scale=1.4,
    render_slow_motion=1.0,
    render_slow_motion_doc="real time: 4 Hz flapping reads well",
    description="""The longitudinal flapping bird of Ducci et al. (J. Nonlinear Sci. 2021), a northern bald ibis
(1.2 kg) with a morphing wing of 3 bones and 7 master feathers flapping at 4 Hz,
quasi-steady lifting-line aerodynamics with a straight wake and 4-state body dynamics
``(u, w, q, θ)``. The env integrates the **full time-periodic model**
(``flapenv.models.bird``, circulation solved directly, RK4 on the trim cycle's own grid of
{grid} steps per wingbeat) around its **level-flight** limit cycle (flapping amplitude
A_sx* ≈ 43.3°, zero mean climb rate), found by shooting with the amplitude free and verified
by Floquet analysis (one unstable real mode, μ ≈ 1.40 per wingbeat: doubling in about two
wingbeats; shipped in ``flapenv/data/bird_trim.npz``).""",
    action_doc="""held over each control interval. The two levers the bird paper identifies: the amplitude sets
the climb rate (its sweep 40°…46° spans descending to climbing flight), the shoulder position
sets the pitch stability margin (its SM sweep moves the shoulder 3.5…6.5 cm ahead of the CG).""",
    observation_note="""Airspeed, attitude and rates, as a bird senses them (vestibular system, vision, airflow on the
feathers).""",
    randomize_doc="relative ranges for mass and pitch inertia, metres for the shoulder position",
    gust_doc="vertical or horizontal 1 − cos gust",
    turbulence_doc="both components",
)

#: Flier name -> declaration.
FLIERS: Mapping[str, FlierSpec] = MappingProxyType({"hawkmoth": _HAWKMOTH, "bird": _BIRD})

# -- the tasks -----------------------------------------------------------------------------------
# Episodes are 40 wingbeats. Thresholds of the tasks beyond regulation: about the 5th percentile
# of the return of the Floquet-LQR designed for the task over 100 seeded episodes (tests/envs/test_tasks.py).
_NO_GUST = tuple(s for s in SCENARIOS if s != "gust")  # the gust-schedule tasks have their gusts

#: Climb transition target -> shipped cycle it regulates to.
CLIMB_TARGETS = MappingProxyType({"climb": "bird_climb", "descend": "bird_descend"})

_CLIMB_TEXT = """**Task: transition from level flight to a {verb}.** The reference is a cycle of the paper's
amplitude family (§4.2), solved by shooting at a fixed amplitude on the same grid and verified
by Floquet analysis like the level cycle: {targets}. An episode starts on the level cycle,
{start_text} from the target in the reward's weighted norm (mostly forward speed: the climb
cycle flies 0.65 m/s faster, the descent 0.70 m/s slower), and succeeds if it ends within the
success radius ({radius:g}) of the target. (The paper's 44° / 42° are only 0.42 / 0.83 from level:
the climb would start inside its own success radius; :data:`flapenv.trimming.AMPLITUDE_CYCLES`.)"""
_CLIMB_CYCLE = {"climb": "A_sx = 45.5°, climbing at +0.12 m/s (``flapenv/data/bird_climb_trim.npz``, μ = 1.396)",
                "descend": "A_sx = 41.0°, descending at −0.11 m/s (``flapenv/data/bird_descend_trim.npz``, μ = 1.413)"}
_CLIMB_START = {"climb": "1.35", "descend": "1.43"}
_CLIMB_OFFSET = {"climb": "−2.18°", "descend": "+2.32°"}
_CLIMB_OBS = {"climb": "(−1.3, +0.3, 0, −0.05)", "descend": "(+1.4, −0.3, 0, +0.05)"}


def _climb_notes(targets):
    one = len(targets) == 1
    t = targets[0]
    return {
        "description": _CLIMB_TEXT.format(
            verb="climb (or descent)" if not one else {"climb": "climb", "descend": "descent"}[t],
            targets=("; ".join(f'``target="{k}"``{" (default)" if i == 0 else ""} is {_CLIMB_CYCLE[k]}'
                               for i, k in enumerate(targets)) if not one else _CLIMB_CYCLE[t]),
            start_text=" (climb) / ".join(_CLIMB_START[k] for k in targets) + (" (descend)" if not one else ""),
            radius=0.5),
        "action": "A_sx,target ± {amplitude_range_deg:g}° (level flight at "
                  + " / ".join(_CLIMB_OFFSET[k] for k in targets) + ")",
        "observation": "at the start on the level cycle about " + _CLIMB_OBS[t] + f" for the {t}",
        "amplitude_range_deg": "must cover the level cycle's offset",
        "start": "**level-flight** cycle",
        "trim": "the *level* :class:`~flapenv.cycles.TrimCycle` solved for ``params``, to start on; the target "
                "cycle for other parameters is solved once and cached",
    }


_GUSTS_HAWKMOTH = """**Task: hover under a schedule of gusts.** Every episode brings {count} vertical 1 − cos
gusts (a :class:`~flapenv.envs.disturbances.GustSchedule`): each {amp_lo:g}–{amp_hi:g} m/s peak, up or down
with equal probability, over {duration_beats:g} wingbeats ({duration:g} s), its onset drawn in its own {spacing:g} s
window (so gusts never overlap), all over by {end:g} s of the {episode:.3g} s episode, which leaves
{settle:.0f} wingbeats to settle before success is judged. Onsets, speeds and signs come from the
episode's seed. 0.5 m/s is about half the hover induced velocity √(mg / 2ρπR²) ≈ 0.9 m/s."""
_GUSTS_BIRD = """**Task: level flight under a schedule of gusts.** Every episode brings {count} vertical 1 − cos
gusts (a :class:`~flapenv.envs.disturbances.GustSchedule`): each {amp_lo:g}–{amp_hi:g} m/s peak, up or down
with equal probability, over {duration_beats:g} wingbeats ({duration:g} s), its onset drawn in its own {spacing:g} s
window (gusts never overlap), all over by {end:g} s of the {episode:.3g} s episode, which leaves
{settle:.0f} wingbeats to settle before success is judged; drawn from the episode's seed. 2 m/s is
about 10 % of the 19 m/s airspeed (the evaluator's single gust)."""

_ALTITUDE_TEXT = """**Task: change of hover altitude.** The reference is the hover cycle raised by ``climb_m``
(default {climb_cm:g} cm, at most {climb_max_cm:g} cm; z is positive down, so ``z_ref(t) = z*(t) − climb_m``). The
equations never read ``z`` (it enters only through ``ż = w`` and the linear potential), so the
shifted states are a periodic orbit of the full model with the same Floquet multipliers. An
episode starts on the hover cycle itself, ``climb_m`` below the target ({climb_radii:g} success radii in
``z`` by default), and succeeds if it ends within the success radius of the target. Why {climb_cm:g} cm:
the action authority is ≈ ±1 m/s² of vertical acceleration (±10 % lift); at a third of it
(the rest for the unstable pitch pair) the move takes ≈ 13 of the 40 wingbeats at a peak heave
rate of 0.08 m/s. Why at most {climb_max_cm:g} cm: the start must stay well inside the
{z_envelope_cm:g} cm z envelope (the observation bound) with room for an overshoot."""

_TASK_LIST = (
    TaskSpec(alias="hawkmoth", id="flapenv/HawkmothHover-v0", flier="hawkmoth", name="HawkmothHover",
             summary="Hovering hawkmoth around its Floquet-verified hover cycle.",
             start_cycle="hawkmoth", target_cycle="hawkmoth", max_episode_steps=160,
             # return of a stabilising policy: Floquet-LQR and the default PPO run score ≈ 159/160
             reward_threshold=150.0),
    TaskSpec(alias="bird", id="flapenv/BirdFlight-v0", flier="bird", name="BirdFlight",
             summary="Flapping bird in level flight around its Floquet-verified limit cycle.",
             start_cycle="bird", target_cycle="bird", max_episode_steps=80,
             reward_threshold=75.0),  # Floquet-LQR and PPO score ≈ 79/80
    TaskSpec(alias="hawkmoth_altitude", id="flapenv/HawkmothAltitude-v0", flier="hawkmoth", name="HawkmothAltitude",
             summary="Hawkmoth changing its hover altitude: from the hover cycle to the hover cycle raised by "
                     "climb_m.",
             task_class="flapenv.envs.tasks.hawkmoth:HawkmothAltitudeTask",
             start_cycle="hawkmoth", target_cycle="hawkmoth", max_episode_steps=160, reward_threshold=135.0,
             # 2 cm: 2 success radii in z; at most 3 cm: the start stays inside the 5 cm z envelope
             arguments=(Argument("climb_m", 0.02, "altitude change [m], up positive", lo=-0.03, hi=0.03, unit="m"),),
             target_shift="climb_m", description=_ALTITUDE_TEXT,
             notes={"start": "**hover** cycle (``climb_m`` below the target)",
                    "observation": "the observation is the deviation from the target, so "
                                   "``obs[0] = climb_m/{z_scale:g}`` (= {climb_obs:g}) at the start on the hover cycle",
                    "reward": "the start costs ``exp(−½·{climb_obs:g}²) = {climb_reward:.2f}`` per step",
                    "trim": "the *hover* cycle solved for ``params``, shifted by the env"}),
    TaskSpec(alias="hawkmoth_gusts", id="flapenv/HawkmothGusts-v0", flier="hawkmoth", name="HawkmothGusts",
             summary="Hovering hawkmoth under a seeded schedule of gusts.",
             task_class="flapenv.envs.tasks.hawkmoth:HawkmothGustsTask",
             start_cycle="hawkmoth", target_cycle="hawkmoth", max_episode_steps=160, reward_threshold=145.0,
             # four 0.25–0.5 m/s gusts over 4 wingbeats, one per 0.3 s window (GustSchedule's defaults)
             gust_schedule={}, scenarios=_NO_GUST, description=_GUSTS_HAWKMOTH),
    TaskSpec(alias="bird_climb", id="flapenv/BirdClimb-v0", flier="bird", name="BirdClimb",
             summary="Flapping bird changing from level flight to a climbing (or descending) limit cycle.",
             task_class="flapenv.envs.tasks.bird:BirdClimbTask",
             start_cycle="bird", target_cycle="bird_climb", max_episode_steps=80, reward_threshold=73.0,
             arguments=(Argument("target", "climb", "the cycle to reach", choices=tuple(CLIMB_TARGETS)),),
             description=_climb_notes(("climb", "descend"))["description"],
             notes=_climb_notes(("climb", "descend"))),
    TaskSpec(alias="bird_gusts", id="flapenv/BirdGusts-v0", flier="bird", name="BirdGusts",
             summary="Flapping bird in level flight under a seeded schedule of gusts.",
             task_class="flapenv.envs.tasks.bird:BirdGustsTask",
             start_cycle="bird", target_cycle="bird", max_episode_steps=80, reward_threshold=64.0,
             # four 1–2 m/s gusts over 2 wingbeats each, one per 2 s window, over by 8 s of 10 s;
             # 2 m/s is the evaluator's single bird gust (about 10 % of the 19 m/s airspeed)
             gust_schedule={"count": 4, "amplitude_range": (1.0, 2.0), "duration": 0.5, "spacing": 2.0,
                            "first": 0.0},
             scenarios=_NO_GUST, description=_GUSTS_BIRD),
    TaskSpec(alias="bird_descend", id="flapenv/BirdDescend-v0", flier="bird", name="BirdDescend",
             summary="Flapping bird changing from level flight to a descending limit cycle.",
             task_class="flapenv.envs.tasks.bird:BirdClimbTask", fixed={"target": "descend"},
             # Floquet-LQR over 100 seeded episodes: mean 76.0, 5th percentile 73.7 (open loop: 3.0)
             start_cycle="bird", target_cycle="bird_descend", max_episode_steps=80, reward_threshold=72.0,
             description=_climb_notes(("descend",))["description"], notes=_climb_notes(("descend",))),
)

#: Alias -> declaration, in registration order.
TASKS: Mapping[str, TaskSpec] = MappingProxyType({t.alias: t for t in _TASK_LIST})
#: Every registered id, the two regulation tasks first.
ENV_IDS = tuple(t.id for t in _TASK_LIST)
_BY_ID = MappingProxyType({t.id: t for t in _TASK_LIST})


def task(name: str) -> TaskSpec:
    """The declaration of ``name`` (an alias such as ``"bird_climb"`` or a full id)."""
    spec = TASKS.get(name) if isinstance(name, str) else None
    if spec is None and isinstance(name, str):
        spec = _BY_ID.get(name)
    if spec is None:
        raise ValueError(f"task must be one of the aliases {tuple(TASKS)} or their ids, got {name!r}")
    return spec


def alias_of(env_id: str) -> str:
    """The alias of a registered id (``"flapenv/BirdClimb-v0"`` -> ``"bird_climb"``)."""
    spec = _BY_ID.get(env_id) if isinstance(env_id, str) else None
    if spec is None:
        raise ValueError(f"env_id must be one of {ENV_IDS}, got {env_id!r}")
    return spec.alias


def replace(spec: TaskSpec, **changes) -> TaskSpec:
    """A copy of a declaration with fields changed (a variant for experiments, not registered)."""
    return dataclasses.replace(spec, **changes)
