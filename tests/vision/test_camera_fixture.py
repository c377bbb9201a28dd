"""CupFinder's camera perception gives the observations it gave before the robust detector.

``data/camera_perception_0.4.0.npz`` was written by :func:`record` with qorl 0.4.0 (the
pipeline before calibrated targets existed): 6 episodes of 200 random actions, and 300
frames from random poses aimed at the cup, with their observations, cells and the
pipeline's detections. The default camera perception must reproduce every one.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from qorl.envs.cupfinder import CupFinderEnv, Layout
from qorl.vision import detect_target

FIXTURE = Path(__file__).parent / "data" / "camera_perception_0.4.0.npz"


def _layouts() -> Iterator[tuple[int, Layout]]:
    rng = np.random.default_rng(7)
    for k in range(300):
        target = rng.uniform(0.6, 2.4, size=2)
        dist = rng.uniform(0.25, 2.5)
        bearing = rng.uniform(-np.pi, np.pi)
        start_xy = np.clip(target + dist * np.array([np.cos(bearing), np.sin(bearing)]), 0.2, 2.8)
        heading = np.arctan2(*(target - start_xy)[::-1]) + rng.uniform(-0.6, 0.6)
        boxes = np.zeros((0, 4)) if k % 2 else np.array([[1.3, 1.3, 1.6, 1.6]])
        yield k, Layout(obstacles=boxes, target=target, start=np.array([*start_xy, heading]))


def aimed_frames(env: CupFinderEnv) -> Iterator[np.ndarray]:
    """The fixture's 300 frames aimed at the cup (``env`` must have camera perception)."""
    for k, layout in _layouts():
        env.reset(seed=k, options={"layout": layout})
        yield env.camera_frame().copy()


def _detection(frame: np.ndarray) -> tuple[float, float, int]:
    d = detect_target(frame)
    return (-1.0, -1.0, 0) if d is None else (d.u, d.v, d.area)


def record() -> dict[str, np.ndarray]:
    """The observations, cells and detections the fixture holds, with the current code."""
    observations, cells, detections = [], [], []
    for seed in range(6):
        env = CupFinderEnv(perception="camera")
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(100 + seed)
        observations.append(obs)
        cells.append(info["cell"])
        for _ in range(200):
            obs, _, terminated, _, info = env.step(int(rng.integers(6)))
            observations.append(obs)
            cells.append(info["cell"])
            detections.append(_detection(env.camera_frame()))
            if terminated:
                obs, info = env.reset()
                observations.append(obs)
                cells.append(info["cell"])
    env = CupFinderEnv(perception="camera")
    aimed_obs, aimed_cells, aimed_dets = [], [], []
    for k, layout in _layouts():
        obs, info = env.reset(seed=k, options={"layout": layout})
        aimed_obs.append(obs)
        aimed_cells.append(info["cell"])
        aimed_dets.append(_detection(env.camera_frame()))
    return {
        "observations": np.array(observations, np.int64),
        "cells": np.array(cells, np.int64),
        "detections": np.array(detections, np.float64),
        "aimed_observations": np.array(aimed_obs, np.int64),
        "aimed_cells": np.array(aimed_cells, np.int64),
        "aimed_detections": np.array(aimed_dets, np.float64),
    }


def test_camera_perception_reproduces_the_recorded_observations() -> None:
    expected = np.load(FIXTURE)
    now = record()
    assert set(now) == set(expected.files)
    for name in expected.files:
        np.testing.assert_array_equal(now[name], expected[name], err_msg=name)
    assert int((expected["aimed_cells"] != 20).sum()) == 270  # the cup is in view
