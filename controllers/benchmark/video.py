"""Side-by-side videos: open loop vs a controller on the same seeded episodes.

``python -m controllers.video --env hawkmoth --agent runs/<run> --out docs/img/hawkmoth.gif``
renders episodes of each policy from the same start (a perturbation along the unstable Floquet
mode), several frames inside each decision, tiled left (open loop) / right (the controller),
and writes a GIF (or an MP4 when the name ends in ``.mp4``). Every registered task
(:data:`flapenv.registry.TASKS`) and every classical controller of :mod:`controllers.registry`
(``--controller``, default ``floquet_lqr``) or a trained agent (``--agent``) can be shown. The
open-loop panel freezes on its last frame once its episode ends; with ``--episodes N`` the N
episodes follow one another.

Examples::

    python -m controllers.video --env bird --out bird.gif                      # Floquet LQR
    python -m controllers.video --env bird_climb --controller mpc --out climb.mp4
    python -m controllers.video --env hawkmoth --agent runs/hawkmoth__ppo/latest --episodes 3 --out moth.gif
    python -m controllers.video --env bird --agent sac.zip --no-normalize --out sac.gif   # any SB3 checkpoint

Every argument is checked before anything is rendered: the output (a writable ``.gif`` or
``.mp4``), ``--frames-per-decision`` (a divisor of the task's RK4 steps per decision) and the
agent (loaded as the evaluator loads it: ``python -m controllers.evaluate --help``; model and
statistics files are pickles, to be loaded only from trusted sources). Exit status 0, or 2 with
``prog: error: ...`` for a bad command line and for an agent that cannot be loaded or that fails
while acting (its ``predict`` raises or returns non-finite or wrongly shaped actions: nothing is
written).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import flapenv  # noqa: F401  (registers the ids)
import flapenv.registry as registry
from flapenv.envs.control import ControlModel

from controllers import cli
from controllers import registry as controllers_registry
from controllers.benchmark.episodes import PolicyError, policy_actions
from controllers.benchmark.evaluate import _load_agent, _reason

__all__ = ["rollout_frames", "side_by_side", "make_video", "main"]

PROG = "python -m controllers.video"
#: frames inside each decision by flier (each divides its decision's RK4 steps); other fliers: 1
FRAMES_PER_DECISION = {"hawkmoth": 5, "bird": 8}
#: the video formats :func:`make_video` writes (by the file name's extension)
SUFFIXES = (".gif", ".mp4")


def rollout_frames(policy, env_id, *, seed=0, decisions=40, frames_per_decision=4, reset_options=None,
                   label=""):
    """Frames (list of uint8 images) of one episode of ``policy`` (``predict(obs, deterministic)``)
    and the frame rate. A policy whose actions are not finite or not of the action shape raises
    :class:`~controllers.benchmark.episodes.PolicyError` naming it (``label``)."""
    env = gym.make(registry.task(env_id).id, render_mode="rgb_array_list",
                   render_frames_per_decision=frames_per_decision)
    obs, _ = env.reset(seed=seed, options=reset_options)
    frames = list(env.render())
    for _ in range(decisions):
        act = policy_actions(policy, obs[None], env.action_space.shape[0], name=label or None)
        obs, _, term, trunc, _ = env.step(act[0].astype(np.float32))
        frames += env.render()
        if term or trunc:
            break
    fps = env.unwrapped.metadata["render_fps"]
    env.close()
    if label:
        frames = [_label(f, label) for f in frames]
    return frames, fps


def _label(frame, text):
    from PIL import Image, ImageDraw

    im = Image.fromarray(frame)
    ImageDraw.Draw(im).text((im.width // 2 - 40, 60), text, fill=(160, 30, 30))
    return np.asarray(im)


def side_by_side(left, right):
    """Tile two frame lists; the shorter one holds its last frame."""
    n = max(len(left), len(right))
    pad = lambda fr: fr + [fr[-1]] * (n - len(fr))  # noqa: E731
    return [np.concatenate([a, b], axis=1) for a, b in zip(pad(left), pad(right))]


def steps_per_decision(env) -> int:
    """The RK4 steps of one decision of the task ``env`` (``--frames-per-decision`` divides it)."""
    e = gym.make(registry.task(env).id)
    try:
        model = e.unwrapped.control_model()  # (cheap: its cycle maps are computed on demand)
        return model.trim.n_nodes // model.decisions_per_wingbeat
    finally:
        e.close()


#: browsers play GIF frames shorter than this at 100 ms (and GIF durations are whole centiseconds)
GIF_MIN_FRAME_MS = 20.0


def gif_timing(fps: float) -> tuple:
    """``(k, duration_ms)``: keep every ``k``-th frame and show each for ``duration_ms`` (a whole
    number of centiseconds, at least :data:`GIF_MIN_FRAME_MS`), the nearest a GIF can come to
    the rendered speed. ``k * 1000 / fps / duration_ms`` is the speed actually played."""
    ms = 1000.0 / fps
    k = max(1, math.ceil(GIF_MIN_FRAME_MS / ms - 1e-9))
    return k, max(GIF_MIN_FRAME_MS, 10.0 * round(k * ms / 10.0))


def _control_model(env_id):
    env = gym.make(env_id)
    try:
        return ControlModel.from_env(env.unwrapped)
    finally:
        env.close()


def make_video(env, policy, label, out, *, first_seed=0, episodes=1, decisions=40, frames_per_decision=None,
               perturbation=1.0, progress=True):
    """Render ``episodes`` seeded episodes (seeds ``first_seed``, ``first_seed + 1``, ...) of the
    open loop (left) and ``policy`` (right) on the task ``env`` and write them to ``out``.
    GIF frames last at least :data:`GIF_MIN_FRAME_MS` (frames are dropped to keep the speed:
    :func:`gif_timing`). Returns ``{"out", "frames", "fps" (as written), "env", "controller",
    "seeds", "playback_speed"}`` (played / rendered speed)."""
    spec = registry.task(env)
    if frames_per_decision is None:
        frames_per_decision = FRAMES_PER_DECISION.get(spec.flier, 1)
    opts = {"perturbation": perturbation, "perturbation_direction": "unstable"}
    open_loop = controllers_registry.build("open_loop", _control_model(spec.id))
    frames, fps, seeds = [], None, [first_seed + k for k in range(episodes)]
    for k, seed in enumerate(seeds):
        if progress:
            print(f"episode {k + 1}/{episodes} (seed {seed}) ...", file=sys.stderr, flush=True)
        kw = dict(seed=seed, decisions=decisions, frames_per_decision=frames_per_decision, reset_options=opts)
        left, fps = rollout_frames(open_loop, spec.id, label="open loop", **kw)
        right, _ = rollout_frames(policy, spec.id, label=label, **kw)
        frames += side_by_side(left, right)
    import imageio.v2 as imageio

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    speed = 1.0  # played / rendered speed
    if out.suffix.lower() == ".mp4":
        imageio.mimsave(out, frames, fps=fps)
    else:
        k, ms = gif_timing(fps)
        frames = frames[::k]
        speed = k * 1000.0 / fps / ms
        fps = 1000.0 / ms
        imageio.mimsave(out, frames, duration=ms, loop=0)
    return {"out": str(out), "frames": len(frames), "fps": float(fps), "env": spec.id, "controller": label,
            "seeds": seeds, "playback_speed": speed}


def build_parser():
    """The parser of ``python -m controllers.video`` (the :mod:`controllers.cli` vocabulary)."""
    ap = cli.parser(PROG, __doc__)
    cli.add_env(ap, many=False, help="the task")
    classical = controllers_registry.names("classical")
    ap.add_argument("--controller", default="floquet_lqr", metavar="NAME",
                    help=f"the classical controller of the right panel: {', '.join(classical)} (default floquet_lqr)")
    ap.add_argument("--agent", metavar="[LABEL=]RUN|MODEL.zip|module:factory",
                    help="instead: an agent as python -m controllers.evaluate takes it: a train.py run directory, latest "
                         "pointer or SB3 model .zip (with --vecnormalize or --no-normalize for one saved outside "
                         "train.py), or module:factory")
    norm = ap.add_mutually_exclusive_group()
    norm.add_argument("--vecnormalize", type=Path, metavar="PATH",
                      help="the VecNormalize statistics (.pkl) of the --agent model (a pickle: only from a trusted source)")
    norm.add_argument("--no-normalize", action="store_true",
                      help="the --agent model was trained without VecNormalize statistics (raw observations)")
    cli.add_trust_pickles(ap)
    cli.add_seeds(ap, many=False, help="the run seed: its episodes start at --episode-seed + "
                                       f"{cli.EPISODE_SEED_STRIDE} SEED")
    cli.add_episode_seed(ap, default=0)
    cli.add_episodes(ap, default=1, help="episodes rendered one after another (consecutive seeds)")
    cli.add_out(ap, required=True, kind="file", help="the video: .gif, or .mp4 (checked writable before rendering)")
    cli.add_json(ap, help="also write what was rendered (file, frames, fps, env, controller, seeds) as strict JSON "
                          "to PATH (-: stdout)")
    cli.add_no_progress(ap)
    ap.add_argument("--decisions", type=cli.integer_type(1), default=40, help="decisions per episode at most (default 40)")
    ap.add_argument("--frames-per-decision", type=cli.integer_type(1), default=None, metavar="F",
                    help="frames inside each decision: a divisor of the task's RK4 steps per decision (hawkmoth 30: "
                         "1, 2, 3, 5, 6, 10, 15, 30); default 5 hawkmoth, 8 bird")
    ap.add_argument("--perturbation", type=cli.number_type(lo=0.0), default=1.0, metavar="SIZE",
                    help="start this many success radii along the unstable Floquet mode, >= 0 (default 1)")
    cli.add_deprecated(ap, "--seed", "--episode-seed", "episode_seed", type=cli.integer_type(0, cli.SEED_MAX))
    return ap


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    env = args.env[0]
    spec = registry.task(env)
    # everything checked before anything is rendered
    try:
        cli.writable_path(args.out, suffixes=SUFFIXES)
    except ValueError as exc:
        ap.error(f"argument --out: {exc}")
    if args.out.suffix.lower() == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        ap.error("argument --out: writing .mp4 needs imageio-ffmpeg (pip install imageio-ffmpeg); or write a .gif")
    if args.frames_per_decision is not None:
        m = steps_per_decision(spec.alias)
        if m % args.frames_per_decision:
            divs = ", ".join(str(d) for d in range(1, m + 1) if m % d == 0)
            ap.error(f"argument --frames-per-decision: must divide the {m} RK4 steps of a {spec.alias} decision "
                     f"(the env's render_frames_per_decision): one of {divs}; got {args.frames_per_decision}")
    if (args.vecnormalize is not None or args.no_normalize) and args.agent is None:
        ap.error("--vecnormalize / --no-normalize apply to the model of --agent: give --agent MODEL.zip")
    if args.agent is not None:
        try:
            found, note = _load_agent(args.agent, [spec.id], vecnormalize=args.vecnormalize,
                                      no_normalize=args.no_normalize, trust_pickles=args.trust_pickles)
        except Exception as exc:  # the agent's files or code: a usage error naming it, no traceback
            ap.error(f"--agent {args.agent}: {_reason(exc)}")
        if not found:
            ap.error(f"--agent {args.agent}: not an agent for {spec.id} ({note})")
        if note:
            print(f"(--agent {args.agent}: {note})", file=sys.stderr)
        _, label, policy = found[0]
    else:
        try:
            ctrl = controllers_registry.controller(args.controller)
            if ctrl.kind != "classical":
                raise ValueError(f"{args.controller!r} is trained: give its run with --agent")
            if not ctrl.supports(spec.alias):
                raise ValueError(f"{args.controller!r} does not support {spec.alias}; "
                                 f"one of {', '.join(controllers_registry.names('classical', task=spec.alias))}")
        except ValueError as exc:
            ap.error(f"--controller: {exc}")
        policy, label = ctrl.build(_control_model(spec.id)), ctrl.label
    try:
        info = make_video(spec.alias, policy, label, args.out,
                          first_seed=cli.episode_seed(args.episode_seed, args.seeds[0]), episodes=args.episodes,
                          decisions=args.decisions, frames_per_decision=args.frames_per_decision,
                          perturbation=args.perturbation, progress=not args.no_progress)
    except PolicyError as exc:
        ap.error(f"{'--agent ' + args.agent if args.agent else '--controller ' + args.controller}: {exc}; "
                 f"nothing written")
    except ValueError as exc:  # e.g. frames per decision that do not divide its RK4 steps
        ap.error(str(exc))
    print(f"wrote {info['out']}: {info['frames']} frames at {info['fps']:.1f} fps "
          f"({info['playback_speed']:.2f} × the rendered speed; slow motion in the frame titles)")
    if args.json is not None:
        cli.write_json(args.json, info)
    return cli.EXIT_OK


if __name__ == "__main__":
    sys.exit(cli.run(main, prog=PROG))
