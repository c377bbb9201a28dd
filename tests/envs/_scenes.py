"""Hand-built CupFinder scenes for sensor tests (noise-free parameters)."""

from __future__ import annotations

import math

import numpy as np

from qorl.envs.cupfinder import CupFinderEnv, CupFinderParams, Layout
from qorl.envs.cupfinder.dynamics import param_vector, sense

#: Every source of noise switched off, so readings are exact.
EXACT = CupFinderParams(distance_noise=0.0, heading_noise=0.0, sonar_noise=0.0, camera_noise=0.0)
FAR_AWAY = np.array([2.9, 2.9])


def layout(
    obstacles: list[tuple[float, float, float, float]],
    target: tuple[float, float],
    pose: tuple[float, float, float],
) -> Layout:
    return Layout(
        obstacles=np.array(obstacles, dtype=np.float64).reshape(-1, 4),
        target=np.array(target, dtype=np.float64),
        start=np.array(pose, dtype=np.float64),
    )


def exact_env(**overrides: object) -> CupFinderEnv:
    return CupFinderEnv(params=EXACT.replace(**overrides) if overrides else EXACT)


def percept(scene: Layout, params: CupFinderParams = EXACT) -> tuple[int, int, int]:
    """(front, back, cell) sensed at the scene's start pose, with zero noise draws."""
    out = np.zeros(3, dtype=np.int64)
    noise = np.zeros((1, 6))
    sense(
        scene.start.copy(), scene.obstacles, scene.target, param_vector(params), noise, 0, True, out
    )
    return int(out[0]), int(out[1]), int(out[2])


def cup_position_for_cell(
    cell: int, x: float, y: float, params: CupFinderParams = EXACT
) -> tuple[float, float]:
    """A cup position (robot at (x, y) facing +x) in the middle of the distances at which
    the cup, on the bearing of the cell's centre column, is seen in ``cell``."""
    row, col = divmod(cell, 5)
    u = (col + 0.5) * params.image_width / 5
    bearing = math.atan((params.image_width / 2 - u) / params.focal_length)  # left positive
    hits = []
    for d in np.arange(0.31, 4.0, 0.005):
        tx, ty = x + d * math.cos(bearing), y + d * math.sin(bearing)
        if percept(layout([], (tx, ty), (x, y, 0.0)), params)[2] == cell:
            hits.append(d)
    if not hits:
        raise AssertionError(f"cell {cell} unreachable on its column's bearing")
    d = hits[len(hits) // 2]
    return x + d * math.cos(bearing), y + d * math.sin(bearing)
