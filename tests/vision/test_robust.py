"""The robust detector's rules on hand-made frames, and on CupFinder's rendered frames."""

from __future__ import annotations

import numpy as np
import pytest

from qorl.vision import (
    NOT_SEEN,
    YELLOW,
    ConsecutiveFilter,
    DetectionRules,
    SizeModel,
    TargetDetection,
    VisionTarget,
    detect_robust,
    detect_target,
    frame_to_cell,
    robust_cell,
)
from qorl.vision.robust import plausible

CUP = (240, 205, 25)
SIZE = SizeModel(horizon=0.1, width_per_row=0.3)
SIZED = VisionTarget(size=SIZE)
PLAIN = VisionTarget()


def blank(width: int = 160, height: int = 120) -> np.ndarray:
    frame = np.zeros((height, width, 3), dtype=np.uint8)
    frame[:] = (110, 110, 120)
    return frame


def block(frame: np.ndarray, left: int, top: int, w: int, h: int) -> np.ndarray:
    frame[top : top + h, left : left + w] = CUP
    return frame


def right_size(bottom: int, height: int = 120) -> int:
    """The width SIZE expects of a blob whose bottom edge is at row ``bottom``."""
    return round(SIZE.width_per_row * (bottom / height - SIZE.horizon) * height)


def test_a_filled_block_of_the_right_size_is_the_target() -> None:
    w = right_size(90)  # 0.3 * (0.75 - 0.1) * 120 = 23.4 -> 23
    frame = block(blank(), 60, 90 - w, w, w)
    detection = detect_robust(frame, SIZED)
    assert detection is not None and detection.bbox == (60, 90 - w, w, w)
    assert robust_cell(frame, SIZED) == frame_to_cell(frame)


def test_fill_rule_rejects_a_sparse_cluster() -> None:
    frame = blank()
    frame[40:70, 40:70] = CUP
    frame[43:67, 43:67] = (110, 110, 120)  # a hollow square: a 3-pixel frame, fill 0.36
    assert detect_target(frame) is not None  # the paper's rule (fill >= 0.3) takes it
    assert detect_robust(frame, PLAIN) is None
    assert detect_robust(frame, VisionTarget(rules=DetectionRules(min_fill=0.3))) is not None


def test_aspect_rule_rejects_a_bar() -> None:
    frame = block(blank(), 30, 50, 60, 6)  # 10:1
    assert detect_target(frame) is not None
    assert detect_robust(frame, PLAIN) is None
    tall = block(blank(), 30, 20, 6, 60)  # 1:10
    assert detect_robust(tall, PLAIN) is None
    # a bar clipped by the image edge is not judged by its aspect
    clipped = block(blank(), 0, 50, 60, 6)
    assert detect_robust(clipped, PLAIN) is not None


def test_position_rule_rejects_a_blob_above_the_horizon() -> None:
    frame = block(blank(), 60, 2, 8, 8)  # bottom at row 10 < horizon row 12
    assert detect_robust(frame, PLAIN) is not None
    assert detect_robust(frame, SIZED) is None


@pytest.mark.parametrize("scale, seen", [(0.5, False), (0.85, True), (1.2, True), (1.6, False)])
def test_size_rule_bounds_the_width_per_row(scale: float, seen: bool) -> None:
    w = round(right_size(100) * scale)
    frame = block(blank(), 60, 100 - w, w, w)
    assert (detect_robust(frame, SIZED) is not None) is seen


def _plausible(left: int, top: int, w: int, h: int, area: int) -> bool:
    stats = np.array([[left, top, w, h, area]], dtype=np.int64)
    return bool(plausible(stats, 160, 120, DetectionRules(), SIZE)[0])


def test_clipped_blobs() -> None:
    w = right_size(100)
    # clipped at the left edge: narrower than expected is fine, wider is not
    assert _plausible(0, 100 - w, w // 3, w, w // 3 * w)
    assert not _plausible(0, 100 - w, 2 * w, w, 2 * w * w)
    # clipped at the bottom: a cup whose bottom is just below the last row passes
    last = right_size(120)
    assert _plausible(50, 120 - last, last, last, last * last)
    # ... one too narrow for any bottom below the frame does not
    assert not _plausible(50, 90, last // 3, 30, 30 * (last // 3))
    # ... nor a wide region running off the bottom from high up (a shirt, a sofa)
    assert not _plausible(20, 60, 110, 60, 110 * 60)


def test_the_largest_plausible_blob_wins_over_a_larger_implausible_one() -> None:
    frame = block(blank(), 5, 20, 100, 10)  # a big bar
    w = right_size(110)
    frame = block(frame, 120, 110 - w, w, w)
    detection = detect_robust(frame, SIZED)
    assert detection is not None and detection.bbox[0] == 120
    big = detect_target(frame)
    assert big is not None and big.bbox[0] == 5


def test_consecutive_filter() -> None:
    def at(u: float) -> TargetDetection:
        return TargetDetection(u=u, v=60.0, area=50, bbox=(0, 0, 7, 7), fill=1.0)

    assert ConsecutiveFilter(frame_width=160).max_jump == 0.5  # one turn: <= 0.47 measured
    f = ConsecutiveFilter(frame_width=160, max_jump=0.25)
    assert f.update(at(50.0)) is None  # no previous frame
    assert f.update(at(60.0)) == at(60.0)  # within 0.25 * 160 = 40 pixels
    assert f.update(at(120.0)) is None  # jumped 60 pixels
    assert f.update(None) is None
    assert f.update(at(120.0)) is None  # the previous frame had none
    assert f.update(at(121.0)) == at(121.0)
    f.reset()
    assert f.update(at(121.0)) is None
    with pytest.raises(ValueError, match="frame_width"):
        ConsecutiveFilter(frame_width=0)
    with pytest.raises(ValueError, match="max_jump"):
        ConsecutiveFilter(frame_width=160, max_jump=0.0)


def test_robust_detector_validates_its_input() -> None:
    with pytest.raises(ValueError, match="VisionTarget"):
        detect_robust(blank(), YELLOW)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shape"):
        detect_robust(np.zeros((4, 4), np.uint8), PLAIN)


def test_rendered_cupfinder_frames_keep_their_cells() -> None:
    """On CupFinder's rendered frames the robust detector with the camera's own target
    (colour, and the size per row from the camera geometry) gives the paper pipeline's
    cell: the fixture's 300 frames aimed at the cup (272 show it). The 5 it rejects are
    far cups cut by an obstacle's edge, too narrow for their row."""
    from tests.vision.test_camera_fixture import aimed_frames

    from qorl.envs.cupfinder import CupFinderEnv
    from qorl.envs.cupfinder.camera import vision_target

    env = CupFinderEnv(perception="camera")
    target = vision_target(env.params)
    seen = same = 0
    for frame in aimed_frames(env):
        cell = frame_to_cell(frame)
        seen += cell != NOT_SEEN
        same += robust_cell(frame, target) == cell
    assert seen == 272
    assert same >= 295  # measured: 295 of 300
