"""The video tool's GIF timing: every frame lasts at least 20 ms (browsers play shorter frames at
100 ms), at the rendered speed to within a GIF's centisecond resolution."""

import numpy as np
import pytest
from PIL import Image

from controllers import registry as controllers_registry
from controllers.benchmark.video import GIF_MIN_FRAME_MS, gif_timing, make_video


@pytest.mark.parametrize("fps", [105.26, 42.1, 50.0, 8.0, 2.5])
def test_gif_timing_keeps_frames_long_enough_at_the_rendered_speed(fps):
    k, ms = gif_timing(fps)
    assert ms >= GIF_MIN_FRAME_MS and ms % 10 == 0
    speed = k * 1000.0 / fps / ms
    assert abs(speed - 1.0) <= 5.0 / ms + 1e-12  # rounding to a whole centisecond, at most ±5 ms per frame


def test_a_hawkmoth_gif_has_no_frame_under_20_ms(tmp_path):
    import gymnasium as gym

    model = gym.make("flapenv/HawkmothHover-v0").unwrapped.control_model()
    lqr = controllers_registry.build("floquet_lqr", model)
    out = tmp_path / "h.gif"
    info = make_video("hawkmoth", lqr, "Floquet LQR", out, decisions=2, frames_per_decision=10, progress=False)
    with Image.open(out) as im:
        durations = []
        for i in range(im.n_frames):
            im.seek(i)
            durations.append(im.info["duration"])
    assert min(durations) >= GIF_MIN_FRAME_MS
    assert info["frames"] == len(durations) and np.isclose(info["playback_speed"], 1.0, atol=0.2)
