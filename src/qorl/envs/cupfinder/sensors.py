"""Simulated sensors of the CupFinder robot (numba kernels, no input checking).

Ultrasound (paper, Sec. IV-B): the distance from the robot's *surface* to the nearest
object inside a cone of half-angle alpha (front: along the heading, back: opposite),
with multiplicative noise, quantized into

    far (> near_threshold)  |  near  |  bump (<= bump_threshold)

Camera (paper, Sec. IV-B and V): a level pinhole camera of horizontal field of view
``fov`` at height ``h`` above the floor at the robot centre. A point at forward depth
``Z`` and lateral offset ``X`` (right) and height ``z`` projects to

    u = W / 2 + f X / Z,          v = c_v + f (h - z) / Z

with ``f = (W / 2) / tan(fov / 2)`` and ``c_v`` the horizon row: the column comes from
the bearing and the row from the distance through the ground plane. The cup (a
cylinder on the floor) is seen iff at least 4 of its pixels are visible (in the frame,
not hidden by an obstacle); :func:`cup_pixels` counts them column by column exactly as
:mod:`.camera` draws them, and their centroid is what the colour pipeline measures on
the rendered frame. Gaussian noise with standard deviation ``camera_noise * |d|``
pixels is added to the centroid (it grows with distance, paper Sec. IV-B); its cell of
the regular 5 x 4 grid is the visual state (NOT_SEEN if the noise pushes it out).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from qorl.envs.cupfinder.codec import (
    GRID_COLS,
    GRID_ROWS,
    NOT_SEEN,
    SONAR_BUMP,
    SONAR_FAR,
    SONAR_NEAR,
)
from qorl.envs.cupfinder.geometry import INF, ray_box_interval, ray_circle_entry, wedge_distance

#: Fewest visible cup pixels that count as "seen" (the vision pipeline's ``min_area``).
MIN_VISIBLE_PIXELS = 4.0


@numba.njit(cache=True)
def quantize_sonar(
    reading: float, bump_threshold: float, near_threshold: float, max_range: float
) -> int:
    """The paper's three ultrasound categories of a (noisy) surface distance."""
    if reading > max_range:
        return SONAR_FAR
    if reading <= bump_threshold:
        return SONAR_BUMP
    if reading <= near_threshold:
        return SONAR_NEAR
    return SONAR_FAR


@numba.njit(cache=True)
def sonar_reading(
    x: float,
    y: float,
    direction: float,
    half_angle: float,
    robot_radius: float,
    arena: float,
    obstacles: np.ndarray,
    tx: float,
    ty: float,
    target_radius: float,
    include_target: bool,
    noise_fraction: float,
    unit_noise: float,
) -> float:
    """Noisy surface distance seen by a sonar pointing along ``direction`` (radians).

    INF if nothing is inside the cone (cannot happen inside the fenced arena).
    """
    d = (
        wedge_distance(
            x, y, direction, half_angle, arena, obstacles, tx, ty, target_radius, include_target
        )
        - robot_radius
    )
    return d * (1.0 + noise_fraction * unit_noise)


@numba.njit(cache=True)
def project_target(
    x: float,
    y: float,
    heading: float,
    tx: float,
    ty: float,
    target_radius: float,
    target_height: float,
    camera_height: float,
    focal: float,
    horizon_row: float,
    width: float,
) -> tuple[float, float, float, float]:
    """Noise-free image position ``(u, v)`` of the cup centre, its forward depth Z and distance.

    ``u``/``v`` are continuous pixel coordinates (pixel i covers [i, i + 1)).
    """
    dx = tx - x
    dy = ty - y
    c = math.cos(heading)
    s = math.sin(heading)
    z = dx * c + dy * s
    xr = dx * s - dy * c
    dist = math.sqrt(dx * dx + dy * dy)
    if z <= 1e-9:
        return np.nan, np.nan, z, dist
    z_front = z * (1.0 - target_radius / dist)
    u = 0.5 * width + focal * xr / z
    v = horizon_row + focal * (camera_height - 0.5 * target_height) / z_front
    return u, v, z, dist


@numba.njit(cache=True)
def grid_cell_of(u: float, v: float, width: float, height: float) -> int:
    """Cell ``5 * row + col`` of the 5 x 4 grid holding (u, v), NOT_SEEN outside the frame."""
    if not (u >= 0.0 and u < width and v >= 0.0 and v < height):
        return NOT_SEEN
    col = int(u * GRID_COLS / width)
    row = int(v * GRID_ROWS / height)
    if col > GRID_COLS - 1:
        col = GRID_COLS - 1
    if row > GRID_ROWS - 1:
        row = GRID_ROWS - 1
    return row * GRID_COLS + col


@numba.njit(cache=True)
def cup_pixels(
    x: float,
    y: float,
    heading: float,
    obstacles: np.ndarray,
    tx: float,
    ty: float,
    target_radius: float,
    target_height: float,
    camera_height: float,
    focal: float,
    horizon_row: float,
    width: float,
    height: float,
) -> tuple[int, float, float]:
    """``(count, u, v)``: how many pixels of the cup the camera sees and their centroid.

    One ray per image column near the cup, exactly as :mod:`.camera` draws it: the side
    of the cylinder from the floor to the rim at the entry depth, the top face from the
    rim to the far rim at the exit depth, hidden where an obstacle is nearer.
    """
    c = math.cos(heading)
    s = math.sin(heading)
    u_c, v_c, z, dist = project_target(
        x,
        y,
        heading,
        tx,
        ty,
        target_radius,
        target_height,
        camera_height,
        focal,
        horizon_row,
        width,
    )
    if z <= target_radius:
        return 0, np.nan, np.nan
    reach = 1.5 * focal * target_radius / z + 2.0
    col_lo = max(0, int(math.floor(u_c - reach)))
    col_hi = min(int(width), int(math.ceil(u_c + reach)) + 1)
    count = 0
    sum_u = 0.0
    sum_v = 0.0
    for col in range(col_lo, col_hi):
        xr = (col + 0.5 - 0.5 * width) / focal
        dx = c + xr * s  # forward component 1: ray parameter = depth
        dy = s - xr * c
        t_in = ray_circle_entry(x, y, dx, dy, tx, ty, target_radius)
        if t_in == INF:
            continue
        hidden = False
        for k in range(obstacles.shape[0]):
            t0, t1 = ray_box_interval(
                x, y, dx, dy, obstacles[k, 0], obstacles[k, 1], obstacles[k, 2], obstacles[k, 3]
            )
            if t0 < t1 and t0 > 0.0 and t0 < t_in:
                hidden = True
                break
        if hidden:
            continue
        px = x - tx
        py = y - ty
        a = dx * dx + dy * dy
        b = px * dx + py * dy
        disc = b * b - a * (px * px + py * py - target_radius * target_radius)
        t_out = (-b + math.sqrt(max(disc, 0.0))) / a
        v_bottom = horizon_row + focal * camera_height / t_in
        v_top = horizon_row + focal * (camera_height - target_height) / t_in
        if camera_height > target_height:
            v_top = horizon_row + focal * (camera_height - target_height) / t_out
        v0 = max(0, int(math.ceil(v_top - 0.5)))
        v1 = min(int(height), int(math.ceil(v_bottom - 0.5)))
        n = v1 - v0
        if n > 0:
            count += n
            sum_u += n * (col + 0.5)
            sum_v += n * 0.5 * (v0 + v1)  # mean of the pixel centres v + 0.5
    if count == 0:
        return 0, np.nan, np.nan
    return count, sum_u / count, sum_v / count


@numba.njit(cache=True)
def camera_cell(
    x: float,
    y: float,
    heading: float,
    obstacles: np.ndarray,
    tx: float,
    ty: float,
    target_radius: float,
    target_height: float,
    camera_height: float,
    focal: float,
    horizon_row: float,
    width: float,
    height: float,
    noise_px_per_m: float,
    unit_noise_u: float,
    unit_noise_v: float,
) -> int:
    """The visual state from geometry: grid cell of the (noisy) cup centroid, or NOT_SEEN."""
    count, u, v = cup_pixels(
        x,
        y,
        heading,
        obstacles,
        tx,
        ty,
        target_radius,
        target_height,
        camera_height,
        focal,
        horizon_row,
        width,
        height,
    )
    if count < MIN_VISIBLE_PIXELS:
        return NOT_SEEN
    sigma = noise_px_per_m * math.sqrt((tx - x) ** 2 + (ty - y) ** 2)
    return grid_cell_of(u + sigma * unit_noise_u, v + sigma * unit_noise_v, width, height)
