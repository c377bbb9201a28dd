"""Synthetic first-person camera frame of the CupFinder robot (numba ray caster).

The camera is the level pinhole camera of :mod:`.sensors` (horizontal field of view
``camera_fov``, focal length f, horizon row c_v, height h). Every object is a vertical
extrusion of a 2-D shape (walls and obstacles of height ``obstacle_height`` > h, the
cup a cylinder), so one ray per image column gives the whole column exactly: a surface
at depth Z spans the rows ``c_v + f (h - z_top) / Z`` to ``c_v + f h / Z``, the floor
below it is the ground plane ``Z = f h / (v - c_v)`` (a 0.5 m checkerboard), and the
sky above it. The cup's top face, seen from above, spans the rows between its far and
near rim. The frame is RGB ``uint8`` of shape ``(image_height, image_width, 3)``;
the cup is yellow, nothing else in the scene has a yellow hue.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from qorl._types import UInt8Array
from qorl.envs.cupfinder.dynamics import (
    P_ARENA,
    P_CAM_H,
    P_FOCAL,
    P_HEIGHT,
    P_HORIZON,
    P_OBST_H,
    P_TARGET_H,
    P_TARGET_R,
    P_WIDTH,
)
from qorl.envs.cupfinder.geometry import INF, ray_box_interval, ray_circle_entry
from qorl.envs.cupfinder.params import CupFinderParams
from qorl.vision.colour import YELLOW
from qorl.vision.target import SizeModel, VisionTarget

SKY = (46, 50, 60)
WALL = (205, 205, 212)
OBSTACLE = (70, 92, 150)
FLOOR_A = (150, 142, 128)
FLOOR_B = (126, 119, 108)
CUP = (240, 205, 25)
CUP_TOP = (250, 228, 110)


@numba.njit(cache=True)
def render_frame(
    pose: np.ndarray, obstacles: np.ndarray, target: np.ndarray, p: np.ndarray, out: np.ndarray
) -> None:
    """Draw the robot's camera view at ``pose`` into ``out`` (H x W x 3 uint8)."""
    height = out.shape[0]
    width = out.shape[1]
    x = pose[0]
    y = pose[1]
    c = math.cos(pose[2])
    s = math.sin(pose[2])
    f = p[P_FOCAL] * width / p[P_WIDTH]  # allow rendering at another resolution
    cv = p[P_HORIZON] * height / p[P_HEIGHT]
    cam_h = p[P_CAM_H]
    arena = p[P_ARENA]
    top_h = p[P_OBST_H]
    tx = target[0]
    ty = target[1]
    rt = p[P_TARGET_R]
    cup_h = p[P_TARGET_H]
    for u in range(width):
        xr = (u + 0.5 - 0.5 * width) / f
        dx = c + xr * s  # forward component 1: ray parameter = depth
        dy = s - xr * c
        # fence: exit of the arena square
        t_solid = INF
        x_face = False
        if dx > 0.0:
            t_solid = (arena - x) / dx
            x_face = True
        elif dx < 0.0:
            t_solid = -x / dx
            x_face = True
        if dy > 0.0:
            t = (arena - y) / dy
            if t < t_solid:
                t_solid = t
                x_face = False
        elif dy < 0.0:
            t = -y / dy
            if t < t_solid:
                t_solid = t
                x_face = False
        is_obstacle = False
        for k in range(obstacles.shape[0]):
            t0, t1 = ray_box_interval(
                x, y, dx, dy, obstacles[k, 0], obstacles[k, 1], obstacles[k, 2], obstacles[k, 3]
            )
            if t0 < t1 and t0 > 0.0 and t0 < t_solid:
                t_solid = t0
                is_obstacle = True
                hx = x + t0 * dx
                x_face = abs(hx - obstacles[k, 0]) < 1e-9 or abs(hx - obstacles[k, 2]) < 1e-9
        t_cup = ray_circle_entry(x, y, dx, dy, tx, ty, rt)
        shade = (0.8 if x_face else 1.0) / (1.0 + 0.12 * t_solid)
        v_top = cv + f * (cam_h - top_h) / t_solid
        v_base = cv + f * cam_h / t_solid
        for v in range(height):
            vc = v + 0.5
            if vc < v_top:
                for ch in range(3):
                    out[v, u, ch] = SKY[ch]
            elif vc < v_base:
                for ch in range(3):
                    base = OBSTACLE[ch] if is_obstacle else WALL[ch]
                    out[v, u, ch] = min(255, int(base * (0.45 + 0.55 * shade * 1.1)))
            else:
                zg = f * cam_h / (vc - cv)
                gx = x + zg * dx
                gy = y + zg * dy
                tile = (int(math.floor(gx / 0.5)) + int(math.floor(gy / 0.5))) % 2
                fog = 1.0 / (1.0 + 0.06 * zg)
                for ch in range(3):
                    base = FLOOR_A[ch] if tile == 0 else FLOOR_B[ch]
                    out[v, u, ch] = int(base * (0.6 + 0.4 * fog))
        if t_cup < t_solid:
            # cylinder side: Lambert shading against light from the camera
            hx = x + t_cup * dx - tx
            hy = y + t_cup * dy - ty
            norm = math.sqrt(dx * dx + dy * dy)
            lam = -(hx * dx + hy * dy) / (rt * norm)
            lam = min(max(lam, 0.0), 1.0)
            k_shade = 0.55 + 0.45 * lam
            vt = cv + f * (cam_h - cup_h) / t_cup
            vb = cv + f * cam_h / t_cup
            v0 = max(0, int(math.ceil(vt - 0.5)))
            v1 = min(height, int(math.ceil(vb - 0.5)))
            for v in range(v0, v1):
                for ch in range(3):
                    out[v, u, ch] = int(CUP[ch] * k_shade)
            # top face (the camera looks down on it): the chord from entry to exit depth
            px = x - tx
            py = y - ty
            a = dx * dx + dy * dy
            b = px * dx + py * dy
            disc = b * b - a * (px * px + py * py - rt * rt)
            t_out = (-b + math.sqrt(max(disc, 0.0))) / a
            if cam_h > cup_h:
                vf = cv + f * (cam_h - cup_h) / t_out
                v0 = max(0, int(math.ceil(vf - 0.5)))
                v1 = min(height, int(math.ceil(vt - 0.5)))
                for v in range(v0, v1):
                    for ch in range(3):
                        out[v, u, ch] = CUP_TOP[ch]


def camera_frame(
    pose: np.ndarray,
    obstacles: np.ndarray,
    target: np.ndarray,
    p: np.ndarray,
    out: UInt8Array | None = None,
) -> UInt8Array:
    """The camera frame at ``pose`` (allocated unless ``out`` is given)."""
    if out is None:
        out = np.zeros((int(p[P_HEIGHT]), int(p[P_WIDTH]), 3), dtype=np.uint8)
    render_frame(pose, obstacles, target, p, out)
    return out


def vision_target(params: CupFinderParams) -> VisionTarget:
    """The robust detector's target for this camera (:mod:`qorl.vision.target`).

    The cup's yellow, the default rules, and the size per row of a level camera:
    horizon ``camera_horizon_row / image_height``, width per row
    ``2 * target_radius / camera_height``.
    """
    return VisionTarget(
        colour=YELLOW,
        size=SizeModel(
            horizon=params.camera_horizon_row / params.image_height,
            width_per_row=2.0 * params.target_radius / params.camera_height,
        ),
    )
