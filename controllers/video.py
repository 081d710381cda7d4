"""Side-by-side videos: open loop vs a controller on the same seeded episode.

``python -m controllers.video --env hawkmoth --agent runs/<run> --out docs/img/hawkmoth.gif``
renders one episode of each policy from the same start (a perturbation along the unstable
Floquet mode), several frames inside each decision, tiled left (open loop) / right (agent), and
writes a GIF (or an MP4 when the name ends in ``.mp4``). Without ``--agent`` the right panel is
the Floquet-LQR design. The open-loop panel freezes on its last frame once its episode ends.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import flapenv

__all__ = ["rollout_frames", "side_by_side", "main"]

ALIASES = {"hawkmoth": flapenv.HAWKMOTH_ID, "bird": flapenv.BIRD_ID}


def rollout_frames(policy, env_id, *, seed=0, decisions=40, frames_per_decision=4, reset_options=None,
                   label=""):
    """Frames (list of uint8 images) of one episode of ``policy`` (``predict(obs, deterministic)``)."""
    env = gym.make(env_id, render_mode="rgb_array_list", render_frames_per_decision=frames_per_decision)
    obs, _ = env.reset(seed=seed, options=reset_options)
    frames = list(env.render())
    for _ in range(decisions):
        act, _ = policy.predict(obs[None], deterministic=True)
        obs, _, term, trunc, _ = env.step(np.asarray(act, np.float32).reshape(env.action_space.shape))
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


def _agent(spec, env_id):
    if spec is None:
        from controllers.linear import floquet_lqr, interval_maps
        from controllers.evaluate import lqr_weights
        from controllers.policies import LinearPolicy

        env = gym.make(env_id).unwrapped
        Q, R = lqr_weights(env.task)
        des = floquet_lqr(interval_maps(env.task, env.core.cfg.decisions_per_wingbeat), Q, R)
        return LinearPolicy.from_design(des, env.task), "Floquet-LQR"
    from controllers.evaluate import load_agent

    found = load_agent(spec, [env_id])
    if not found:
        raise SystemExit(f"--agent {spec}: not an agent for {env_id}")
    _, label, policy = found[0]
    return policy, label


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m controllers.video", description=__doc__.splitlines()[0])
    ap.add_argument("--env", choices=sorted(ALIASES), default="hawkmoth")
    ap.add_argument("--agent", help="run directory or model.zip of a trained agent (default: Floquet-LQR)")
    ap.add_argument("--out", required=True, help="output .gif or .mp4")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--decisions", type=int, default=40)
    ap.add_argument("--frames-per-decision", type=int, default=None,
                    help="frames inside each decision (must divide its RK4 steps; default 5 hawkmoth, 8 bird)")
    ap.add_argument("--perturbation", type=float, default=1.0)
    args = ap.parse_args(argv)
    if args.frames_per_decision is None:
        args.frames_per_decision = 5 if args.env == "hawkmoth" else 8
    if args.decisions < 1 or args.frames_per_decision < 1 or args.seed < 0 or not np.isfinite(args.perturbation):
        ap.error("--decisions and --frames-per-decision must be >= 1, --seed >= 0, --perturbation finite")
    env_id = ALIASES[args.env]
    from controllers.policies import ZeroPolicy

    opts = {"perturbation": args.perturbation, "perturbation_direction": "unstable"}
    agent, name = _agent(args.agent, env_id)
    kw = dict(seed=args.seed, decisions=args.decisions, frames_per_decision=args.frames_per_decision,
              reset_options=opts)
    left, fps = rollout_frames(ZeroPolicy(2), env_id, label="open loop", **kw)
    right, _ = rollout_frames(agent, env_id, label=name, **kw)
    frames = side_by_side(left, right)
    import imageio.v2 as imageio

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".mp4":
        imageio.mimsave(out, frames, fps=fps)
    else:
        imageio.mimsave(out, frames, duration=1000.0 / fps, loop=0)
    print(f"wrote {out}: {len(frames)} frames at {fps:.1f} fps")


if __name__ == "__main__":
    main()
