"""Plane geometry kernels of the CupFinder world (numba, no input checking).

The world is the square ``[0, L] x [0, L]``; obstacles are axis-aligned boxes given as
rows ``(xmin, ymin, xmax, ymax)`` of a float64 array; the target is a disc. All objects
are vertical extrusions of these shapes, so every sensor reduces to 2-D geometry:

* motion: the robot centre moves along a segment. Its body (a disc) must not touch
  anything, i.e. the centre stays outside the Minkowski sum of each box with a disc of
  the robot radius (a rounded box: two expanded boxes and four corner discs) and inside
  the shrunken arena (:func:`sweep`); and the sonar facing the motion stops it when an
  object inside its cone comes within the safety margin (:func:`cone_sweep`);
* ultrasound: the distance from the sensor to the nearest object point inside a wedge
  (cone) of half-angle alpha, found exactly by clipping every edge to the wedge;
* camera: a line of sight (segment) blocked by an obstacle box.
"""

from __future__ import annotations

import math

import numba
import numpy as np

INF = np.inf

#: What stopped a motion.
HIT_NONE = 0
HIT_OBSTACLE = 1  # a wall or an obstacle
HIT_TARGET = 2


@numba.njit(cache=True)
def ray_box_interval(
    ox: float,
    oy: float,
    dx: float,
    dy: float,
    xmin: float,
    ymin: float,
    xmax: float,
    ymax: float,
) -> tuple[float, float]:
    """Slab test: the interval (t0, t1) of t with ``o + t d`` in the open box (t0 > t1: miss)."""
    t0, t1 = _slab(ox, dx, xmin, xmax, -INF, INF)
    return _slab(oy, dy, ymin, ymax, t0, t1)


@numba.njit(cache=True)
def _slab(o: float, d: float, lo: float, hi: float, t0: float, t1: float) -> tuple[float, float]:
    """(t0, t1) narrowed to the t with ``o + t d`` strictly inside (lo, hi) on one axis;
    ``(INF, -INF)`` if the ray runs parallel to the axis outside it (an empty interval
    stays empty on the next axis, as ``max(INF, .) = INF``)."""
    if d != 0.0:
        a = (lo - o) / d
        b = (hi - o) / d
        if a > b:
            a, b = b, a
        return max(t0, a), min(t1, b)
    if o <= lo or o >= hi:
        return INF, -INF
    return t0, t1


@numba.njit(cache=True)
def _box_entry(
    ox: float,
    oy: float,
    dx: float,
    dy: float,
    xmin: float,
    ymin: float,
    xmax: float,
    ymax: float,
) -> float:
    """First t >= 0 at which ``o + t d`` enters the box from outside (INF if never).

    A point already inside (only possible through rounding) is not blocked, so the robot
    can always move away.
    """
    t0, t1 = ray_box_interval(ox, oy, dx, dy, xmin, ymin, xmax, ymax)
    if t0 >= t1 or t1 <= 0.0 or t0 < -1e-9:
        return INF
    return max(t0, 0.0)


@numba.njit(cache=True)
def ray_circle_entry(
    ox: float, oy: float, dx: float, dy: float, cx: float, cy: float, r: float
) -> float:
    """First t >= 0 at which ``o + t d`` enters the disc (centre c, radius r) from outside."""
    px = ox - cx
    py = oy - cy
    a = dx * dx + dy * dy
    b = px * dx + py * dy
    c = px * px + py * py - r * r
    if b >= 0.0 or a == 0.0:  # moving away from (or tangent to) the centre
        return INF
    disc = b * b - a * c
    if disc < 0.0:
        return INF
    t = (-b - math.sqrt(disc)) / a
    if t < -1e-9:  # started inside: do not block
        return INF
    return max(t, 0.0)


@numba.njit(cache=True)
def sweep(
    x: float,
    y: float,
    dx: float,
    dy: float,
    length: float,
    arena: float,
    obstacles: np.ndarray,
    tx: float,
    ty: float,
    target_radius: float,
    inflated: float,
) -> tuple[float, int]:
    """How far the robot centre can move from (x, y) along unit (dx, dy), at most ``length``.

    Returns ``(t, hit)``: the free distance and what stops the motion first
    (``HIT_NONE``, ``HIT_OBSTACLE`` for walls and obstacles, ``HIT_TARGET``).
    """
    best = length
    hit = HIT_NONE
    lo = inflated
    hi = arena - inflated
    # walls: the centre stays in [R, L - R]^2
    if dx > 0.0:
        t = max((hi - x) / dx, 0.0)
        if t < best:
            best, hit = t, HIT_OBSTACLE
    elif dx < 0.0:
        t = max((lo - x) / dx, 0.0)
        if t < best:
            best, hit = t, HIT_OBSTACLE
    if dy > 0.0:
        t = max((hi - y) / dy, 0.0)
        if t < best:
            best, hit = t, HIT_OBSTACLE
    elif dy < 0.0:
        t = max((lo - y) / dy, 0.0)
        if t < best:
            best, hit = t, HIT_OBSTACLE
    # obstacles: Minkowski sum of the box and a disc of radius R
    for k in range(obstacles.shape[0]):
        x0 = obstacles[k, 0]
        y0 = obstacles[k, 1]
        x1 = obstacles[k, 2]
        y1 = obstacles[k, 3]
        t = _box_entry(x, y, dx, dy, x0 - inflated, y0, x1 + inflated, y1)
        t = min(t, _box_entry(x, y, dx, dy, x0, y0 - inflated, x1, y1 + inflated))
        t = min(t, ray_circle_entry(x, y, dx, dy, x0, y0, inflated))
        t = min(t, ray_circle_entry(x, y, dx, dy, x1, y0, inflated))
        t = min(t, ray_circle_entry(x, y, dx, dy, x0, y1, inflated))
        t = min(t, ray_circle_entry(x, y, dx, dy, x1, y1, inflated))
        if t < best:
            best, hit = t, HIT_OBSTACLE
    t = ray_circle_entry(x, y, dx, dy, tx, ty, target_radius + inflated)
    if t < best:
        best, hit = t, HIT_TARGET
    return best, hit


@numba.njit(cache=True)
def _clip_min_distance(
    ax: float,
    ay: float,
    bx: float,
    by: float,
    rx: float,
    ry: float,
    lx: float,
    ly: float,
) -> float:
    """Distance from the origin to segment AB clipped to the wedge between rays r and l.

    The wedge is ``{p : cross(r, p) >= 0 and cross(p, l) >= 0}`` (angle below 180 deg).
    Liang-Barsky clipping of s in [0, 1], then the closest point of the sub-segment.
    """
    s_lo = 0.0
    s_hi = 1.0
    for k in range(2):
        if k == 0:
            g0 = rx * ay - ry * ax
            g1 = rx * by - ry * bx
        else:
            g0 = ax * ly - ay * lx
            g1 = bx * ly - by * lx
        if g0 < 0.0 and g1 < 0.0:
            return INF
        if g0 < 0.0:
            s_lo = max(s_lo, g0 / (g0 - g1))
        elif g1 < 0.0:
            s_hi = min(s_hi, g0 / (g0 - g1))
    if s_lo > s_hi:
        return INF
    ex = bx - ax
    ey = by - ay
    ee = ex * ex + ey * ey
    s = 0.0 if ee == 0.0 else -(ax * ex + ay * ey) / ee
    s = min(max(s, s_lo), s_hi)
    px = ax + s * ex
    py = ay + s * ey
    return math.sqrt(px * px + py * py)


@numba.njit(cache=True)
def _scene_wedge_distance(
    x: float,
    y: float,
    rx: float,
    ry: float,
    lx: float,
    ly: float,
    arena: float,
    obstacles: np.ndarray,
) -> float:
    """Nearest wall/obstacle point inside the wedge between unit rays r and l at (x, y)."""
    # the four walls (the arena's boundary), relative to the sensor, then each obstacle
    best = _rect_distance(-x, -y, arena - x, arena - y, rx, ry, lx, ly)
    for k in range(obstacles.shape[0]):
        x0 = obstacles[k, 0] - x
        y0 = obstacles[k, 1] - y
        x1 = obstacles[k, 2] - x
        y1 = obstacles[k, 3] - y
        best = min(best, _rect_distance(x0, y0, x1, y1, rx, ry, lx, ly))
    return best


@numba.njit(cache=True)
def _rect_distance(
    x0: float, y0: float, x1: float, y1: float, rx: float, ry: float, lx: float, ly: float
) -> float:
    """Nearest point of the four edges of the rectangle (x0, y0)-(x1, y1) (relative to the
    sensor) inside the wedge between unit rays r and l."""
    best = _clip_min_distance(x0, y0, x1, y0, rx, ry, lx, ly)
    best = min(best, _clip_min_distance(x1, y0, x1, y1, rx, ry, lx, ly))
    best = min(best, _clip_min_distance(x1, y1, x0, y1, rx, ry, lx, ly))
    return min(best, _clip_min_distance(x0, y1, x0, y0, rx, ry, lx, ly))


@numba.njit(cache=True)
def wedge_distance(
    x: float,
    y: float,
    heading: float,
    half_angle: float,
    arena: float,
    obstacles: np.ndarray,
    tx: float,
    ty: float,
    target_radius: float,
    include_target: bool,
    include_scene: bool = True,
) -> float:
    """Distance from (x, y) to the nearest wall/obstacle (``include_scene``) and/or target
    (``include_target``) point inside the cone ``|bearing - heading| <= half_angle``
    (radians). INF if none.

    The nearest point of the whole scene inside the cone is also the first echo: anything
    hiding it would be nearer still.
    """
    rx = math.cos(heading - half_angle)
    ry = math.sin(heading - half_angle)
    lx = math.cos(heading + half_angle)
    ly = math.sin(heading + half_angle)
    best = INF
    if include_scene:
        best = _scene_wedge_distance(x, y, rx, ry, lx, ly, arena, obstacles)
    if include_target:
        cx = tx - x
        cy = ty - y
        dist = math.sqrt(cx * cx + cy * cy)
        inside = (rx * cy - ry * cx) >= 0.0 and (cx * ly - cy * lx) >= 0.0
        if inside:
            best = min(best, dist - target_radius)
        else:
            for k in range(2):
                ux = rx if k == 0 else lx
                uy = ry if k == 0 else ly
                s = cx * ux + cy * uy
                if s > 0.0:
                    qx = cx - s * ux
                    qy = cy - s * uy
                    d2 = qx * qx + qy * qy
                    if d2 <= target_radius * target_radius:
                        best = min(best, s - math.sqrt(target_radius * target_radius - d2))
    return best


@numba.njit(cache=True)
def segment_blocked(x0: float, y0: float, x1: float, y1: float, obstacles: np.ndarray) -> bool:
    """True if the segment from (x0, y0) to (x1, y1) passes through an obstacle box."""
    dx = x1 - x0
    dy = y1 - y0
    for k in range(obstacles.shape[0]):
        t0, t1 = ray_box_interval(
            x0, y0, dx, dy, obstacles[k, 0], obstacles[k, 1], obstacles[k, 2], obstacles[k, 3]
        )
        if t0 < t1 and t1 > 0.0 and t0 < 1.0:
            return True
    return False


#: Sub-step (metres) at which :func:`cone_sweep` samples the motion before bisecting.
CONE_SUBSTEP = 0.01


@numba.njit(cache=True)
def _wedge_along(
    x: float,
    y: float,
    dx: float,
    dy: float,
    t: float,
    at: tuple[float, float, float, np.ndarray, float, float, float, bool, bool],
) -> float:
    """:func:`wedge_distance` with the sensor moved by ``t`` along (dx, dy); ``at`` holds
    the rest of its arguments (direction, half angle, scene, what to include)."""
    direction, half_angle, arena, obstacles, tx, ty, target_radius, target, scene = at
    return wedge_distance(
        x + t * dx,
        y + t * dy,
        direction,
        half_angle,
        arena,
        obstacles,
        tx,
        ty,
        target_radius,
        target,
        scene,
    )


@numba.njit(cache=True)
def cone_sweep(
    x: float,
    y: float,
    dx: float,
    dy: float,
    length: float,
    half_angle: float,
    arena: float,
    obstacles: np.ndarray,
    tx: float,
    ty: float,
    target_radius: float,
    target: bool,
    stop_distance: float,
) -> float:
    """First distance t in [0, length] at which, moving the sensor from (x, y) along unit
    (dx, dy), something inside the cone around the motion direction is within
    ``stop_distance`` of the sensor (the scene, or only the cup if ``target``).

    Returns INF if that never happens within ``length``. The motion is sampled every
    ``CONE_SUBSTEP`` metres and the first crossing refined by bisection (to ~1e-9 m).
    """
    direction = math.atan2(dy, dx)
    scene = not target
    at = (direction, half_angle, arena, obstacles, tx, ty, target_radius, target, scene)
    if _wedge_along(x, y, dx, dy, 0.0, at) <= stop_distance:
        return 0.0
    n = int(math.ceil(length / CONE_SUBSTEP))
    lo = 0.0
    for k in range(1, n + 1):
        t = min(k * CONE_SUBSTEP, length)
        if _wedge_along(x, y, dx, dy, t, at) <= stop_distance:
            hi = t
            for _ in range(24):
                mid = 0.5 * (lo + hi)
                if _wedge_along(x, y, dx, dy, mid, at) <= stop_distance:
                    hi = mid
                else:
                    lo = mid
            return lo
        lo = t
    return INF
