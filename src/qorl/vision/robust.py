"""Robust target detection: a colour cluster counts only if it can be the target.

The paper's pipeline (:func:`qorl.vision.detect_target`) takes the largest dense
cluster of target colour. In a real room many things share a colour with the target
(a cat's eyes, a sign, a book cover), so :func:`detect_robust` adds the rules of a
:class:`~qorl.vision.target.VisionTarget`, each measured in ``bench/vision.py``:

1. **fill**: ``area / bbox area >= min_fill``; a cup is one filled blob, textures
   (fur, foliage, print) make sparse clusters;
2. **aspect**: ``aspect_min <= width / height <= aspect_max`` for a blob that touches
   no image edge (a clipped blob's box is not the target's);
3. **position** (with a :class:`~qorl.vision.target.SizeModel`): the blob's bottom
   lies below the horizon (an object standing on the floor is seen below it), unless
   the blob is clipped by the bottom edge;
4. **size** (with a size model): ``size_min <= width / expected <= size_max``, the
   expected width at the blob's bottom row; a blob clipped at the left or right edge
   only has to be no wider than ``size_max`` times it, and one clipped at the bottom
   (its bottom row unknown, at least the image's) at least ``size_min`` times the
   width at the last row.

The largest blob passing every rule is the target. :class:`ConsecutiveFilter`
optionally asks for a detection in two consecutive frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from qorl._types import BoolArray, FloatArray, IntArray, UInt8Array
from qorl.vision.colour import as_rgb_frame, colour_mask
from qorl.vision.pipeline import (
    NOT_SEEN,
    TargetDetection,
    component_detection,
    find_components,
    grid_cell,
)
from qorl.vision.target import DetectionRules, SizeModel, VisionTarget

#: Smallest cluster considered at all, as in :func:`qorl.vision.detect_target`.
MIN_AREA = 4


def plausible(
    left: int,
    top: int,
    width: int,
    height: int,
    area: int,
    frame_width: int,
    frame_height: int,
    rules: DetectionRules,
    size: SizeModel | None,
) -> bool:
    """Whether a blob with this bounding box and area can be the target (rules 1-4)."""
    if area < rules.min_fill * width * height:
        return False
    clipped_x = left == 0 or left + width >= frame_width
    clipped_top = top == 0
    clipped_bottom = top + height >= frame_height
    if not (clipped_x or clipped_top or clipped_bottom):
        aspect = width / height
        if not rules.aspect_min <= aspect <= rules.aspect_max:
            return False
    if size is None:
        return True
    y_bottom = (top + height) / frame_height
    depth_rows = y_bottom - size.horizon
    if depth_rows <= 0.0:  # at or above the horizon
        return False
    expected = size.width_per_row * depth_rows * frame_height
    ratio = width / expected
    if clipped_bottom:  # the true bottom is lower, the target wider than `expected`
        return clipped_x or ratio >= rules.size_min
    if clipped_x:  # part of the target is outside the frame
        return ratio <= rules.size_max
    return rules.size_min <= ratio <= rules.size_max


def best_plausible(
    components: tuple[IntArray, FloatArray, BoolArray],
    frame_width: int,
    frame_height: int,
    rules: DetectionRules,
    size: SizeModel | None,
) -> int:
    """Index of the largest component with a solid core passing :func:`plausible` (-1: none)."""
    stats, _, has_core = components
    best, best_area = -1, 0
    for k in range(1, stats.shape[0]):
        left, top, width, height, area = (int(x) for x in stats[k, :5])
        if not has_core[k] or area < MIN_AREA or area <= best_area:
            continue
        if plausible(left, top, width, height, area, frame_width, frame_height, rules, size):
            best, best_area = k, area
    return best


def detect_robust(frame: UInt8Array, target: VisionTarget) -> TargetDetection | None:
    """The largest cluster of ``target.colour`` in ``frame`` that can be the target."""
    if not isinstance(target, VisionTarget):
        raise ValueError(f"target must be a VisionTarget, got {type(target).__name__}")
    rgb = as_rgb_frame(frame)
    components = find_components(colour_mask(rgb, target.colour), MIN_AREA)
    if components is None:
        return None
    height, width = rgb.shape[:2]
    best = best_plausible(components, width, height, target.rules, target.size)
    return None if best < 0 else component_detection(components, best)


def robust_cell(frame: UInt8Array, target: VisionTarget) -> int:
    """The visual state of a frame under :func:`detect_robust`: grid cell or NOT_SEEN."""
    detection = detect_robust(frame, target)
    if detection is None:
        return NOT_SEEN
    height, width = frame.shape[:2]
    return grid_cell(detection.u, detection.v, width, height)


@dataclass
class ConsecutiveFilter:
    """Report a detection only if the previous frame had one nearby.

    A false positive from sensor noise or a passing glint rarely repeats in the next
    frame at the same place, while the target does (the robot moves it at most
    ``max_jump`` of the image width between two frames). Call :meth:`update` with
    every frame's detection (None if none) in order; :meth:`reset` at a new episode.
    """

    frame_width: int
    max_jump: float = 0.25
    """Largest centroid move between two frames, as a fraction of the frame width."""
    _previous: TargetDetection | None = None

    def __post_init__(self) -> None:
        if isinstance(self.frame_width, bool) or not isinstance(self.frame_width, int):
            raise ValueError(f"frame_width must be an int, got {self.frame_width!r}")
        if self.frame_width < 1:
            raise ValueError(f"frame_width must be >= 1, got {self.frame_width}")
        if not 0.0 < float(self.max_jump) <= 2.0:
            raise ValueError(f"max_jump must be in (0, 2], got {self.max_jump!r}")

    def update(self, detection: TargetDetection | None) -> TargetDetection | None:
        """This frame's detection if the previous frame's was within ``max_jump``, else None."""
        previous, self._previous = self._previous, detection
        if detection is None or previous is None:
            return None
        jump = math.hypot(detection.u - previous.u, detection.v - previous.v)
        return detection if jump <= self.max_jump * self.frame_width else None

    def reset(self) -> None:
        """Forget the previous frame (a new episode)."""
        self._previous = None

