"""``flapenv/HawkmothHover-v0``: the three-DOF hovering hawkmoth around its Floquet-verified
hover cycle; ``flapenv/HawkmothAltitude-v0``: a change of hover altitude (the hover cycle shifted
in z); ``flapenv/HawkmothGusts-v0``: hover under a seeded schedule of gusts."""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from ..models import hawkmoth as hm
from ..trim import TrimCycle
from .base import COMMON_ARGS_DOC, INFO_DOC, FlierEnv, FlierVectorEnv, edit_manual, make_config
from .core import FlierTask, Randomizable, resolve_trim
from .disturbances import GustSchedule

__all__ = ["HawkmothTask", "HawkmothAltitudeTask", "HawkmothGustsTask", "HawkmothHoverEnv", "HawkmothHoverVectorEnv",
           "HawkmothAltitudeEnv", "HawkmothAltitudeVectorEnv", "HawkmothGustsEnv", "HawkmothGustsVectorEnv",
           "shifted_cycle", "GUSTS_DEFAULT", "CLIMB_DEFAULT_M", "CLIMB_MAX_M"]


class HawkmothTask(FlierTask):
    """Hover of the three-DOF hawkmoth (``flapenv.models.hawkmoth``) with torque-harmonic control.

    Inputs: the flap torque ``τ = U1 cos ωt + U2 sin ωt``; actions modulate ``U1`` and ``U2``
    about the trim values by ``±action_fraction · U†``. Why ±5 % of U† by default: lift scales
    with the square of the flapping-velocity amplitude, so ±5 % torque is about ±10 % lift
    (±1 m/s² of vertical acceleration authority), a stroke-amplitude change of ±3° — well inside
    the quasi-steady regime the model was derived for, and ten times what an LQR needs to hold
    the default perturbations (its mean |a| is ≈ 0.1 at this scale); a larger range only makes
    exploration noise a larger disturbance.
    """

    name = "HawkmothHover"
    state_names = hm.STATE_NAMES
    action_names = ("dU1", "dU2")
    # relative ± ranges of body mass and pitch inertia; beyond ±50 % the hover cycle of the
    # nominal animal is no longer a meaningful reference
    randomizable = {"mass": Randomizable("mass_scale", 0.5), "inertia": Randomizable("inertia_scale", 0.5)}
    wind_components = (1,)  # forward motion is restrained: vertical gusts only

    # deviation scales (obs normalisation, reward) and the termination envelope, per state:
    # z [m], φ [rad], θ [rad], w [m/s], φ̇ [rad/s], θ̇ [rad/s]
    state_scale = np.array([0.01, 0.1, 0.1, 0.1, 10.0, 2.0])
    envelope = np.array([0.05, 0.6, 0.6, 1.0, 80.0, 25.0])
    reward_weights = np.array([1.0, 0.1, 1.0, 0.5, 0.1, 0.5])

    def __init__(self, params: Optional[hm.HawkmothParams] = None, trim: Optional[TrimCycle] = None,
                 action_fraction: float = 0.05):
        if params is not None and not isinstance(params, hm.HawkmothParams):
            raise TypeError(f"params must be a HawkmothParams or None, got {type(params).__name__}")
        self.flier = hm.HawkmothFlier(params)
        self.trim = resolve_trim("hawkmoth", self.flier.params, trim)
        if isinstance(action_fraction, bool) or not isinstance(action_fraction, (int, float, np.integer, np.floating)):
            raise TypeError(f"action_fraction must be a number in (0, 1], got {type(action_fraction).__name__}")
        af = float(action_fraction)
        if not (np.isfinite(af) and 0 < af <= 1):
            raise ValueError(f"action_fraction must be in (0, 1], got {action_fraction}")
        Ud = self.flier.params.U_dagger
        self.u_trim = np.array([self.trim.inputs["U1"], self.trim.inputs["U2"]], dtype=float)
        self.action_scale = np.array([af * Ud, af * Ud])

    def view_centre(self, t, x_ref):
        return np.array([0.0, -x_ref[0]])

    def side_view(self, t, x, u):
        p = self.flier.params
        z, phi, th = x[0], x[1], x[2]
        c, s = np.cos(th), np.sin(th)

        def to_view(xb, zb):  # body (x fwd, z down) -> view (x fwd, z up), body at (0, -z)
            return np.stack([c * xb + s * zb, -(-s * xb + c * zb) - z], -1)

        L = 0.045  # body length [m] (Manduca sexta, for the drawing only)
        ang = np.linspace(0, 2 * np.pi, 25)
        body = to_view(0.5 * L * np.cos(ang) - 0.005, 0.006 * np.sin(ang))
        # wing: span projected on the stroke plane (body x-y plane), chord at the centre of pressure
        sigma = 1.0 if x[4] >= 0 else -1.0
        eta = p.alpha_m if sigma > 0 else np.pi - p.alpha_m
        r_cp = p.R * 0.72
        tip = to_view(np.array([0.0, p.R * np.sin(phi)]), np.zeros(2))
        cx = r_cp * np.sin(phi)
        chord = to_view(cx + 0.5 * p.c_bar * np.cos(eta) * np.array([1, -1]), -0.5 * p.c_bar * np.sin(eta) * np.array([1, -1]))
        return [(body, "body"), (tip, "wing"), (chord, "wing")]


#: Default and largest altitude change of ``flapenv/HawkmothAltitude-v0`` [m]. Why 2 cm: the
#: action authority (±5 % of U† torque ≈ ±10 % lift) is ≈ ±1 m/s² of vertical acceleration; a
#: rest-to-rest move of Δz at a third of it (the rest left for the unstable pitch pair) takes
#: 2 √(3 Δz / 1 m/s²) = 0.49 s = 13 of the episode's 40 wingbeats at a peak heave rate
#: √(Δz · 1/3 m/s²) = 0.08 m/s (8 % of the heave-rate envelope); 2 cm is also 2 success radii in
#: z (scale 1 cm). Why at most 3 cm: the episode starts Δz from the target plus the default
#: perturbation (≤ 0.5 cm in z), and the start must stay well inside the 5 cm z envelope (the
#: observation bound) with room for an overshoot.
CLIMB_DEFAULT_M = 0.02
CLIMB_MAX_M = 0.03


def shifted_cycle(trim: TrimCycle, dz: float) -> TrimCycle:
    """The hover cycle moved by ``dz`` [m] in z (positive down). The hawkmoth's equations never
    read z (it enters only through ż = w and the linear potential −m g z, whose gradient is
    constant; the compiled kernels' atoms are sin/cos φ, θ and the velocities), so the shifted
    states are a periodic orbit with the same state-transition matrices and multipliers
    (tested by integrating the full model, ``tests/test_tasks.py``)."""
    x = np.array(trim.x, dtype=float)
    x[:, 0] += float(dz)
    meta = dict(trim.meta, z_shift_m=float(dz), source_of_shift="flapenv.envs.hawkmoth.shifted_cycle")
    return dataclasses.replace(trim, x=x, meta=meta)


class HawkmothAltitudeTask(HawkmothTask):
    """Change of hover altitude: the reference is the hover cycle raised by ``climb_m`` (z is
    positive down: ``z_target = z* − climb_m``), episodes start on the hover cycle itself."""

    name = "HawkmothAltitude"

    def __init__(self, params: Optional[hm.HawkmothParams] = None, trim: Optional[TrimCycle] = None,
                 action_fraction: float = 0.05, climb_m: float = CLIMB_DEFAULT_M):
        if isinstance(climb_m, bool) or not isinstance(climb_m, (int, float, np.integer, np.floating)):
            raise TypeError(f"climb_m must be a number in [-{CLIMB_MAX_M}, {CLIMB_MAX_M}] m, got {type(climb_m).__name__}")
        c = float(climb_m)
        if not (math.isfinite(c) and abs(c) <= CLIMB_MAX_M):
            raise ValueError(f"climb_m must be in [-{CLIMB_MAX_M}, {CLIMB_MAX_M}] m (within the lift authority and "
                             f"the 5 cm z envelope), got {climb_m!r}")
        super().__init__(params, trim, action_fraction)
        self.climb_m = c
        self.start_trim = self.trim
        self.trim = shifted_cycle(self.trim, -c)


class HawkmothGustsTask(HawkmothTask):
    """Hover under a schedule of gusts (the hover task; the gusts are the env's configuration)."""

    name = "HawkmothGusts"


#: The gust schedule of ``flapenv/HawkmothGusts-v0``: four vertical 1 − cos gusts of 0.25–0.5 m/s
#: (up or down) over 4 wingbeats each, one per 0.3 s window, all over by 1.2 s of the 1.52 s
#: episode (:class:`~flapenv.envs.disturbances.GustSchedule`'s defaults; 0.5 m/s is the
#: evaluator's single gust, about half the hover induced velocity).
GUSTS_DEFAULT = GustSchedule()


_COMMON_DOC = """
    ## Description
    The three-DOF hovering hawkmoth of Hassan & Taha (J. Nonlinear Sci. 2019): body heave ``z``
    and pitch ``θ`` plus the flapping wing (flap angle ``φ``) as a third body, wing inertia
    included, flapping driven by the torque ``τ = U1 cos ωt + U2 sin ωt`` (f = 26.3 Hz). The env
    integrates the **full time-periodic model** (``flapenv.models.hawkmoth``, fixed-step RK4 on
    the trim cycle's own grid of 120 steps per wingbeat) around its hover cycle, a periodic orbit
    found by shooting and verified by Floquet analysis (one unstable oscillatory pair, |μ| ≈ 1.6
    per wingbeat; shipped in ``flapenv/data/hawkmoth_trim.npz``).

    ## Action space
    ``Box(-1, 1, (2,), float32)``: modulation of the torque harmonics about trim,
    ``U1 = U1* + a[0]·0.05 U†``, ``U2 = U2* + a[1]·0.05 U†`` (U† = 4.353e-3 N·m, the paper's
    reference torque), held over each control interval.

    | index | action | physical range |
    |---|---|---|
    | 0 | dU1 (cosine harmonic) | ±0.05 U† = ±2.2e-4 N·m |
    | 1 | dU2 (sine harmonic) | ±0.05 U† |

    ## Observation space
    ``Box(float32, (10,))``, finite bounds:

    | index | observation | unit / scaling | bound |
    |---|---|---|---|
    | 0 | (z − z*)/0.01 | heave position deviation / 1 cm | ±5 |
    | 1 | (φ − φ*)/0.1 | flap-angle deviation / 0.1 rad | ±6 |
    | 2 | (θ − θ*)/0.1 | pitch deviation / 0.1 rad | ±6 |
    | 3 | (w − w*)/0.1 | heave-velocity deviation / 0.1 m/s | ±10 |
    | 4 | (φ̇ − φ̇*)/10 | flap-rate deviation / 10 rad/s | ±8 |
    | 5 | (θ̇ − θ̇*)/2 | pitch-rate deviation / 2 rad/s | ±12.5 |
    | 6, 7 | cos, sin of the wingbeat phase | — | ±1 |
    | 8, 9 | previous action | — | ±1 |

    ``*`` = the trim cycle at the current phase. These are what the animal senses: its body
    attitude and rates (antennae/halteres-like mechanosensing), its wing angle and rate
    (proprioception), and its position relative to a hover point (vision).

    ## Rewards
    ``r = exp(−½ Σ wᵢ (δxᵢ/sᵢ)²) − 0.05·mean(a²)`` with scales ``s`` as in the observation
    table and weights ``w = (1, 0.1, 1, 0.5, 0.1, 0.5)`` (body states weigh more than the driven
    wing states); 0 on the terminating step. The maximum is 1 per step on the trim cycle.

    ## Starting state
    On the trim cycle at a random control-decision phase, plus a perturbation of normalised size
    ``perturbation`` (default 0.5, i.e. ‖δx/s‖ = 0.5) in a random direction, or along the
    unstable/stable Floquet eigenvectors transported to that phase
    (``perturbation_direction="unstable"``). Both can be overridden per reset via ``options``
    (``perturbation``, ``perturbation_direction``, ``phase``, ``randomize``).

    ## Episode end
    *Terminated* when any deviation leaves the envelope ``|δx| > (0.05 m, 0.6 rad, 0.6 rad,
    1 m/s, 80 rad/s, 25 rad/s)`` or the integration becomes non-finite (the observation is then
    the last finite one). *Truncated* after ``max_episode_steps`` (registered: 160 decisions = 40 wingbeats at the default 4 per wingbeat; pass
    ``max_episode_steps`` to ``gym.make`` to change it).

{info}
    ## Arguments
    ``decisions_per_wingbeat=4`` (must divide 120), ``perturbation=0.5``,
    ``perturbation_direction="random"`` (or ``"unstable"``, ``"stable"``, an array),
    ``gust=None`` (``True``, a dict or a :class:`~flapenv.envs.disturbances.DiscreteGust`;
    vertical gusts only — the model restrains forward motion), ``gust_schedule={gust_schedule}``
    (several gusts per episode: a dict or a :class:`~flapenv.envs.disturbances.GustSchedule`),
    ``turbulence=None`` (vertical
    component used), ``randomize={}`` (``{"mass": 0.1, "inertia": 0.1}``: relative ± ranges of
    body mass and pitch inertia per episode, each in [0, 0.5]), ``action_fraction=0.05``,
    ``params`` (:class:`~flapenv.models.hawkmoth.HawkmothParams`), ``trim`` (a
    :class:`~flapenv.trim.TrimCycle` solved for ``params``), {common_args}

    ## Version history
    * v0: initial version.
""".replace("{info}\n", INFO_DOC.lstrip("\n")).replace(
    "{common_args}", COMMON_ARGS_DOC.format(slow='×10: a 38 ms wingbeat lasts 0.38 s on screen'))


def _config(task, decisions_per_wingbeat, perturbation, perturbation_direction, gust, turbulence, randomize,
            realism=None, gust_schedule=None):
    cfg = make_config(task, decisions_per_wingbeat=decisions_per_wingbeat,
                      perturbation=perturbation, perturbation_direction=perturbation_direction,
                      gust=gust, turbulence=turbulence, randomize=randomize, realism=realism,
                      gust_schedule=gust_schedule)
    return task, cfg


def _task_and_config(params, trim, action_fraction, decisions_per_wingbeat, perturbation,
                     perturbation_direction, gust, turbulence, randomize, realism=None, gust_schedule=None,
                     task_cls=None, **task_kw):
    task = (task_cls or HawkmothTask)(params, trim, action_fraction, **task_kw)
    return _config(task, decisions_per_wingbeat, perturbation, perturbation_direction, gust, turbulence, randomize,
                   realism, gust_schedule)


_HOVER_DOC = _COMMON_DOC.replace("{gust_schedule}", "None")

_ALTITUDE_DOC = edit_manual(
    _COMMON_DOC.replace("{gust_schedule}", "None"),
    ("""    per wingbeat; shipped in ``flapenv/data/hawkmoth_trim.npz``).
""", """    per wingbeat; shipped in ``flapenv/data/hawkmoth_trim.npz``).

    **Task: change of hover altitude.** The reference is the hover cycle raised by ``climb_m``
    (default 2 cm, at most 3 cm; z is positive down, so ``z_ref(t) = z*(t) − climb_m``). The
    equations never read ``z`` (it enters only through ``ż = w`` and the linear potential), so the
    shifted states are a periodic orbit of the full model with the same Floquet multipliers. An
    episode starts on the hover cycle itself, ``climb_m`` below the target (2 success radii in
    ``z`` by default), and succeeds if it ends within the success radius of the target. Why 2 cm:
    the action authority is ≈ ±1 m/s² of vertical acceleration (±10 % lift); at a third of it
    (the rest for the unstable pitch pair) the move takes ≈ 13 of the 40 wingbeats at a peak heave
    rate of 0.08 m/s (:data:`CLIMB_DEFAULT_M`).
"""),
    ("""    ``*`` = the trim cycle at the current phase. These are what""",
     """    ``*`` = the **target** cycle (hover raised by ``climb_m``) at the current phase: the
    observation is the deviation from the target, so ``obs[0] = climb_m/0.01`` (= 2) at the start
    on the hover cycle. These are what"""),
    ("""    wing states); 0 on the terminating step. The maximum is 1 per step on the trim cycle.""",
     """    wing states), about the target cycle; 0 on the terminating step. The maximum is 1 per step
    on the target cycle; the start costs ``exp(−½·2²) = 0.14`` per step."""),
    ("""    On the trim cycle at a random control-decision phase, plus a perturbation""",
     """    On the **hover** cycle (``climb_m`` below the target) at a random control-decision phase,
    plus a perturbation"""),
    ("""    unstable/stable Floquet eigenvectors transported to that phase""",
     """    unstable/stable Floquet eigenvectors (of the hover cycle) transported to that phase"""),
    ("""    *Terminated* when any deviation leaves the envelope""",
     """    *Terminated* when any deviation from the target leaves the envelope"""),
    ("""    ``decisions_per_wingbeat=4`` (must divide 120),""",
     """    ``climb_m=0.02`` (altitude change [m], up positive, in [−0.03, 0.03]),
    ``decisions_per_wingbeat=4`` (must divide 120),"""),
    ("""    :class:`~flapenv.trim.TrimCycle` solved for ``params``), {common_args}""".replace(
        "{common_args}", COMMON_ARGS_DOC.format(slow='×10: a 38 ms wingbeat lasts 0.38 s on screen')),
     """    :class:`~flapenv.trim.TrimCycle`: the *hover* cycle solved for ``params``, shifted by the
    env), """ + COMMON_ARGS_DOC.format(slow='×10: a 38 ms wingbeat lasts 0.38 s on screen')),
)

_GUSTS_DOC = edit_manual(
    _COMMON_DOC.replace("{gust_schedule}", "GUSTS_DEFAULT"),
    ("""    per wingbeat; shipped in ``flapenv/data/hawkmoth_trim.npz``).
""", """    per wingbeat; shipped in ``flapenv/data/hawkmoth_trim.npz``).

    **Task: hover under a schedule of gusts.** Every episode brings four vertical 1 − cos gusts
    (:data:`GUSTS_DEFAULT`, a :class:`~flapenv.envs.disturbances.GustSchedule`): each 0.25–0.5
    m/s peak, up or down with equal probability, over 4 wingbeats (0.152 s), its onset drawn in
    its own 0.3 s window (so gusts never overlap), all over by 1.2 s of the 1.52 s episode, which
    leaves 8 wingbeats to settle before success is judged. Onsets, speeds and signs come from the
    episode's seed. 0.5 m/s is about half the hover induced velocity √(mg / 2ρπR²) ≈ 0.9 m/s.
"""),
)


class HawkmothHoverEnv(FlierEnv):
    __doc__ = "Hovering hawkmoth around its Floquet-verified hover cycle.\n" + _HOVER_DOC
    render_scale = 0.16
    render_slow_motion = 10.0  # a 38 ms wingbeat takes 0.38 s on screen

    def __init__(self, render_mode=None, *, decisions_per_wingbeat=4, perturbation=0.5,
                 perturbation_direction="random", gust=None, turbulence=None, randomize=None,
                 action_fraction=0.05, params=None, trim=None, realism=None, gust_schedule=None,
                 render_width=600, render_height=400, render_frames_per_decision=1, render_slow_motion=None):
        task, cfg = _task_and_config(params, trim, action_fraction, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule)
        super().__init__(task, cfg, render_mode, render_width=render_width, render_height=render_height,
                         render_frames_per_decision=render_frames_per_decision,
                         render_slow_motion=render_slow_motion)


class HawkmothHoverVectorEnv(FlierVectorEnv):
    __doc__ = "Native vector version of :class:`HawkmothHoverEnv` (same arguments plus ``num_envs``).\n" + FlierVectorEnv.__doc__

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, *, decisions_per_wingbeat=4,
                 perturbation=0.5, perturbation_direction="random", gust=None, turbulence=None,
                 randomize=None, action_fraction=0.05, params=None, trim=None, realism=None, gust_schedule=None):
        task, cfg = _task_and_config(params, trim, action_fraction, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule)
        super().__init__(task, cfg, num_envs, max_episode_steps, render_mode)


class HawkmothAltitudeEnv(FlierEnv):
    __doc__ = "Hawkmoth changing its hover altitude: from the hover cycle to the hover cycle raised by climb_m.\n" \
        + _ALTITUDE_DOC
    render_scale = 0.16
    render_slow_motion = 10.0

    def __init__(self, render_mode=None, *, climb_m=CLIMB_DEFAULT_M, decisions_per_wingbeat=4, perturbation=0.5,
                 perturbation_direction="random", gust=None, turbulence=None, randomize=None,
                 action_fraction=0.05, params=None, trim=None, realism=None, gust_schedule=None,
                 render_width=600, render_height=400, render_frames_per_decision=1, render_slow_motion=None):
        task, cfg = _task_and_config(params, trim, action_fraction, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule, task_cls=HawkmothAltitudeTask, climb_m=climb_m)
        super().__init__(task, cfg, render_mode, render_width=render_width, render_height=render_height,
                         render_frames_per_decision=render_frames_per_decision,
                         render_slow_motion=render_slow_motion)


class HawkmothAltitudeVectorEnv(FlierVectorEnv):
    __doc__ = "Native vector version of :class:`HawkmothAltitudeEnv` (same arguments plus ``num_envs``).\n" \
        + FlierVectorEnv.__doc__

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, *, climb_m=CLIMB_DEFAULT_M,
                 decisions_per_wingbeat=4, perturbation=0.5, perturbation_direction="random", gust=None,
                 turbulence=None, randomize=None, action_fraction=0.05, params=None, trim=None, realism=None,
                 gust_schedule=None):
        task, cfg = _task_and_config(params, trim, action_fraction, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule, task_cls=HawkmothAltitudeTask, climb_m=climb_m)
        super().__init__(task, cfg, num_envs, max_episode_steps, render_mode)


class HawkmothGustsEnv(FlierEnv):
    __doc__ = "Hovering hawkmoth under a seeded schedule of gusts.\n" + _GUSTS_DOC
    render_scale = 0.16
    render_slow_motion = 10.0

    def __init__(self, render_mode=None, *, gust_schedule=GUSTS_DEFAULT, decisions_per_wingbeat=4, perturbation=0.5,
                 perturbation_direction="random", gust=None, turbulence=None, randomize=None,
                 action_fraction=0.05, params=None, trim=None, realism=None,
                 render_width=600, render_height=400, render_frames_per_decision=1, render_slow_motion=None):
        task, cfg = _task_and_config(params, trim, action_fraction, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule, task_cls=HawkmothGustsTask)
        super().__init__(task, cfg, render_mode, render_width=render_width, render_height=render_height,
                         render_frames_per_decision=render_frames_per_decision,
                         render_slow_motion=render_slow_motion)


class HawkmothGustsVectorEnv(FlierVectorEnv):
    __doc__ = "Native vector version of :class:`HawkmothGustsEnv` (same arguments plus ``num_envs``).\n" \
        + FlierVectorEnv.__doc__

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, *, gust_schedule=GUSTS_DEFAULT,
                 decisions_per_wingbeat=4, perturbation=0.5, perturbation_direction="random", gust=None,
                 turbulence=None, randomize=None, action_fraction=0.05, params=None, trim=None, realism=None):
        task, cfg = _task_and_config(params, trim, action_fraction, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule, task_cls=HawkmothGustsTask)
        super().__init__(task, cfg, num_envs, max_episode_steps, render_mode)
