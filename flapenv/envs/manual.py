"""The manuals of the registered ids, rendered from their declarations (:mod:`flapenv.registry`).

Every number in a table or an argument list is read from the declaration (scales, envelope,
weights, defaults, ranges, episode length), from the flier's default parameters, or from the
constants of the env code (success radius, reset options); prose numbers about the shipped
cycles are quoted once, in the declaration's text. ``python -m flapenv.envs.manual ID`` prints one.
"""

from __future__ import annotations

import functools
import math
import sys

import numpy as np

from .. import registry
from ..trimming import GRID_STEPS
from .config import CONFIG_DEFAULTS, RESET_OPTIONS
from .disturbances import GustSchedule
from .realism import REALISM_KEYS
from .simulation import SUCCESS_RADIUS
from .tasks import load_class

__all__ = ["manual", "COMMON_ARGS_DOC", "INFO_DOC", "VECTOR_DOC"]

#: The rendering arguments of the scalar env (``{slow}``: the flier's default slow motion).
COMMON_ARGS_DOC = """``realism=None`` (sensor noise and delay,
actuator noise, delay and first-order lag, and continuing through envelope violations at a
cost: a dict of :data:`flapenv.envs.realism.REALISM_KEYS` ({realism_keys}), documented in
:mod:`flapenv.envs.realism`; all off by default, seeded), ``render_mode`` (``"human"``,
``"rgb_array"``, ``"rgb_array_list"``), ``render_width=600``, ``render_height=400`` (frame size
in pixels; ``width``/``height`` as Gymnasium's MuJoCo envs name them are accepted too),
``render_frames_per_decision=1`` (frames inside each decision with
``render_mode="rgb_array_list"``), ``render_slow_motion`` (``metadata["render_fps"]`` =
frames per decision / (decision interval × slow motion); default ×{slow:g}: {slow_doc}).
Parameters other than the defaults get their own trim cycle, solved once and cached
(``~/.cache/flapenv``; ``$FLAPENV_CACHE_DIR``)."""

#: The "Info" and "Invalid input" sections of every manual.
INFO_DOC = """## Info
``phase`` (in [0, 1)), ``wingbeat``, ``deviation`` (δx, physical units),
``floquet_coordinates`` (shape (n, 2): real and imaginary parts of ``c`` with
``δx = P(t) c``, ``P`` the periodic Floquet basis, so that for the linearised flow ``cᵢ``
grows as ``μᵢ`` per wingbeat; no complex numbers in info), and after a step
``integration_ok``, ``reward_tracking`` and ``reward_effort`` (the reward's two terms) and
``is_success`` (not terminated and √(Σ wᵢ (δxᵢ/sᵢ)²) ≤ {radius:g}: what an episode ending now
would count as), ``constraint_margin`` (one margin per state, ``1 − |δxᵢ|/envelopeᵢ``, then
per action, ``1 − |aⱼ|``; negative = violated), ``constraint_violation``, with actuator
realism on ``applied_action``, and on tasks whose randomised animals have their own trim cycles
(:mod:`flapenv.own_cycles`) ``is_success_own_cycle`` (the same test against the member's own
cycle, interpolated on a grid of the randomised parameters: what a randomised animal can reach).

## Invalid input
Actions outside ``[-1, 1]`` are clipped to it, silently (no warning, as Gymnasium's Box
convention): the physics, the reward's effort term and the previous-action observation slots
see the clipped action, while ``info["constraint_margin"]`` reports the *commanded* one
(``1 − |aⱼ| < 0`` when clipped). Non-finite actions are refused with a ``ValueError`` before anything is integrated (the
state is unchanged); unknown arguments and reset options, out-of-range randomisation and
malformed disturbances raise ``ValueError``/``TypeError`` naming the argument."""


#: The native vector env's section of every manual.
VECTOR_DOC = """``gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")`` steps all members in
one compiled call (member ``i`` seeded with ``seed + i``: a one-member vector env reproduces the
scalar env). ``autoreset_mode="same_step"`` (the default, as in earlier releases, and what
stable-baselines3 and :class:`flapenv.envs.sb3.SB3VecEnv` need): a finished member is reset
inside the same ``step``, its last observation and info in ``infos["final_obs"]`` /
``infos["final_info"]``. ``autoreset_mode="next_step"`` (Gymnasium's own default, what the
``gymnasium.wrappers.vector`` wrappers such as ``NormalizeObservation`` and CleanRL-style loops
expect; ``examples/cleanrl_ppo.py``): ``step`` returns a finished member's last observation and
the next ``step`` resets it (its action ignored, reward 0). ``metadata["autoreset_mode"]`` says
which; both modes run the same episodes. ``num_threads`` (default 1; ``"auto"``: the cores the
process may use) splits the members' physics over threads in contiguous blocks, with results
bit-identical for any count; one thread by default so that SB3, torch or Ray keep the cores."""


def _g(v) -> str:
    return f"{v:g}"


def _values(spec: registry.TaskSpec) -> dict:
    """Every number a template of ``spec`` may quote, from the declarations."""
    f = spec.flier_spec
    p = load_class(f.params_class)()
    v = {a.name: a.default for a in f.arguments + spec.arguments}
    v.update({k: getattr(p, attr) for k, attr in f.params_values.items()})
    for k in list(v):  # metres also in centimetres
        if k.endswith("_m") and isinstance(v[k], float):
            v[k[:-2] + "_cm"] = 100 * v[k]
        elif k == "r_sh_z":
            v["r_sh_z_cm"] = 100 * v[k]
    if "U_dagger" in v and "action_fraction" in v:
        v["dU"] = v["action_fraction"] * v["U_dagger"]
    period, D = p.period, spec.decisions_per_wingbeat
    v.update(grid=GRID_STEPS[f.cycle], period=period, D=D, radius=SUCCESS_RADIUS,
             episode=spec.max_episode_steps / D * period, wingbeats=spec.max_episode_steps / D)
    scale, env, w = (np.asarray(a, float) for a in (f.state_scale, f.envelope, f.reward_weights))
    v.update(z_scale=scale[0], z_envelope_cm=100 * env[0])
    for a in spec.arguments:
        if a.name == "climb_m":
            v.update(climb_cm=100 * a.default, climb_max_cm=100 * a.hi, climb_obs=a.default / scale[0],
                     climb_radii=a.default / scale[0],
                     climb_reward=math.exp(-0.5 * w[0] * (a.default / scale[0]) ** 2))
    if spec.gust_schedule is not None:
        g = GustSchedule(**spec.gust_schedule)
        v.update(count=g.count, amp_lo=g.amplitude_range[0], amp_hi=g.amplitude_range[1], duration=g.duration,
                 duration_beats=round(g.duration / period, 6), spacing=g.spacing, end=g.end,
                 settle=(v["episode"] - g.end) / period)
    return v


def _table(header, rows) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _tuple(xs, units) -> str:
    return "(" + ", ".join(f"{x:g} {u}" for x, u in zip(xs, units)) + ")"


@functools.lru_cache(maxsize=None)
def manual(name: str) -> str:
    """The manual of a registered task (alias or id), rendered from its declaration."""
    spec = registry.task(name)
    f = spec.flier_spec
    v = _values(spec)
    notes = {k: t.format(**v) for k, t in spec.notes.items()}
    moving = spec.is_transition
    ref = "**target** cycle" if moving else "trim cycle"
    scale, env, w = (np.asarray(a, float) for a in (f.state_scale, f.envelope, f.reward_weights))
    n, n_a = f.n_state, f.n_action
    parts = [spec.summary, "", f"**Id** ``{spec.id}`` (alias ``{spec.alias}``).", "", "## Description",
             f.description.format(**v)]
    if spec.description:
        parts += ["", spec.description.format(**v)]

    ranges = [r.format(**v) for r in f.action_ranges]
    if "action" in notes:
        ranges[0] = notes["action"]
    parts += ["", "## Action space", f"``Box(-1, 1, ({n_a},), float32)``: " + f.action_doc.format(**v), "",
              _table(("index", "action", "physical range"),
                     [(i, lab, r) for i, (lab, r) in enumerate(zip(f.action_labels, ranges))]), "",
              "Actions outside ``[-1, 1]`` are clipped to it (see *Invalid input*)."]

    rows = [(i, f"({s} − {s}*)/{sc:g}", f"{m} deviation / {sc:g} {u}", f"±{b:g}")
            for i, (s, m, u, sc, b) in enumerate(zip(f.state_labels, f.state_meanings, f.state_units, scale,
                                                     env / scale))]
    rows += [(f"{n}, {n + 1}", "cos, sin of the wingbeat phase", "—", "±1"),
             (", ".join(str(n + 2 + j) for j in range(n_a)), "previous action", "—", "±1")]
    star = f"``*`` = the {ref} at the current phase"
    if "observation" in notes:
        star += " (" + notes["observation"] + ")"
    parts += ["", "## Observation space", f"``Box(float32, ({n + 2 + n_a},))``, finite bounds:", "",
              _table(("index", "observation", "unit / scaling", "bound"), rows), "",
              star + ". " + f.observation_note]

    reward = (f"``r = exp(−½ Σ wᵢ (δxᵢ/sᵢ)²) − {f.effort_weight:g}·mean(a²)`` with the scales ``s`` of the "
              f"observation table and weights ``w = ({', '.join(_g(x) for x in w)})``"
              + (", about the target cycle" if moving else "")
              + f"; 0 on the terminating step. The maximum is 1 per step on the {ref.replace('**', '')}")
    parts += ["", "## Rewards", reward + ("; " + notes["reward"] if "reward" in notes else "") + "."]

    where = notes.get("start", "trim cycle")
    parts += ["", "## Starting state",
              f"On the {where} at a random control-decision phase, plus a perturbation of normalised size "
              f"``perturbation`` (default {CONFIG_DEFAULTS['perturbation']:g}, i.e. ‖δx/s‖ = "
              f"{CONFIG_DEFAULTS['perturbation']:g}) in a random direction, or along the unstable/stable Floquet "
              f"eigenvectors{' of the start cycle' if moving else ''} transported to that phase "
              f"(``perturbation_direction=\"unstable\"``). Per reset via ``options``: "
              + ", ".join(f"``{k}``" for k in RESET_OPTIONS) + "."]

    seconds = f" = {v['episode']:g} s" if abs(v["episode"] - round(v["episode"])) < 1e-9 else ""
    parts += ["", "## Episode end",
              f"*Terminated* when any deviation{' from the target' if moving else ''} leaves the envelope "
              f"``|δx| > {_tuple(env, f.state_units)}`` or the integration becomes non-finite (the observation "
              f"is then the last finite one). *Truncated* after ``max_episode_steps`` (registered: "
              f"{spec.max_episode_steps} decisions = {v['wingbeats']:g} wingbeats{seconds} at the default "
              f"{spec.decisions_per_wingbeat} per wingbeat; pass ``max_episode_steps`` to ``gym.make`` to change it)."]

    parts += ["", INFO_DOC.format(radius=SUCCESS_RADIUS)]

    parts += ["", "## Parameters and the trim solve", f.trim_adjusts[0].upper() + f.trim_adjusts[1:] + "."]

    def arg(a, extra=""):
        rng = f"one of {a.choices}" if a.choices else \
            f"in {'(' if a.lo_open else '['}{_g(a.lo)}, {_g(a.hi)}]" + (f" {a.unit}" if a.unit else "")
        return f"``{a.name}={a.default!r}`` ({a.doc}, {rng}{'; ' + extra if extra else ''})"

    args = [arg(a) for a in spec.arguments]
    args += [f"``decisions_per_wingbeat={spec.decisions_per_wingbeat}`` (must divide {v['grid']})",
             f"``perturbation={CONFIG_DEFAULTS['perturbation']:g}``",
             f"``perturbation_direction=\"{CONFIG_DEFAULTS['perturbation_direction']}\"`` (or ``\"unstable\"``, "
             "``\"stable\"``, an array)",
             f"``gust=None`` (``True``, a dict or a :class:`~flapenv.envs.disturbances.DiscreteGust`; {f.gust_doc})",
             f"``gust_schedule={'None' if spec.gust_schedule is None else dict(spec.gust_schedule)}`` (several gusts "
             "per episode: a dict or a :class:`~flapenv.envs.disturbances.GustSchedule`; None: off; a gust, single or "
             f"scheduled, shorter than one integration step ({v['period'] / v['grid'] * 1e3:.3g} ms) or beginning "
             f"only after the episode ({v['episode']:.3g} s) is refused: it would never be felt)",
             f"``turbulence=None`` ({f.turbulence_doc})",
             "``randomize={}`` (" + f.randomize_doc + ": " + ", ".join(
                 f"``{k}`` in [0, {_g(r.max_range)}]" for k, r in f.randomizable.items()) + ")"]
    args += [arg(a, notes.get(a.name, "")) for a in f.arguments]
    pcls = f.params_class.replace(":", ".")
    args += [f"``params`` (:class:`~{pcls}`)",
             "``trim`` (" + notes.get("trim", "a :class:`~flapenv.cycles.TrimCycle` solved for ``params``") + ")"]
    if spec.fixed:
        args.append("fixed by this id: " + ", ".join(f"``{k}={x!r}``" for k, x in spec.fixed.items()))
    parts += ["", "## Arguments", ", ".join(args) + ", " + COMMON_ARGS_DOC.format(
        realism_keys=", ".join(REALISM_KEYS), slow=f.render_slow_motion, slow_doc=f.render_slow_motion_doc)]
    parts += ["", "## Vector env", VECTOR_DOC]
    parts += ["", "## Version history", "* v0: initial version."]
    return "\n".join(parts) + "\n"


PAGE = "docs/environments.md"


def page() -> str:
    """``docs/environments.md``: every registered task's manual, rendered from the declarations
    (``python -m flapenv.envs.manual --write``; a test fails when the committed page is stale)."""
    head = ["# The environments", "",
            "Every registered id's manual, rendered from its declaration in `flapenv/registry.py` by",
            "`python -m flapenv.envs.manual --write` (the same text as `flapenv.manual(alias)`,",
            "`env.unwrapped.manual()` and the env classes' docstrings). Contents:", ""]
    head += [f"- [`{s.id}`](#{s.alias.replace('_', '-')}) (`{s.alias}`): {s.summary}" for s in registry.TASKS.values()]
    head += ["", "![the hawkmoth under a gust (left) and the bird (right), the trim reference in grey; "
             "`python docs/analyses/render_frames.py`](img/frames.png)"]
    body = []
    for spec in registry.TASKS.values():
        text = manual(spec.alias).replace("\n## ", "\n### ")
        body += ["", f'<a id="{spec.alias.replace("_", "-")}"></a>', "", f"## `{spec.id}`", "", text.rstrip("\n")]
    return "\n".join(head + body) + "\n"


def main(argv=None):
    import argparse
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="python -m flapenv.envs.manual", description="Print or write the env manuals.")
    ap.add_argument("tasks", nargs="*", help="aliases or ids to print (default: all)")
    ap.add_argument("--write", action="store_true", help=f"write {PAGE} (from the repository root)")
    ap.add_argument("--check", action="store_true", help=f"exit 1 if {PAGE} is not what --write would write")
    args = ap.parse_args(argv)
    if args.write or args.check:
        path = Path(PAGE)
        if args.check:
            current = path.read_text() if path.is_file() else ""
            print(f"{PAGE} is up to date" if current == page() else f"{PAGE} is stale: python -m flapenv.envs.manual --write")
            return 0 if current == page() else 1
        path.write_text(page())
        print(f"wrote {PAGE}")
        return 0
    for name in args.tasks or registry.TASKS:
        try:
            print(manual(name))
        except ValueError as exc:
            ap.error(str(exc))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
