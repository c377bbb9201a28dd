"""The colour-vision pipeline on synthetic frames: noise, lighting, distractors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from qorl.vision import (
    NOT_SEEN,
    YELLOW,
    ColourRange,
    colour_mask,
    detect_target,
    frame_to_cell,
    grid_cell,
)


def scene(
    width: int = 160, height: int = 120, cup: tuple[int, int] | None = (100, 70), size: int = 14
) -> np.ndarray:
    """A real-style frame: grey wall, brown-grey floor, a shaded yellow cup centred at ``cup``."""
    frame = np.zeros((height, width, 3), dtype=np.uint8)
    frame[: height // 3] = (200, 200, 205)
    for v in range(height // 3, height):
        shade = 90 + int(60 * (v - height // 3) / height)
        frame[v] = (shade + 20, shade + 12, shade)
    if cup is not None:
        u, v = cup
        half = size // 2
        for k in range(-half, half):
            lam = 1.0 - 0.5 * abs(k) / half
            colour = tuple(int(c * lam) for c in (240, 205, 25))
            cv2.line(frame, (u + k, v - size), (u + k, v + size - 1), colour, 1)
        cv2.ellipse(frame, (u, v - size), (half, max(2, half // 3)), 0, 0, 360, (250, 225, 90), -1)
    return frame


def test_grid_cell_by_hand() -> None:
    assert grid_cell(0.0, 0.0, 160, 120) == 0
    assert grid_cell(159.9, 119.9, 160, 120) == 19
    assert grid_cell(80.0, 60.0, 160, 120) == 12  # col 80 * 5 / 160 = 2.5 -> 2; row 2
    assert grid_cell(31.9, 29.9, 160, 120) == 0
    assert grid_cell(32.0, 30.0, 160, 120) == 6
    assert grid_cell(-0.1, 10.0, 160, 120) == NOT_SEEN
    assert grid_cell(10.0, 120.0, 160, 120) == NOT_SEEN
    assert grid_cell(320.0, 240.0, 640, 480) == 12  # any frame size


def test_clean_frame() -> None:
    frame = scene()
    detection = detect_target(frame)
    assert detection is not None
    assert abs(detection.u - 100.5) < 1.5 and abs(detection.v - 66) < 4
    assert frame_to_cell(frame) == grid_cell(detection.u, detection.v, 160, 120) == 5 * 2 + 3


def test_no_cup() -> None:
    assert frame_to_cell(scene(cup=None)) == NOT_SEEN
    assert detect_target(scene(cup=None)) is None


def test_noisy_frame() -> None:
    rng = np.random.default_rng(0)
    clean = scene()
    for sigma in (10.0, 20.0):
        noisy = np.clip(clean + rng.normal(0, sigma, clean.shape), 0, 255).astype(np.uint8)
        assert frame_to_cell(noisy) == 13
    # salt-and-pepper yellow specks on a frame without a cup are not a dense cluster
    specks = scene(cup=None)
    idx = rng.integers(0, 160 * 120, size=60)
    specks.reshape(-1, 3)[idx] = (240, 205, 25)
    assert frame_to_cell(specks) == NOT_SEEN


@pytest.mark.parametrize("gain", [0.45, 0.7, 1.3, 1.6])
def test_lighting_change(gain: float) -> None:
    lit = np.clip(scene().astype(np.float64) * gain, 0, 255).astype(np.uint8)
    assert frame_to_cell(lit) == 13


def test_warm_and_cool_colour_casts() -> None:
    base = scene().astype(np.float64)
    for cast in ((1.15, 1.0, 0.8), (0.85, 0.95, 1.2)):
        tinted = np.clip(base * np.array(cast), 0, 255).astype(np.uint8)
        assert frame_to_cell(tinted) == 13
        # the grey floor and wall stay out of the mask even when tinted
        mask = colour_mask(tinted)
        assert mask[:40].sum() == 0 and mask[100:, :60].sum() == 0


def test_distractor_colours() -> None:
    frame = scene(cup=(30, 95))
    cv2.rectangle(frame, (90, 50), (120, 80), (255, 128, 0), -1)  # orange
    cv2.rectangle(frame, (125, 20), (155, 45), (220, 30, 30), -1)  # red
    cv2.circle(frame, (70, 40), 12, (60, 200, 60), -1)  # green
    cv2.circle(frame, (130, 100), 10, (40, 60, 220), -1)  # blue
    cv2.rectangle(frame, (60, 90), (75, 105), (170, 255, 0), -1)  # yellow-green
    assert frame_to_cell(frame) == grid_cell(30.5, 91.0, 160, 120) == 15


def test_densest_cluster_wins() -> None:
    frame = scene(cup=(120, 40), size=16)
    # a smaller yellow blob elsewhere and a large but sparse yellow lattice
    cv2.circle(frame, (30, 90), 4, (240, 205, 25), -1)
    for u in range(40, 80, 3):
        for v in range(60, 110, 3):
            frame[v, u] = (240, 205, 25)
    detection = detect_target(frame)
    assert detection is not None
    assert abs(detection.u - 120.5) < 2 and detection.fill > 0.5
    assert frame_to_cell(frame) == grid_cell(detection.u, detection.v, 160, 120)


def test_works_on_a_large_frame() -> None:
    big = cv2.resize(scene(), (640, 480), interpolation=cv2.INTER_LINEAR)
    assert frame_to_cell(big) == 13


def test_colour_range_and_frame_validation() -> None:
    with pytest.raises(ValueError, match="hue_min"):
        ColourRange(hue_min=200)
    with pytest.raises(ValueError, match="shape"):
        frame_to_cell(np.zeros((10, 10), dtype=np.uint8))
    with pytest.raises(ValueError, match="dtype"):
        frame_to_cell(np.zeros((10, 10, 3), dtype=np.float32))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="min_area"):
        detect_target(scene(), min_area=0)
    # a hue range that wraps around red finds a red target
    red = ColourRange(hue_min=170, hue_max=8)
    frame = scene(cup=None)
    cv2.circle(frame, (20, 20), 6, (230, 20, 20), -1)
    assert frame_to_cell(frame, red) == 0
    assert frame_to_cell(frame, YELLOW) == NOT_SEEN


def test_simulator_frame_under_noise_dim_light_and_distractors() -> None:
    """The env's own camera frame (cup 0.5 m straight ahead: cell 12), degraded as a real
    camera frame would be, still gives cell 12; with the cup hidden, the distractors alone
    give NOT_SEEN."""
    from qorl.envs.cupfinder import CupFinderEnv, Layout

    def frame_with(target: tuple[float, float]) -> np.ndarray:
        env = CupFinderEnv()
        scene = Layout(
            obstacles=np.zeros((0, 4)), target=np.array(target), start=np.array([1.0, 1.5, 0.0])
        )
        env.reset(seed=0, options={"layout": scene})
        return env.camera_frame()

    rng = np.random.default_rng(5)

    def degrade(frame: np.ndarray) -> np.ndarray:
        out = frame.astype(np.float64) * 0.6 + rng.normal(0.0, 12.0, frame.shape)  # dim and noisy
        out = np.clip(out, 0, 255).astype(np.uint8)
        cv2.rectangle(out, (5, 70), (30, 100), (255, 128, 0), -1)  # orange box
        cv2.circle(out, (140, 90), 9, (170, 255, 0), -1)  # yellow-green ball
        cv2.rectangle(out, (120, 20), (150, 40), (220, 30, 30), -1)  # red sign
        return out

    clean = frame_with((1.5, 1.5))
    assert frame_to_cell(clean) == 12
    assert frame_to_cell(degrade(clean)) == 12
    behind = frame_with((0.5, 1.5))  # the cup behind the robot
    assert frame_to_cell(behind) == NOT_SEEN
    assert frame_to_cell(degrade(behind)) == NOT_SEEN


def test_noise_alone_is_never_a_target() -> None:
    """Frames without a cup stay NOT_SEEN under heavy pixel noise, also dimmed: on the
    simulator's beige floor (hue close to yellow) noise makes yellow speckle clusters of a
    few pixels that pass the area and fill tests; the solid 3 x 3 core rejects them."""
    from qorl.envs.cupfinder import CupFinderEnv, Layout

    env = CupFinderEnv()
    rng = np.random.default_rng(11)
    frames = [scene(cup=None)]
    for heading in np.linspace(-np.pi, np.pi, 12, endpoint=False):
        # the cup far behind the robot: frames of floor, walls and obstacles only
        start = np.array([2.0, 1.5, heading])
        target = np.array([2.0 - 0.8 * np.cos(heading), 1.5 - 0.8 * np.sin(heading)])
        boxes = np.array([[0.6, 0.4, 0.9, 0.7], [0.5, 2.2, 0.8, 2.5]])
        env.reset(seed=0, options={"layout": Layout(obstacles=boxes, target=target, start=start)})
        frames.append(env.camera_frame())
    raw_speckle = 0
    for frame in frames:
        assert frame_to_cell(frame) == NOT_SEEN
        for gain, sigma in ((1.0, 20.0), (0.6, 12.0), (0.45, 10.0)):
            noisy = np.clip(frame * gain + rng.normal(0.0, sigma, frame.shape), 0, 255).astype(
                np.uint8
            )
            assert frame_to_cell(noisy) == NOT_SEEN
            raw_speckle += int(colour_mask(noisy).sum() > 0)
    assert raw_speckle > len(frames)  # the noise does make target-coloured pixels


def test_a_cluster_without_a_solid_core_is_not_a_target() -> None:
    frame = scene(cup=None)
    frame[60:62, 50:80] = (240, 205, 25)  # a 2-pixel-high yellow bar: dense, but no 3 x 3 block
    assert frame_to_cell(frame) == NOT_SEEN
    frame[60:63, 50:53] = (240, 205, 25)  # one 3 x 3 block makes the whole bar the target
    detection = detect_target(frame)
    assert detection is not None and detection.area == 2 * 30 + 3
    assert frame_to_cell(frame) == grid_cell(detection.u, detection.v, 160, 120)
