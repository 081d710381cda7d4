"""Frames people read: legend, physical action ranges, wind, termination, titles, second view."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest

import flapenv
from flapenv.envs.render import COLORS, display_title


def _frames(env_id, n, action, seed=1, **kw):
    env = gym.make(env_id, render_mode="rgb_array", **kw)
    env.reset(seed=seed)
    out = [env.render()]
    for _ in range(n):
        *_, term, _, _ = env.step(np.asarray(action, np.float32))
        out.append(env.render())
        if term:
            break
    return out, term, env


def test_titles_are_words():
    assert display_title("HawkmothHover") == "Hawkmoth hover"
    assert display_title("BirdGusts") == "Bird gusts"
    assert display_title("BirdFlight") == "Bird flight"


@pytest.mark.parametrize("env_id", [flapenv.HAWKMOTH_GUSTS_ID, flapenv.BIRD_ID])
def test_frames_are_deterministic_and_keep_their_size(env_id):
    a, _, _ = _frames(env_id, 4, [0.3, -0.2])
    b, _, _ = _frames(env_id, 4, [0.3, -0.2])
    assert all(f.shape == (400, 600, 3) and f.dtype == np.uint8 for f in a)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_action_labels_give_the_physical_range():
    hm = gym.make(flapenv.HAWKMOTH_ID).unwrapped.task
    assert hm.action_labels() == ("U1 (cos) ±2.2e-4 N·m", "U2 (sin) ±2.2e-4 N·m")
    assert gym.make(flapenv.HAWKMOTH_ID, action_fraction=0.1).unwrapped.task.action_labels()[0] == \
        "U1 (cos) ±4.4e-4 N·m"
    bird = gym.make(flapenv.BIRD_ID).unwrapped.task
    assert bird.action_labels() == ("A_sx (amplitude) ±3°", "r_sh_z (shoulder) ±1 cm")
    assert [k for k, _ in bird.legend] == ["body", "body_open", "wing", "feather"]


def _has(frame, color, tol=0):
    return np.any(np.all(np.abs(frame.astype(int) - np.array(color)) <= tol, axis=-1))


def test_termination_is_marked():
    frames, term, env = _frames(flapenv.HAWKMOTH_ID, 200, [1.0, 1.0], seed=0)
    assert term
    red = COLORS["terminated"]
    assert _has(frames[-1], red) and not any(_has(f, red) for f in frames[:-1])
    assert env.unwrapped._ended.endswith("outside the envelope")
    env.reset(seed=0)
    assert not _has(env.render(), red)  # a new episode is not marked


def test_gust_is_drawn_with_its_speed():
    env = gym.make(flapenv.HAWKMOTH_GUSTS_ID, render_mode="rgb_array", perturbation=0.0)
    env.reset(seed=2)
    core = env.unwrapped.core
    seen = []
    for _ in range(30):
        env.step(np.zeros(2, np.float32))
        seen.append((abs(core.wind_at(core.t_episode[0])[1]), env.render()))
    calm = min(seen, key=lambda s: s[0])
    gust = max(seen, key=lambda s: s[0])
    assert gust[0] > 0.2 and calm[0] < gust[0] / 10
    assert _has(gust[1], COLORS["wind"]) and _has(calm[1], COLORS["wind"])  # the arrow, the calm marker
    # the arrow: many more wind-coloured pixels in the gust
    count = lambda f: int(np.sum(np.all(f == np.array(COLORS["wind"]), axis=-1)))  # noqa: E731
    assert count(gust[1]) > count(calm[1]) + 50
    # no wind drawn without wind
    plain, _, _ = _frames(flapenv.HAWKMOTH_ID, 1, [0.0, 0.0])
    assert not _has(plain[-1], COLORS["wind"])


def test_bird_top_view_shows_the_morphing_wing():
    task = gym.make(flapenv.BIRD_ID).unwrapped.task
    u, T = task.u_trim, task.trim.period
    spans = []
    for t in np.linspace(0, T, 8, endpoint=False):
        view = task.top_view(t, task.trim.x[0], u)
        lead = [p for p, kind in view["lines"] if kind == "wing"][0]
        spans.append(np.ptp(lead[:, 0]))
    assert max(spans) > 1.2 * min(spans)  # the span folds through the wingbeat
    assert gym.make(flapenv.HAWKMOTH_ID).unwrapped.task.top_view(0.0, np.zeros(6), np.zeros(2)) is None
