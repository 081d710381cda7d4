"""``flapenv/BirdFlight-v0``: the longitudinal flapping bird around its Floquet-verified
level-flight limit cycle; ``flapenv/BirdClimb-v0``: the transition from level flight to a
climbing (or descending) cycle of the amplitude family; ``flapenv/BirdGusts-v0``: level flight
under a seeded schedule of gusts."""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..models.bird import BirdFlier, BirdParams
from ..trim import TrimCycle
from .base import COMMON_ARGS_DOC, INFO_DOC, FlierEnv, FlierVectorEnv, edit_manual, make_config
from .core import FlierTask, Randomizable, resolve_trim
from .disturbances import GustSchedule

__all__ = ["BirdTask", "BirdClimbTask", "BirdGustsTask", "BirdFlightEnv", "BirdFlightVectorEnv", "BirdClimbEnv",
           "BirdClimbVectorEnv", "BirdGustsEnv", "BirdGustsVectorEnv", "CLIMB_TARGETS", "GUSTS_DEFAULT"]


class BirdTask(FlierTask):
    """Level flight of the northern bald ibis model (``flapenv.models.bird``).

    Inputs: the shoulder flapping amplitude ``A_sx`` [rad in the model, degrees in the docs] and
    the shoulder's fore–aft position relative to the centre of mass ``r_sh_z`` [m] (negative =
    ahead of the CG) — the two levers the bird paper identifies: the amplitude sets the climb
    rate (its sweep 40°…46° spans descending to climbing flight), the shoulder position sets the
    pitch stability margin (its SM sweep moves the shoulder 3.5…6.5 cm ahead of the CG). Action
    ranges ±3° (inside the paper's 40°…46° family around level flight at 43.3°) and ±1 cm (±5 %
    SM, inside the paper's SM study).
    """

    name = "BirdFlight"
    state_names = ("u", "w", "q", "theta")
    action_names = ("dA_sx", "dr_sh_z")
    randomizable = {
        "mass": Randomizable("mass_scale", 0.5),
        "inertia": Randomizable("inertia_scale", 0.5),
        # shoulder position offset [m]: ±2 cm keeps the wing root inside the paper's SM study
        "root_offset": Randomizable("input:1", 0.02, "metres"),
    }
    wind_components = (0, 1)

    # u, w [m/s], q [rad/s], θ [rad]
    state_scale = np.array([0.5, 0.5, 0.5, 0.05])
    envelope = np.array([5.0, 5.0, 5.0, 0.5])
    reward_weights = np.array([1.0, 1.0, 0.5, 1.0])

    cycle = "bird"  # the reference cycle's name (flapenv.trim.SHIPPED)

    def __init__(self, params: Optional[BirdParams] = None, trim: Optional[TrimCycle] = None,
                 amplitude_range_deg: float = 3.0, root_range_m: float = 0.01):
        if params is not None and not isinstance(params, BirdParams):
            raise TypeError(f"params must be a BirdParams or None, got {type(params).__name__}")
        for name, v, hi in (("amplitude_range_deg", amplitude_range_deg, 10.0), ("root_range_m", root_range_m, 0.03)):
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise TypeError(f"{name} must be a number in (0, {hi}], got {type(v).__name__}")
            if not (np.isfinite(v) and 0 < v <= hi):
                raise ValueError(f"{name} must be in (0, {hi}], got {v}")
        self.flier = BirdFlier(params)
        self.trim = resolve_trim(self.cycle, self.flier.params, trim)
        self.flier.set_grid(self.trim.t[0], self.trim.n_nodes)  # shape tables keyed by grid index
        self.u_trim = np.array([self.trim.inputs["A_sx"], self.trim.inputs["r_sh_z"]], dtype=float)
        self.action_scale = np.array([np.radians(float(amplitude_range_deg)), float(root_range_m)])
        self._geo_models = {}

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_geo_models"] = {}
        return d

    def view_centre(self, t, x_ref):
        return np.zeros(2)

    def side_view(self, t, x, u):
        from ..models.bird import get_model

        A = round(float(np.degrees(u[0])), 3)
        mdl = self._geo_models.get(A)
        if mdl is None:
            mdl = self._geo_models[A] = get_model(self.flier.params.with_amplitude(A))
        geo = mdl.geometry(float(t))
        th = x[3]
        c, s = np.cos(th), np.sin(th)
        rz = float(u[1])

        def to_view(p):  # wing frame W (x span, y up, z back), shoulder origin -> (x fwd, z up)
            fwd, up = -(p[:, 2] + rz), p[:, 1]
            return np.stack([c * fwd - s * up, s * fwd + c * up], -1)

        ang = np.linspace(0, 2 * np.pi, 25)
        body = np.stack([0.22 * np.cos(ang) + 0.02, 0.05 * np.sin(ang)], -1)
        body = np.stack([c * body[:, 0] - s * body[:, 1], s * body[:, 0] + c * body[:, 1]], -1)
        head = np.array([[0.24, 0.0], [0.34, 0.02], [0.46, -0.06]])  # neck and the ibis' long bill
        head = np.stack([c * head[:, 0] - s * head[:, 1], s * head[:, 0] + c * head[:, 1]], -1)
        return [(body, "body"), (head, "body_open"), (to_view(geo.leading_edge), "wing"), (to_view(geo.trailing_edge), "feather")]


#: ``target`` of ``flapenv/BirdClimb-v0`` -> the shipped cycle it regulates to
#: (:data:`flapenv.analyses.trim.AMPLITUDE_CYCLES`: A_sx = 45.5° climbs at +0.12 m/s, 41.0°
#: descends at −0.11 m/s; why these amplitudes is written there).
CLIMB_TARGETS = {"climb": "bird_climb", "descend": "bird_descend"}


class BirdClimbTask(BirdTask):
    """Transition from level flight to a climbing or descending cycle of the amplitude family.

    The reference is the target cycle (``target``: :data:`CLIMB_TARGETS`) and the action is
    centred on *its* inputs (zero action = the target amplitude); episodes start on the level
    cycle, whose amplitude must lie inside the action range — checked: the offset
    (+2.18° / −2.32°) must not exceed ``amplitude_range_deg`` (±3° by default: 73 % / 77 % of it).
    """

    name = "BirdClimb"

    def __init__(self, params: Optional[BirdParams] = None, trim: Optional[TrimCycle] = None,
                 amplitude_range_deg: float = 3.0, root_range_m: float = 0.01, target: str = "climb"):
        if not isinstance(target, str) or target not in CLIMB_TARGETS:
            raise ValueError(f"target must be one of {tuple(CLIMB_TARGETS)}, got {target!r}")
        self.cycle = CLIMB_TARGETS[target]
        self.target = target
        # trim: the level cycle to start on (as for BirdFlight); the target is shipped or solved
        super().__init__(params, None, amplitude_range_deg, root_range_m)
        self.start_trim = resolve_trim("bird", self.flier.params, trim)
        offset = float(np.degrees(self.start_trim.inputs["A_sx"] - self.trim.inputs["A_sx"]))
        if abs(offset) > float(amplitude_range_deg):
            raise ValueError(f"amplitude_range_deg must cover the level cycle's amplitude offset from the {target} "
                             f"cycle ({offset:+.2f} deg), got {amplitude_range_deg}")
        self.amplitude_offset_deg = offset


class BirdGustsTask(BirdTask):
    """Level flight under a schedule of gusts (the gusts are the env's configuration)."""

    name = "BirdGusts"


#: The gust schedule of ``flapenv/BirdGusts-v0``: four vertical 1 − cos gusts of 1–2 m/s (up or
#: down) over 2 wingbeats (0.5 s) each, one per 2 s window, all over by 8 s of the 10 s episode
#: (8 wingbeats to settle). 2 m/s is the evaluator's single bird gust (about 10 % of the 19 m/s
#: airspeed).
GUSTS_DEFAULT = GustSchedule(count=4, amplitude_range=(1.0, 2.0), duration=0.5, spacing=2.0, first=0.0)


_COMMON_DOC = """
    ## Description
    The longitudinal flapping bird of Ducci et al. (J. Nonlinear Sci. 2021), a northern bald ibis
    (1.2 kg) with a morphing wing of 3 bones and 7 master feathers flapping at 4 Hz,
    quasi-steady lifting-line aerodynamics with a straight wake and 4-state body dynamics
    ``(u, w, q, θ)``. The env integrates the **full time-periodic model**
    (``flapenv.models.bird``, circulation solved directly, RK4 on the trim cycle's own grid of
    160 steps per wingbeat) around its **level-flight** limit cycle (flapping amplitude
    A_sx* ≈ 43.3°, zero mean climb rate), found by shooting with the amplitude free and verified
    by Floquet analysis (one unstable real mode, μ ≈ 1.40 per wingbeat: doubling in about two
    wingbeats; shipped in ``flapenv/data/bird_trim.npz``).

    ## Action space
    ``Box(-1, 1, (2,), float32)``, held over each control interval:

    | index | action | physical range |
    |---|---|---|
    | 0 | dA_sx: shoulder flapping amplitude | A_sx* ± 3° |
    | 1 | dr_sh_z: shoulder (wing-root) fore–aft position | −5 cm ± 1 cm (ahead of the CG) |

    ## Observation space
    ``Box(float32, (8,))``, finite bounds:

    | index | observation | unit / scaling | bound |
    |---|---|---|---|
    | 0 | (u − u*)/0.5 | forward body-axis velocity deviation / 0.5 m/s | ±10 |
    | 1 | (w − w*)/0.5 | downward body-axis velocity deviation / 0.5 m/s | ±10 |
    | 2 | (q − q*)/0.5 | pitch-rate deviation / 0.5 rad/s | ±10 |
    | 3 | (θ − θ*)/0.05 | pitch deviation / 0.05 rad | ±10 |
    | 4, 5 | cos, sin of the wingbeat phase | — | ±1 |
    | 6, 7 | previous action | — | ±1 |

    ``*`` = the trim cycle at the current phase: airspeed, attitude and rates, as a bird senses
    them (vestibular system, vision, airflow on the feathers).

    ## Rewards
    ``r = exp(−½ Σ wᵢ (δxᵢ/sᵢ)²) − 0.05·mean(a²)`` with the scales of the observation table and
    weights ``(1, 1, 0.5, 1)``; 0 on the terminating step.

    ## Starting state
    On the trim cycle at a random control-decision phase plus a perturbation of normalised size
    ``perturbation`` (default 0.5) in a random direction or along the unstable/stable Floquet
    eigenvectors transported to that phase; overridable per reset via ``options``.

    ## Episode end
    *Terminated* when ``|δx| > (5 m/s, 5 m/s, 5 rad/s, 0.5 rad)`` or the integration becomes
    non-finite. *Truncated* after ``max_episode_steps`` (registered: 80 decisions = 40 wingbeats = 10 s at
    the default 2 decisions per wingbeat; pass ``max_episode_steps`` to ``gym.make`` to change it).

{info}
    ## Arguments
    ``decisions_per_wingbeat=2`` (must divide 160), ``perturbation=0.5``,
    ``perturbation_direction="random"``, ``gust=None`` (vertical or horizontal 1 − cos gust),
    ``gust_schedule={gust_schedule}`` (several gusts per episode: a dict or a
    :class:`~flapenv.envs.disturbances.GustSchedule`), ``turbulence=None`` (both components), ``randomize={}`` (``{"mass": 0.1, "inertia": 0.1,
    "root_offset": 0.005}``: relative ranges in [0, 0.5] for mass and pitch inertia, metres in
    [0, 0.02] for the shoulder position), ``amplitude_range_deg=3``, ``root_range_m=0.01``,
    ``params`` (:class:`~flapenv.models.bird.BirdParams`), ``trim`` (a
    :class:`~flapenv.trim.TrimCycle` solved for ``params``), {common_args}

    ## Version history
    * v0: initial version.
""".replace("{info}\n", INFO_DOC.lstrip("\n")).replace(
    "{common_args}", COMMON_ARGS_DOC.format(slow='×1, real time'))


_FLIGHT_DOC = _COMMON_DOC.replace("{gust_schedule}", "None")

_CLIMB_DOC = edit_manual(
    _COMMON_DOC.replace("{gust_schedule}", "None"),
    ("""    wingbeats; shipped in ``flapenv/data/bird_trim.npz``).
""", """    wingbeats; shipped in ``flapenv/data/bird_trim.npz``).

    **Task: transition from level flight to a climb (or descent).** The reference is a cycle of
    the paper's amplitude family (§4.2), solved by shooting at a fixed amplitude on the same grid
    and verified by Floquet analysis like the level cycle: ``target="climb"`` (default) is
    A_sx = 45.5°, climbing at +0.12 m/s (``flapenv/data/bird_climb_trim.npz``, μ = 1.396);
    ``target="descend"`` is A_sx = 41.0°, descending at −0.11 m/s
    (``flapenv/data/bird_descend_trim.npz``, μ = 1.413). An episode starts on the level cycle,
    1.35 (climb) / 1.43 (descend) from the target in the reward's weighted norm (mostly forward
    speed: the climb cycle flies 0.65 m/s faster, the descent 0.70 m/s slower), and succeeds if it ends within the success radius (0.5) of the
    target. (The paper's 44° / 42° are only 0.42 / 0.83 from level: the climb would start inside
    its own success radius; :data:`flapenv.analyses.trim.AMPLITUDE_CYCLES`.)
"""),
    ("""    | 0 | dA_sx: shoulder flapping amplitude | A_sx* ± 3° |""",
     """    | 0 | dA_sx: shoulder flapping amplitude | A_sx,target ± 3° (level flight at −2.18° / +2.32°) |"""),
    ("""    ``*`` = the trim cycle at the current phase: airspeed,""",
     """    ``*`` = the **target** cycle at the current phase (the observation is the deviation from the
    target; at the start on the level cycle about (−1.3, +0.3, 0, −0.05) for the climb): airspeed,"""),
    ("""    weights ``(1, 1, 0.5, 1)``; 0 on the terminating step.""",
     """    weights ``(1, 1, 0.5, 1)``, about the target cycle; 0 on the terminating step."""),
    ("""    On the trim cycle at a random control-decision phase plus a perturbation of normalised size
    ``perturbation`` (default 0.5) in a random direction or along the unstable/stable Floquet
    eigenvectors transported to that phase;""",
     """    On the **level-flight** cycle at a random control-decision phase plus a perturbation of
    normalised size ``perturbation`` (default 0.5) in a random direction or along the
    unstable/stable Floquet eigenvectors of the level cycle transported to that phase;"""),
    ("""    *Terminated* when ``|δx| >""", """    *Terminated* when the deviation from the target ``|δx| >"""),
    ("""    ``decisions_per_wingbeat=2`` (must divide 160),""",
     """    ``target="climb"`` (or ``"descend"``), ``decisions_per_wingbeat=2`` (must divide 160),"""),
    ("""``amplitude_range_deg=3``,""", """``amplitude_range_deg=3`` (must cover the level cycle's offset),"""),
    ("""    ``params`` (:class:`~flapenv.models.bird.BirdParams`), ``trim`` (a
    :class:`~flapenv.trim.TrimCycle` solved for ``params``),""",
     """    ``params`` (:class:`~flapenv.models.bird.BirdParams`; the target cycle for other parameters
    is solved once and cached), ``trim`` (the *level* :class:`~flapenv.trim.TrimCycle` solved for
    ``params``, to start on),"""),
)

_GUSTS_DOC = edit_manual(
    _COMMON_DOC.replace("{gust_schedule}", "GUSTS_DEFAULT"),
    ("""    wingbeats; shipped in ``flapenv/data/bird_trim.npz``).
""", """    wingbeats; shipped in ``flapenv/data/bird_trim.npz``).

    **Task: level flight under a schedule of gusts.** Every episode brings four vertical 1 − cos
    gusts (:data:`GUSTS_DEFAULT`, a :class:`~flapenv.envs.disturbances.GustSchedule`): each
    1–2 m/s peak, up or down with equal probability, over 2 wingbeats (0.5 s), its onset drawn in
    its own 2 s window (gusts never overlap), all over by 8 s of the 10 s episode, which leaves 8
    wingbeats to settle before success is judged; drawn from the episode's seed. 2 m/s is about
    10 % of the 19 m/s airspeed (the evaluator's single gust).
"""),
)


def _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                     perturbation, perturbation_direction, gust, turbulence, randomize, realism=None,
                     gust_schedule=None, task_cls=None, **task_kw):
    task = (task_cls or BirdTask)(params, trim, amplitude_range_deg, root_range_m, **task_kw)
    cfg = make_config(task, decisions_per_wingbeat=decisions_per_wingbeat,
                      perturbation=perturbation, perturbation_direction=perturbation_direction,
                      gust=gust, turbulence=turbulence, randomize=randomize, realism=realism,
                      gust_schedule=gust_schedule)
    return task, cfg


class BirdFlightEnv(FlierEnv):
    __doc__ = "Flapping bird in level flight around its Floquet-verified limit cycle.\n" + _FLIGHT_DOC
    render_scale = 1.4
    render_slow_motion = 1.0  # 4 Hz flapping reads well in real time

    def __init__(self, render_mode=None, *, decisions_per_wingbeat=2, perturbation=0.5,
                 perturbation_direction="random", gust=None, turbulence=None, randomize=None,
                 amplitude_range_deg=3.0, root_range_m=0.01, params=None, trim=None, realism=None,
                 gust_schedule=None,
                 render_width=600, render_height=400, render_frames_per_decision=1, render_slow_motion=None):
        task, cfg = _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule)
        super().__init__(task, cfg, render_mode, render_width=render_width, render_height=render_height,
                         render_frames_per_decision=render_frames_per_decision,
                         render_slow_motion=render_slow_motion)


class BirdFlightVectorEnv(FlierVectorEnv):
    __doc__ = "Native vector version of :class:`BirdFlightEnv` (same arguments plus ``num_envs``).\n" + FlierVectorEnv.__doc__

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, *, decisions_per_wingbeat=2,
                 perturbation=0.5, perturbation_direction="random", gust=None, turbulence=None,
                 randomize=None, amplitude_range_deg=3.0, root_range_m=0.01, params=None, trim=None, realism=None,
                 gust_schedule=None):
        task, cfg = _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule)
        super().__init__(task, cfg, num_envs, max_episode_steps, render_mode)


class BirdClimbEnv(FlierEnv):
    __doc__ = "Flapping bird changing from level flight to a climbing (or descending) limit cycle.\n" + _CLIMB_DOC
    render_scale = 1.4
    render_slow_motion = 1.0

    def __init__(self, render_mode=None, *, target="climb", decisions_per_wingbeat=2, perturbation=0.5,
                 perturbation_direction="random", gust=None, turbulence=None, randomize=None,
                 amplitude_range_deg=3.0, root_range_m=0.01, params=None, trim=None, realism=None,
                 gust_schedule=None,
                 render_width=600, render_height=400, render_frames_per_decision=1, render_slow_motion=None):
        task, cfg = _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule, task_cls=BirdClimbTask, target=target)
        super().__init__(task, cfg, render_mode, render_width=render_width, render_height=render_height,
                         render_frames_per_decision=render_frames_per_decision,
                         render_slow_motion=render_slow_motion)


class BirdClimbVectorEnv(FlierVectorEnv):
    __doc__ = "Native vector version of :class:`BirdClimbEnv` (same arguments plus ``num_envs``).\n" \
        + FlierVectorEnv.__doc__

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, *, target="climb",
                 decisions_per_wingbeat=2, perturbation=0.5, perturbation_direction="random", gust=None,
                 turbulence=None, randomize=None, amplitude_range_deg=3.0, root_range_m=0.01, params=None,
                 trim=None, realism=None, gust_schedule=None):
        task, cfg = _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule, task_cls=BirdClimbTask, target=target)
        super().__init__(task, cfg, num_envs, max_episode_steps, render_mode)


class BirdGustsEnv(FlierEnv):
    __doc__ = "Flapping bird in level flight under a seeded schedule of gusts.\n" + _GUSTS_DOC
    render_scale = 1.4
    render_slow_motion = 1.0

    def __init__(self, render_mode=None, *, gust_schedule=GUSTS_DEFAULT, decisions_per_wingbeat=2, perturbation=0.5,
                 perturbation_direction="random", gust=None, turbulence=None, randomize=None,
                 amplitude_range_deg=3.0, root_range_m=0.01, params=None, trim=None, realism=None,
                 render_width=600, render_height=400, render_frames_per_decision=1, render_slow_motion=None):
        task, cfg = _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule, task_cls=BirdGustsTask)
        super().__init__(task, cfg, render_mode, render_width=render_width, render_height=render_height,
                         render_frames_per_decision=render_frames_per_decision,
                         render_slow_motion=render_slow_motion)


class BirdGustsVectorEnv(FlierVectorEnv):
    __doc__ = "Native vector version of :class:`BirdGustsEnv` (same arguments plus ``num_envs``).\n" \
        + FlierVectorEnv.__doc__

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, *, gust_schedule=GUSTS_DEFAULT,
                 decisions_per_wingbeat=2, perturbation=0.5, perturbation_direction="random", gust=None,
                 turbulence=None, randomize=None, amplitude_range_deg=3.0, root_range_m=0.01, params=None,
                 trim=None, realism=None):
        task, cfg = _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism,
                                     gust_schedule, task_cls=BirdGustsTask)
        super().__init__(task, cfg, num_envs, max_episode_steps, render_mode)
