"""``flapenv/BirdFlight-v0``: the longitudinal flapping bird around its Floquet-verified
level-flight limit cycle."""

from __future__ import annotations

from typing import Optional

import numpy as np

from ..models.bird import BirdFlier, BirdParams
from ..trim import TrimCycle
from .base import COMMON_ARGS_DOC, INFO_DOC, FlierEnv, FlierVectorEnv, make_config
from .core import FlierTask, Randomizable, resolve_trim

__all__ = ["BirdTask", "BirdFlightEnv", "BirdFlightVectorEnv"]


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
        self.trim = resolve_trim("bird", self.flier.params, trim)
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
    ``turbulence=None`` (both components), ``randomize={}`` (``{"mass": 0.1, "inertia": 0.1,
    "root_offset": 0.005}``: relative ranges in [0, 0.5] for mass and pitch inertia, metres in
    [0, 0.02] for the shoulder position), ``amplitude_range_deg=3``, ``root_range_m=0.01``,
    ``params`` (:class:`~flapenv.models.bird.BirdParams`), ``trim`` (a
    :class:`~flapenv.trim.TrimCycle` solved for ``params``), {common_args}

    ## Version history
    * v0: initial version.
""".replace("{info}\n", INFO_DOC.lstrip("\n")).replace(
    "{common_args}", COMMON_ARGS_DOC.format(slow='×1, real time'))


def _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                     perturbation, perturbation_direction, gust, turbulence, randomize, realism=None):
    task = BirdTask(params, trim, amplitude_range_deg, root_range_m)
    cfg = make_config(task, decisions_per_wingbeat=decisions_per_wingbeat,
                      perturbation=perturbation, perturbation_direction=perturbation_direction,
                      gust=gust, turbulence=turbulence, randomize=randomize, realism=realism)
    return task, cfg


class BirdFlightEnv(FlierEnv):
    __doc__ = "Flapping bird in level flight around its Floquet-verified limit cycle.\n" + _COMMON_DOC
    render_scale = 1.4
    render_slow_motion = 1.0  # 4 Hz flapping reads well in real time

    def __init__(self, render_mode=None, *, decisions_per_wingbeat=2, perturbation=0.5,
                 perturbation_direction="random", gust=None, turbulence=None, randomize=None,
                 amplitude_range_deg=3.0, root_range_m=0.01, params=None, trim=None, realism=None,
                 render_width=600, render_height=400, render_frames_per_decision=1, render_slow_motion=None):
        task, cfg = _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism)
        super().__init__(task, cfg, render_mode, render_width=render_width, render_height=render_height,
                         render_frames_per_decision=render_frames_per_decision,
                         render_slow_motion=render_slow_motion)


class BirdFlightVectorEnv(FlierVectorEnv):
    __doc__ = "Native vector version of :class:`BirdFlightEnv` (same arguments plus ``num_envs``).\n" + FlierVectorEnv.__doc__

    def __init__(self, num_envs=1, max_episode_steps=None, render_mode=None, *, decisions_per_wingbeat=2,
                 perturbation=0.5, perturbation_direction="random", gust=None, turbulence=None,
                 randomize=None, amplitude_range_deg=3.0, root_range_m=0.01, params=None, trim=None, realism=None):
        task, cfg = _task_and_config(params, trim, amplitude_range_deg, root_range_m, decisions_per_wingbeat,
                                     perturbation, perturbation_direction, gust, turbulence, randomize, realism)
        super().__init__(task, cfg, num_envs, max_episode_steps, render_mode)
