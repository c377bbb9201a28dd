"""Drawing CupFinder: a top-down view of the arena with the camera frame inset.

``render_top_down(env)`` returns an RGB ``uint8`` image (OpenCV drawing): the arena on
the left (obstacles with their safety margin, the cup, the robot with its heading, the
camera's field of view, both sonar cones coloured by their reading), and on the right
the robot's camera frame with the 5 x 4 grid, the detected cell, and the readings.
:class:`HumanWindow` shows such images live in a pygame window; pygame is imported only
there (``pip install pygame``, the ``human`` extra).
"""

from __future__ import annotations

import math
import os
from typing import Any, Protocol

import numpy as np

from qorl._types import FloatArray, UInt8Array
from qorl.envs.cupfinder.codec import NOT_SEEN, SONAR_NAMES
from qorl.envs.cupfinder.layout import Layout
from qorl.envs.cupfinder.params import CupFinderParams


class RenderedScene(Protocol):
    """What :func:`render_top_down` reads of a :class:`~qorl.envs.cupfinder.env.CupFinderEnv`
    (a protocol, so that drawing does not import the env that calls it)."""

    @property
    def params(self) -> CupFinderParams: ...

    @property
    def perception(self) -> str: ...

    @property
    def _out(self) -> np.ndarray: ...

    @property
    def _steps(self) -> int: ...

    @property
    def _last_reward(self) -> float: ...

    @property
    def pose(self) -> FloatArray: ...

    @property
    def layout(self) -> Layout | None: ...

    def camera_frame(self) -> UInt8Array: ...


ARENA_PX = 480
PANEL_PX = 320
SONAR_COLOURS = ((60, 170, 60), (235, 150, 30), (220, 40, 40))  # far, near, bump (RGB)


def render_top_down(env: RenderedScene, frame: UInt8Array | None = None) -> UInt8Array:
    """The current state of ``env`` as an RGB image of shape (480, 800, 3)."""
    import cv2

    params = env.params
    scale = ARENA_PX / params.arena_size
    img = np.full((ARENA_PX, ARENA_PX + PANEL_PX, 3), 30, dtype=np.uint8)
    arena = img[:, :ARENA_PX]
    arena[:] = (222, 216, 200)

    def px(x: float, y: float) -> tuple[int, int]:
        return int(round(x * scale)), int(round((params.arena_size - y) * scale))

    for k in range(1, int(params.arena_size / 0.5)):
        g = int(k * 0.5 * scale)
        cv2.line(arena, (g, 0), (g, ARENA_PX), (205, 199, 184), 1)
        cv2.line(arena, (0, g), (ARENA_PX, g), (205, 199, 184), 1)
    inflated = params.inflated_radius
    layout = env.layout
    if layout is None:
        return img
    for box in layout.obstacles:
        p0 = px(box[0] - inflated, box[3] + inflated)
        p1 = px(box[2] + inflated, box[1] - inflated)
        cv2.rectangle(arena, p0, p1, (200, 190, 175), 1, lineType=cv2.LINE_AA)
        cv2.rectangle(arena, px(box[0], box[3]), px(box[2], box[1]), (70, 92, 150), -1)
    tx, ty = float(layout.target[0]), float(layout.target[1])
    cv2.circle(
        arena,
        px(tx, ty),
        max(2, int(params.target_radius * scale)),
        (240, 205, 25),
        -1,
        lineType=cv2.LINE_AA,
    )
    cv2.circle(
        arena,
        px(tx, ty),
        max(2, int(params.target_radius * scale)),
        (120, 100, 0),
        1,
        lineType=cv2.LINE_AA,
    )

    x, y, heading = (float(v) for v in env.pose)
    obs_front, obs_back, cell = (int(v) for v in env._out)
    cone = math.radians(params.sonar_cone)
    for direction, reading in ((heading, obs_front), (heading + math.pi, obs_back)):
        overlay = arena.copy()
        length = params.robot_radius + params.sonar_range
        pts = [px(x, y)]
        for k in range(13):
            a = direction - cone + 2 * cone * k / 12
            pts.append(px(x + length * math.cos(a), y + length * math.sin(a)))
        cv2.fillPoly(overlay, [np.array(pts, dtype=np.int32)], SONAR_COLOURS[reading])
        cv2.addWeighted(overlay, 0.22, arena, 0.78, 0, dst=arena)
    half_fov = math.radians(params.camera_fov) / 2
    for a in (heading - half_fov, heading + half_fov):
        cv2.line(
            arena,
            px(x, y),
            px(x + 4.5 * math.cos(a), y + 4.5 * math.sin(a)),
            (200, 160, 0),
            1,
            lineType=cv2.LINE_AA,
        )
    cv2.circle(arena, px(x, y), int(inflated * scale), (150, 150, 150), 1, lineType=cv2.LINE_AA)
    cv2.circle(
        arena, px(x, y), int(params.robot_radius * scale), (40, 40, 40), -1, lineType=cv2.LINE_AA
    )
    nose = px(
        x + params.robot_radius * math.cos(heading), y + params.robot_radius * math.sin(heading)
    )
    cv2.line(arena, px(x, y), nose, (250, 250, 250), 2, lineType=cv2.LINE_AA)
    cv2.rectangle(arena, (0, 0), (ARENA_PX - 1, ARENA_PX - 1), (90, 90, 90), 2)

    # right panel: camera frame (scaled 2x) with the vision output, the grid and readings
    cam = annotate_detection(frame if frame is not None else env.camera_frame())
    h, w = cam.shape[:2]
    zoom = (PANEL_PX - 20) / w
    big = cv2.resize(cam, (int(w * zoom), int(h * zoom)), interpolation=cv2.INTER_NEAREST)
    bh, bw = big.shape[:2]
    for c in range(1, 5):
        cv2.line(big, (int(c * bw / 5), 0), (int(c * bw / 5), bh), (255, 255, 255), 1)
    for r in range(1, 4):
        cv2.line(big, (0, int(r * bh / 4)), (bw, int(r * bh / 4)), (255, 255, 255), 1)
    if cell != NOT_SEEN:
        row, col = divmod(cell, 5)
        cv2.rectangle(
            big,
            (int(col * bw / 5), int(row * bh / 4)),
            (int((col + 1) * bw / 5), int((row + 1) * bh / 4)),
            (30, 120, 255),
            2,
        )
    panel = img[:, ARENA_PX:]
    panel[10 : 10 + bh, 10 : 10 + bw] = big
    lines = [
        f"step {env._steps}   reward {env._last_reward:+.0f}",
        f"front sonar: {SONAR_NAMES[obs_front]}",
        f"back sonar:  {SONAR_NAMES[obs_back]}",
        "cup: not seen"
        if cell == NOT_SEEN
        else f"cup: cell {cell} (row {cell // 5}, col {cell % 5})",
        f"pose: x {x:.2f} y {y:.2f} th {math.degrees(heading):+.0f}",
        f"perception: {env.perception}",
    ]
    for k, text in enumerate(lines):
        cv2.putText(
            panel,
            text,
            (12, 40 + bh + 26 * k),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (230, 230, 230),
            1,
            cv2.LINE_AA,
        )
    return img


def annotate_detection(frame: UInt8Array) -> UInt8Array:
    """A copy of ``frame`` marked as in the paper's Fig. 1b: target pixels of the densest
    cluster in blue, a small yellow cross at its centre."""
    import cv2

    from qorl.vision import colour_mask, detect_target

    out = frame.copy()
    detection = detect_target(frame)
    if detection is None:
        return out
    left, top, w, h = detection.bbox
    mask = colour_mask(frame)[top : top + h, left : left + w] > 0
    out[top : top + h, left : left + w][mask] = (40, 80, 255)
    u, v = int(detection.u), int(detection.v)
    cv2.line(out, (u - 3, v), (u + 3, v), (255, 255, 0), 1)
    cv2.line(out, (u, v - 3), (u, v + 3), (255, 255, 0), 1)
    return out


class HumanWindow:
    """A pygame window that shows RGB frames at (at most) ``fps`` frames per second."""

    def __init__(
        self, width: int, height: int, fps: int = 8, title: str = "qorl CupFinder"
    ) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the installation
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled(
                "pygame is not installed; run `pip install pygame` (or `pip install qorl[human]`)"
            ) from exc
        self._pygame: Any = pygame
        pygame.display.init()  # display only: no audio device needed
        self._screen = pygame.display.set_mode((width, height))
        pygame.display.set_caption(title)
        self._clock = pygame.time.Clock()
        self._fps = fps

    def show(self, image: UInt8Array) -> None:
        pygame = self._pygame
        pygame.event.pump()
        surface = pygame.surfarray.make_surface(np.transpose(image, (1, 0, 2)))
        self._screen.blit(surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(self._fps)

    def close(self) -> None:
        self._pygame.display.quit()
