"""Simulated sensors of the CupFinder robot (numba kernels, no input checking).

Ultrasound (paper, Sec. IV-B): the distance from the robot's *surface* to the nearest
object inside a cone of half-angle alpha (front: along the heading, back: opposite),
with multiplicative noise, quantized into

    far (> near_threshold)  |  near  |  bump (<= bump_threshold)

Camera (paper, Sec. IV-B and V): a level pinhole camera of horizontal field of view
``fov`` at height ``h`` above the floor at the robot centre. The target's centre in
camera coordinates, forward ``Z = d . heading`` and right ``X``, projects to

    u = W / 2 + f X / Z,          v = c_v + f (h - h_cup / 2) / Z_front

with ``f = (W / 2) / tan(fov / 2)``, ``c_v`` the horizon row, and ``Z_front`` the depth
of the cup's visible front surface (``Z (1 - r_cup / |d|)``): the column comes from
the bearing and the row from the distance through the ground plane. Gaussian noise
with standard deviation ``camera_noise * |d|`` pixels is added to (u, v): it grows with
distance. The target is seen iff the noisy centre is inside the frame, the cup is in
front of the camera, and the line of sight to its centre crosses no obstacle. The
centre's cell of the regular 5 x 4 grid is the visual state.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from qorl.envs.cupfinder.geometry import segment_blocked, wedge_distance

NOT_SEEN = 20
SONAR_FAR = 0
SONAR_NEAR = 1
SONAR_BUMP = 2


@numba.njit(cache=True)
def quantize_sonar(reading: float, bump_threshold: float, near_threshold: float,
                   max_range: float) -> int:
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
    x: float, y: float, direction: float, half_angle: float, robot_radius: float,
    arena: float, obstacles: np.ndarray, tx: float, ty: float, target_radius: float,
    include_target: bool, noise_fraction: float, unit_noise: float,
) -> float:
    """Noisy surface distance seen by a sonar pointing along ``direction`` (radians).

    INF if nothing is inside the cone (cannot happen inside the fenced arena).
    """
    d = wedge_distance(x, y, direction, half_angle, arena, obstacles,
                       tx, ty, target_radius, include_target) - robot_radius
    return d * (1.0 + noise_fraction * unit_noise)


@numba.njit(cache=True)
def project_target(
    x: float, y: float, heading: float, tx: float, ty: float, target_radius: float,
    target_height: float, camera_height: float, focal: float, horizon_row: float,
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
    col = int(u * 5.0 / width)
    row = int(v * 4.0 / height)
    if col > 4:
        col = 4
    if row > 3:
        row = 3
    return row * 5 + col


@numba.njit(cache=True)
def camera_cell(
    x: float, y: float, heading: float, obstacles: np.ndarray,
    tx: float, ty: float, target_radius: float, target_height: float,
    camera_height: float, focal: float, horizon_row: float, width: float, height: float,
    noise_px_per_m: float, unit_noise_u: float, unit_noise_v: float,
) -> int:
    """The visual state from geometry: grid cell of the (noisy) cup centre, or NOT_SEEN."""
    u, v, z, dist = project_target(x, y, heading, tx, ty, target_radius, target_height,
                                   camera_height, focal, horizon_row, width)
    if z <= 1e-9:
        return NOT_SEEN
    if segment_blocked(x, y, tx, ty, obstacles):
        return NOT_SEEN
    sigma = noise_px_per_m * dist
    return grid_cell_of(u + sigma * unit_noise_u, v + sigma * unit_noise_v, width, height)
