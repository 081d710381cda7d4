"""The frames of docs/img/frames.png: the hawkmoth (left) and the bird (right) a few decisions
after a seeded start along the unstable Floquet mode, open loop, the trim reference in grey.

    python docs/analyses/render_frames.py [docs/img/frames.png]
"""

import sys

import gymnasium as gym
import numpy as np
from PIL import Image

import flapenv  # noqa: F401  (registers the ids)


def frame(env_id, decisions, **kw):
    env = gym.make(env_id, render_mode="rgb_array", **kw)
    env.reset(seed=0, options={"perturbation": 1.0, "perturbation_direction": "unstable"})
    for _ in range(decisions):
        env.step(np.zeros(2, np.float32))
    img = env.render()
    env.close()
    return img


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else "docs/img/frames.png"
    left = frame("flapenv/HawkmothGusts-v0", 6)
    right = frame("flapenv/BirdFlight-v0", 3, gust={"amplitude": 2.0, "duration": 0.5, "start": 0.0})
    Image.fromarray(np.concatenate([left, right], axis=1)).save(out)
    print("wrote", out)
