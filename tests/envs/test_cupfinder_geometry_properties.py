"""Geometry kernels against naive references (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from qorl.envs.cupfinder.geometry import HIT_NONE, sweep, wedge_distance

coord = st.floats(0.4, 2.6)
angle = st.floats(-math.pi, math.pi)


def boundary_points(box: np.ndarray, n: int = 400) -> np.ndarray:
    x0, y0, x1, y1 = box
    s = np.linspace(0.0, 1.0, n)
    return np.concatenate(
        [
            np.stack([x0 + s * (x1 - x0), np.full(n, y0)], 1),
            np.stack([np.full(n, x1), y0 + s * (y1 - y0)], 1),
            np.stack([x1 - s * (x1 - x0), np.full(n, y1)], 1),
            np.stack([np.full(n, x0), y1 - s * (y1 - y0)], 1),
        ]
    )


@given(
    x=coord,
    y=coord,
    heading=angle,
    bx=st.floats(0.2, 2.5),
    by=st.floats(0.2, 2.5),
    half=st.floats(0.1, 1.2),
)
def test_wedge_distance_matches_sampled_boundary(
    x: float, y: float, heading: float, bx: float, by: float, half: float
) -> None:
    box = np.array([bx, by, bx + 0.3, by + 0.3])
    if bx - 0.05 < x < bx + 0.35 and by - 0.05 < y < by + 0.35:
        return  # the sensor inside or on the box
    walls = np.array([[0, 0, 3, 0], [3, 0, 3, 3], [3, 3, 0, 3], [0, 3, 0, 0]], dtype=float)
    pts = [boundary_points(box)]
    for ax, ay, bx2, by2 in walls:
        s = np.linspace(0, 1, 3000)
        pts.append(np.stack([ax + s * (bx2 - ax), ay + s * (by2 - ay)], 1))
    p = np.concatenate(pts) - (x, y)
    bearing = np.arctan2(p[:, 1], p[:, 0]) - heading
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    inside = np.abs(bearing) <= half
    naive = np.hypot(p[inside, 0], p[inside, 1]).min()
    exact = wedge_distance(x, y, heading, half, 3.0, box[None, :], 9.0, 9.0, 0.05, False)
    assert exact <= naive + 1e-9  # the exact minimum is never above a sampled one
    assert naive - exact < 0.01  # and the samples (<= 2 mm apart on the box) come close


@given(
    x=coord,
    y=coord,
    heading=angle,
    bx=st.floats(0.2, 2.5),
    by=st.floats(0.2, 2.5),
    length=st.floats(0.0, 0.6),
)
def test_sweep_matches_small_steps(
    x: float, y: float, heading: float, bx: float, by: float, length: float
) -> None:
    box = np.array([[bx, by, bx + 0.3, by + 0.3]])
    r = 0.1

    def clearance(px: float, py: float) -> float:
        dx = max(bx - px, 0.0, px - bx - 0.3)
        dy = max(by - py, 0.0, py - by - 0.3)
        walls = min(px, py, 3.0 - px, 3.0 - py)
        return min(math.hypot(dx, dy), walls)

    if clearance(x, y) <= r:
        return  # start pose not legal
    dx, dy = math.cos(heading), math.sin(heading)
    t, hit = sweep(x, y, dx, dy, length, 3.0, box, 9.0, 9.0, 0.05, r)
    steps = np.linspace(0.0, length, 601)
    free = [clearance(x + s * dx, y + s * dy) > r for s in steps]
    first_blocked = steps[free.index(False)] if False in free else None
    if first_blocked is None:
        assert hit == HIT_NONE and t == length
    else:
        assert hit != HIT_NONE
        assert t <= first_blocked + 1e-9
        assert first_blocked - t <= length / 600 + 1e-9
