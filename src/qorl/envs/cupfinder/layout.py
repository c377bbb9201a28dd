"""Random, solvable CupFinder layouts (paper, Sec. V: "randomly placed robot starting
positions, target positions, and several obstacles").

A layout is drawn from a :class:`numpy.random.Generator` by rejection:

1. ``n_obstacles`` axis-aligned squares, uniformly inside the arena, not overlapping;
2. the cup centre uniformly in the arena, outside every obstacle;
3. the robot centre uniformly among positions that keep the safety margin (plus a small
   slack) to walls, obstacles and the cup, at least ``min_start_distance`` from the cup;
   the heading uniform in [-pi, pi);
4. the layout is kept only if it is *solvable*: on a 2 cm occupancy grid of the robot
   centre's free space (walls and obstacles inflated by robot radius + margin), a
   4-connected path leads from the start to a cell touching the cup's contact circle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from qorl._types import FloatArray
from qorl.envs.cupfinder.params import CupFinderParams

#: Resolution of the solvability grid (metres).
GRID_RESOLUTION = 0.02
#: Extra clearance of the start position beyond the margin, so the grid cell is free too.
START_SLACK = 0.03
MAX_TRIES = 10_000


@dataclass(frozen=True)
class Layout:
    """One episode's world: obstacles, cup and the robot's start pose."""

    obstacles: FloatArray
    """``(n, 4)`` boxes ``(xmin, ymin, xmax, ymax)``."""
    target: FloatArray
    """``(2,)`` cup centre."""
    start: FloatArray
    """``(3,)`` robot pose ``(x, y, heading)``."""


@numba.njit(cache=True)
def box_distance(px: float, py: float, obstacles: np.ndarray, k: int) -> float:
    """Euclidean distance from a point to box k (0 inside)."""
    dx = max(obstacles[k, 0] - px, 0.0, px - obstacles[k, 2])
    dy = max(obstacles[k, 1] - py, 0.0, py - obstacles[k, 3])
    return math.sqrt(dx * dx + dy * dy)


@numba.njit(cache=True)
def target_reachable(
    sx: float,
    sy: float,
    arena: float,
    obstacles: np.ndarray,
    tx: float,
    ty: float,
    target_radius: float,
    inflated: float,
    resolution: float,
) -> bool:
    """Flood fill of the free-space grid from the start cell; True if it meets the cup."""
    n = int(arena / resolution)
    free = np.zeros((n, n), dtype=np.bool_)
    goal = np.zeros((n, n), dtype=np.bool_)
    contact = target_radius + inflated
    for i in range(n):
        px = (i + 0.5) * resolution
        for j in range(n):
            py = (j + 0.5) * resolution
            if px < inflated or px > arena - inflated or py < inflated or py > arena - inflated:
                continue
            ok = True
            for k in range(obstacles.shape[0]):
                if box_distance(px, py, obstacles, k) < inflated:
                    ok = False
                    break
            if not ok:
                continue
            dt = math.sqrt((px - tx) ** 2 + (py - ty) ** 2)
            if dt < contact:
                continue
            free[i, j] = True
            if dt < contact + 1.5 * resolution:
                goal[i, j] = True
    si = min(max(int(sx / resolution), 0), n - 1)
    sj = min(max(int(sy / resolution), 0), n - 1)
    if not free[si, sj]:
        return False
    seen = np.zeros((n, n), dtype=np.bool_)
    queue = np.empty(n * n, dtype=np.int64)
    head = 0
    tail = 0
    queue[tail] = si * n + sj
    tail += 1
    seen[si, sj] = True
    while head < tail:
        c = queue[head]
        head += 1
        i = c // n
        j = c % n
        if goal[i, j]:
            return True
        for m in range(4):
            ni = i + (1 if m == 0 else -1 if m == 1 else 0)
            nj = j + (1 if m == 2 else -1 if m == 3 else 0)
            if 0 <= ni < n and 0 <= nj < n and free[ni, nj] and not seen[ni, nj]:
                seen[ni, nj] = True
                queue[tail] = ni * n + nj
                tail += 1
    return False


def _clearance(px: float, py: float, obstacles: FloatArray) -> float:
    if obstacles.shape[0] == 0:
        return math.inf
    dx = np.maximum(np.maximum(obstacles[:, 0] - px, 0.0), px - obstacles[:, 2])
    dy = np.maximum(np.maximum(obstacles[:, 1] - py, 0.0), py - obstacles[:, 3])
    return float(np.sqrt(dx * dx + dy * dy).min())


def sample_layout(rng: np.random.Generator, params: CupFinderParams) -> Layout:
    """Draw a random solvable layout (see the module docstring) using only ``rng``."""
    L = params.arena_size
    s = params.obstacle_size
    R = params.inflated_radius
    rt = params.target_radius
    for _ in range(MAX_TRIES):
        boxes: list[tuple[float, float, float, float]] = []
        for _ in range(MAX_TRIES):
            if len(boxes) == params.n_obstacles:
                break
            cx, cy = rng.uniform(s / 2, L - s / 2, size=2)
            box = (cx - s / 2, cy - s / 2, cx + s / 2, cy + s / 2)
            if all(
                box[0] >= b[2] or box[2] <= b[0] or box[1] >= b[3] or box[3] <= b[1] for b in boxes
            ):
                boxes.append(box)
        if len(boxes) < params.n_obstacles:
            continue
        obstacles = np.array(boxes, dtype=np.float64).reshape(-1, 4)
        tx, ty = rng.uniform(rt, L - rt, size=2)
        if _clearance(tx, ty, obstacles) < rt:
            continue
        lo = R + START_SLACK
        sx, sy = rng.uniform(lo, L - lo, size=2)
        heading = rng.uniform(-math.pi, math.pi)
        if _clearance(sx, sy, obstacles) < lo:
            continue
        if math.hypot(sx - tx, sy - ty) < max(params.min_start_distance, R + rt + START_SLACK):
            continue
        if not target_reachable(sx, sy, L, obstacles, tx, ty, rt, R, GRID_RESOLUTION):
            continue
        return Layout(
            obstacles=obstacles, target=np.array([tx, ty]), start=np.array([sx, sy, heading])
        )
    raise RuntimeError(f"no solvable layout found in {MAX_TRIES} tries; check the parameters")
