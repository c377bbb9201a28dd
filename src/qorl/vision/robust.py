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
   only has to be no wider than ``size_max`` times it. A blob clipped at the bottom
   has its true bottom somewhere between the last row and the lowest row an upright
   target of its width reaches (``top + width / aspect_min``); some bottom in that
   range must give a width ratio within the band (so a large region running off the
   bottom of the frame, e.g. a shirt, is not a near cup).

As in the paper's pipeline, a blob needs a solid 3 x 3 core (``CORE_SIZE``). The
largest blob passing every rule is the target; the bounds and the measurements that
chose them are :class:`~qorl.vision.target.DetectionRules`'s. :class:`ConsecutiveFilter`
optionally asks for a detection in two consecutive frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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
    stats: IntArray,
    frame_width: int,
    frame_height: int,
    rules: DetectionRules,
    size: SizeModel | None,
) -> BoolArray:
    """Which blobs can be the target (rules 1-4), one per row of OpenCV's ``stats``
    (``left, top, width, height, area``; further columns ignored)."""
    left, top, width, height, area = (stats[:, i].astype(np.float64) for i in range(5))
    ok = area >= rules.min_fill * width * height
    clipped_x = (left == 0) | (left + width >= frame_width)
    clipped_bottom = top + height >= frame_height
    inside = ~(clipped_x | clipped_bottom | (top == 0))
    aspect = width / height
    ok &= ~inside | ((aspect >= rules.aspect_min) & (aspect <= rules.aspect_max))
    if size is None:
        return ok
    k = size.width_per_row
    horizon = size.horizon * frame_height
    below = top + height - horizon  # rows from the horizon down to the blob's bottom
    ratio = width / (k * np.maximum(below, 1e-9))
    in_band = (ratio >= rules.size_min) & (ratio <= rules.size_max)
    # clipped at the bottom: the true bottom lies between the last row and the lowest an
    # upright target this wide can reach (its height at most width / aspect_min)
    tallest = width / max(rules.aspect_min, 1e-9)
    lowest = np.maximum(top + tallest, frame_height) - horizon
    reachable = top + tallest >= frame_height
    ratio_lowest = width / (k * np.maximum(lowest, 1e-9))
    bottom_ok = reachable & (ratio >= rules.size_min) & (ratio_lowest <= rules.size_max)
    size_ok = np.where(
        clipped_bottom,
        clipped_x | bottom_ok,
        (below > 0) & np.where(clipped_x, ratio <= rules.size_max, in_band),
    )
    return ok & size_ok


def best_plausible(
    components: tuple[IntArray, FloatArray, BoolArray],
    frame_width: int,
    frame_height: int,
    rules: DetectionRules,
    size: SizeModel | None,
) -> int:
    """Index of the largest component with a solid core passing :func:`plausible` (-1: none)."""
    stats, _, has_core = components
    blobs = stats[1:]
    valid = has_core[1:] & (blobs[:, 4] >= MIN_AREA)
    valid &= plausible(blobs, frame_width, frame_height, rules, size)
    if not valid.any():
        return -1
    return int(np.argmax(np.where(valid, blobs[:, 4], -1))) + 1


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
    frame at the same place, while the target does (one action moves it at most
    ``max_jump`` of the image width). It does not help against a static look-alike,
    which repeats too. Call :meth:`update` with every frame's detection (None if none)
    in order; :meth:`reset` at a new episode.
    """

    frame_width: int
    max_jump: float = 0.5
    """Largest centroid move between two frames, as a fraction of the frame width.
    Measured on CupFinder's camera (``bench/vision.py --split tuning``: 347 pairs of
    consecutive frames that both see the cup, 40 episodes of random actions): median
    0.27, 99th percentile 0.44, at most 0.47 of the width (a turn moves the cup by about
    a third of it)."""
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
