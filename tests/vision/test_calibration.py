"""Calibration from marked frames: good samples, each refusal, the target file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from qorl.vision import (
    NOT_SEEN,
    DetectionRules,
    SizeModel,
    VisionTarget,
    box_mask,
    calibrate,
    colour_mask,
    read_target,
    robust_cell,
    write_target,
)
from qorl.vision.target import TARGET_VERSION

RED = (200, 30, 30)
HORIZON = 0.1  # of the image height
WIDTH_PER_ROW = 0.3


def room(width: int = 160, height: int = 120, seed: int = 0) -> np.ndarray:
    """A grey-blue wall over a brown floor, with camera noise."""
    rng = np.random.default_rng(seed)
    frame = np.zeros((height, width, 3), dtype=np.float64)
    frame[: height // 3] = (170, 175, 190)
    frame[height // 3 :] = (120, 100, 80)
    frame += rng.normal(0.0, 4.0, frame.shape)
    return np.clip(frame, 0, 255).astype(np.uint8)


def with_cup(
    frame: np.ndarray, u: int, bottom: int, colour: tuple[int, int, int] = RED
) -> tuple[np.ndarray, np.ndarray]:
    """The frame with a shaded cup whose bottom row is ``bottom``, sized by the size model."""
    height = frame.shape[0]
    width = max(3, round(WIDTH_PER_ROW * (bottom / height - HORIZON) * height))
    tall = max(3, round(width * 1.1))
    out = frame.copy()
    mask = np.zeros(frame.shape[:2], dtype=np.uint8)
    left = u - width // 2
    for k in range(width):
        lam = 0.6 + 0.4 * np.sin(np.pi * (k + 0.5) / width)
        out[bottom - tall : bottom, left + k] = tuple(int(c * lam) for c in colour)
    mask[bottom - tall : bottom, left : left + width] = 255
    return out, mask


def samples() -> tuple[list[np.ndarray], list[np.ndarray]]:
    frames, masks = [], []
    for k, (u, bottom) in enumerate(((40, 60), (110, 80), (70, 105))):
        frame, mask = with_cup(room(seed=k), u, bottom)
        frames.append(frame)
        masks.append(mask)
    return frames, masks


def test_good_samples_give_a_range_around_the_target_and_its_size() -> None:
    frames, masks = samples()
    target = calibrate(frames, masks, size=True)
    c = target.colour
    assert c.hue_min > c.hue_max  # red wraps through hue 0
    assert c.hue_min >= 165 and c.hue_max <= 12
    assert 100 <= c.sat_min <= 230 and c.val_min >= 40
    assert target.samples["frames"] == 3 and target.samples["target_in_range"] > 0.9
    assert target.samples["background_cover"] < 0.01
    assert target.size is not None
    assert abs(target.size.width_per_row - WIDTH_PER_ROW) < 0.03
    assert abs(target.size.horizon - HORIZON) < 0.03
    # the target in a new frame is found in its cell; the wall and floor are not target
    frame, _ = with_cup(room(seed=9), 130, 95)
    assert robust_cell(frame, target) == 5 * 2 + 4  # centroid near (130, 84)
    assert robust_cell(room(seed=9), target) == NOT_SEEN
    assert colour_mask(room(seed=9), c).sum() == 0


def test_horizon_given_fits_the_size_from_one_frame() -> None:
    frames, masks = samples()
    target = calibrate(frames[:1], masks[:1], horizon=HORIZON)
    assert target.size is not None and target.size.horizon == HORIZON
    assert abs(target.size.width_per_row - WIDTH_PER_ROW) < 0.03


def test_a_frame_without_the_target_is_refused() -> None:
    frames, masks = samples()
    masks[1] = np.zeros_like(masks[1])
    with pytest.raises(ValueError, match=r"^frame 1: target not visible \(0 marked pixels"):
        calibrate(frames, masks)


def test_a_grey_target_is_refused() -> None:
    frame, mask = with_cup(room(), 80, 90, colour=(128, 128, 128))
    with pytest.raises(ValueError, match="grey or white"):
        calibrate([frame], [mask])


def test_a_range_covering_the_background_is_refused() -> None:
    frame, mask = with_cup(room(), 80, 90)
    frame[:, :] = RED  # a red room
    frame[mask > 0] = (180, 25, 25)
    with pytest.raises(ValueError, match=r"^frame 0: .* also covers 100% of the background"):
        calibrate([frame], [mask])


def test_two_colours_marked_are_refused() -> None:
    frame, mask = with_cup(room(), 60, 90)
    frame2, mask2 = with_cup(frame, 100, 90, colour=(30, 60, 200))
    with pytest.raises(ValueError, match="more than one colour"):
        calibrate([frame2], [np.maximum(mask, mask2)])


def test_size_needs_two_distances_or_the_horizon() -> None:
    frames, masks = samples()
    with pytest.raises(ValueError, match="two or more distances"):
        calibrate(frames[:1], masks[:1], size=True)


def test_sample_validation() -> None:
    frames, masks = samples()
    with pytest.raises(ValueError, match="at least one frame"):
        calibrate([], [])
    with pytest.raises(ValueError, match="3 frames but 2 masks"):
        calibrate(frames, masks[:2])
    with pytest.raises(ValueError, match="mask 0 has shape"):
        calibrate(frames[:1], [np.zeros((5, 5))])


def test_box_mask_keeps_the_target_pixels_of_the_box() -> None:
    frame, mask = with_cup(room(), 80, 90)
    rows, cols = np.nonzero(mask)
    box = (int(cols.min()) - 4, int(rows.min()) - 4, int(np.ptp(cols)) + 9, int(np.ptp(rows)) + 9)
    marked = box_mask(frame, box)
    assert marked[mask > 0].mean() > 0.95  # the cup
    around = box[2] * box[3] - int((mask > 0).sum())
    assert marked[mask == 0].sum() <= 0.02 * around  # hardly any floor around it
    target = calibrate([frame], [marked])
    assert target.colour.hue_min > target.colour.hue_max
    with pytest.raises(ValueError, match="extends beyond"):
        box_mask(frame, (150, 0, 20, 10))


def test_target_file_round_trip_and_refusals(tmp_path: Path) -> None:
    frames, masks = samples()
    target = calibrate(frames, masks, size=True)
    path = tmp_path / "cup.json"
    write_target(path, target)
    assert read_target(path) == target
    data = json.loads(path.read_text())
    assert data["format"] == "qorl-vision-target" and data["version"] == TARGET_VERSION
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left
    # a target without a size model, and the defaults
    plain = VisionTarget()
    write_target(path, plain)
    assert read_target(path) == plain and read_target(path).size is None

    def bad(edit: dict[str, object], message: str) -> None:
        broken = {**json.loads(json.dumps(target.to_dict())), **edit}
        path.write_text(json.dumps(broken))
        with pytest.raises(ValueError, match=message):
            read_target(path)

    bad({"version": TARGET_VERSION + 1}, "newer than this qorl reads")
    bad({"format": "something"}, "not a qorl vision target")
    bad({"colour": {"hue_min": 300, "hue_max": 5, "sat_min": 1, "val_min": 1}}, "hue_min")
    bad({"rules": {**DetectionRules().__dict__, "min_fill": 2.0}}, "min_fill")
    bad({"rules": {"typo": 1}}, "unknown field 'typo'")
    bad({"size": {"horizon": 0.1}}, "width_per_row")
    path.write_text("{not json")
    with pytest.raises(ValueError, match="is not JSON"):
        read_target(path)
    with pytest.raises(ValueError, match="cannot read target file"):
        read_target(tmp_path / "missing.json")


def test_rules_and_size_validation() -> None:
    with pytest.raises(ValueError, match="aspect_min"):
        DetectionRules(aspect_min=2.0, aspect_max=1.0)
    with pytest.raises(ValueError, match="size_min"):
        DetectionRules(size_min=2.0, size_max=1.0)
    with pytest.raises(ValueError, match="width_per_row must be > 0"):
        SizeModel(horizon=0.1, width_per_row=0.0)
    with pytest.raises(ValueError, match="horizon"):
        SizeModel(horizon=float("nan"), width_per_row=0.3)
