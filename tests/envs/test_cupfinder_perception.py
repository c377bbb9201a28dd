"""Geometry perception agrees with the rendered camera frame + colour pipeline."""

from __future__ import annotations

import numpy as np
import pytest

from qorl.envs.cupfinder import CupFinderEnv
from qorl.envs.cupfinder.codec import NOT_SEEN
from qorl.envs.cupfinder.sensors import cup_pixels
from qorl.vision import detect_target, frame_to_cell

from ._scenes import layout


def test_geometry_and_camera_agree_on_random_layouts() -> None:
    env = CupFinderEnv(camera_noise=0.0)
    rng = np.random.default_rng(1)
    same = total = seen = same_seen = 0
    for seed in range(150):
        env.reset(seed=seed)
        for _ in range(20):
            env.step(int(rng.integers(6)))
            geometric = int(env._out[2])
            pipeline = frame_to_cell(env.camera_frame())
            total += 1
            same += geometric == pipeline
            if geometric != NOT_SEEN or pipeline != NOT_SEEN:
                seen += 1
                same_seen += geometric == pipeline
    # measured: 2994 of 3000 (seeds 0..149), 269 of the 275 with the cup in view; both are
    # the same ray casting of the cup, and the 6 misses are cup images too small for the
    # pipeline's solid 3 x 3 core (qorl.vision.pipeline.CORE_SIZE)
    assert seen > 200  # enough frames with the cup in view to mean something
    assert same / total >= 0.95
    assert same_seen / seen >= 0.90


def test_camera_perception_env_matches_geometry_on_a_hand_built_scene() -> None:
    scene = layout([(1.4, 1.7, 1.7, 2.0)], (2.0, 1.4), (1.0, 1.5, 0.0))
    cells = []
    for perception in ("geometry", "camera"):
        env = CupFinderEnv(perception=perception, camera_noise=0.0, sonar_noise=0.0)
        obs, info = env.reset(seed=0, options={"layout": scene})
        cells.append(info["cell"])
    assert cells[0] == cells[1] != NOT_SEEN


def test_rendered_frame_shows_the_cup_where_it_is_projected() -> None:
    env = CupFinderEnv(camera_noise=0.0)
    env.reset(seed=0, options={"layout": layout([], (1.5, 1.5), (1.0, 1.5, 0.0))})
    frame = env.camera_frame()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    detection = detect_target(frame)
    assert detection is not None
    # the pipeline measures what the geometry predicts: u = 80, the centroid row of
    # cup_pixels, width 2 f r / Z = 27.7 px
    count, u, v = cup_pixels(
        1.0,
        1.5,
        0.0,
        np.zeros((0, 4)),
        1.5,
        1.5,
        0.05,
        0.1,
        0.3,
        env.params.focal_length,
        5.0,
        160.0,
        120.0,
    )
    assert detection.area == count
    assert detection.u == pytest.approx(u) == pytest.approx(80.0)
    assert detection.v == pytest.approx(v)
    assert 26 <= detection.bbox[2] <= 30
