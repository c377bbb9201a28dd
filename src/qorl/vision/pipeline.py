"""The paper's colour-vision pipeline: RGB frame -> target cluster -> grid cell.

Paper, Sec. IV-B: "A simple color vision algorithm looks for clusters of densely
packed pixels of certain color (yellow in this case) in the image. If and only if
there is such a cluster, it marks coordinates of the center of this cluster ... A
regularly spaced 5 by 4 grid divides the entire image into 20 regions."

Steps, usable unchanged on a real camera frame of any size:

1. :func:`qorl.vision.colour.colour_mask`: HSV threshold -> binary mask;
2. 8-connected components of the mask (``cv2.connectedComponentsWithStats``);
3. a component is a *dense cluster* if it has at least ``min_area`` pixels, fills at
   least ``min_fill`` of its bounding box, and contains at least one solid
   :data:`CORE_SIZE` x :data:`CORE_SIZE` block of target pixels (isolated noise pixels,
   sparse speckle and the few-pixel clusters that sensor noise makes on a floor whose
   hue is close to the target's all fail); the densest cluster is the one with the most
   pixels among those. Its centroid and area are those of the whole component;
4. its centroid (continuous pixel coordinates, pixel i covering [i, i + 1)) falls in
   cell ``5 * row + col`` of the regular grid (row 0 at the top); no cluster ->
   ``NOT_SEEN`` (20).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qorl._types import BoolArray, FloatArray, IntArray, UInt8Array
from qorl.vision.colour import YELLOW, ColourRange, as_rgb_frame, colour_mask

GRID_COLS = 5
GRID_ROWS = 4
NOT_SEEN = GRID_COLS * GRID_ROWS

#: Side of the solid block of target pixels a dense cluster must contain. Measured on the
#: simulator's camera frames (beige floor, hue 19 of the yellow band 18-38): with Gaussian
#: pixel noise of sigma 20, or sigma 12 at 60 % brightness, the area and fill tests alone
#: let noise speckle pass as "the cup" in about 65 % of the frames without a cup; with the
#: 3 x 3 core, in none of them. The cost: a cup image narrower or lower than 3 pixels (far
#: away and mostly hidden or clipped; 6 of 3000 random simulator frames) is not seen.
CORE_SIZE = 3
_CORE = np.ones((CORE_SIZE, CORE_SIZE), dtype=np.uint8)


@dataclass(frozen=True)
class TargetDetection:
    """The densest target-coloured cluster of a frame."""

    u: float
    """Column of the centroid, continuous pixel coordinates (0 = left edge)."""
    v: float
    """Row of the centroid (0 = top edge)."""
    area: int
    """Number of pixels in the cluster."""
    bbox: tuple[int, int, int, int]
    """Bounding box ``(left, top, width, height)`` in pixels."""
    fill: float
    """``area / (width * height)`` of the bounding box."""


def grid_cell(u: float, v: float, width: int, height: int) -> int:
    """Cell ``5 * row + col`` of the regular 5 x 4 grid holding (u, v), or NOT_SEEN outside."""
    if width < 1 or height < 1:
        raise ValueError(f"frame size must be positive, got {width}x{height}")
    if not (0.0 <= u < width and 0.0 <= v < height):
        return NOT_SEEN
    col = min(int(u * GRID_COLS / width), GRID_COLS - 1)
    row = min(int(v * GRID_ROWS / height), GRID_ROWS - 1)
    return row * GRID_COLS + col


def detect_target(
    frame: UInt8Array, colour: ColourRange = YELLOW, *, min_area: int = 4, min_fill: float = 0.3
) -> TargetDetection | None:
    """Find the densest cluster of ``colour`` pixels in an RGB ``frame`` (None if none)."""
    import cv2

    if isinstance(min_area, bool) or not isinstance(min_area, (int, np.integer)) or min_area < 1:
        raise ValueError(f"min_area must be a positive int, got {min_area!r}")
    if not 0.0 <= float(min_fill) <= 1.0:
        raise ValueError(f"min_fill must be in [0, 1], got {min_fill!r}")
    components = find_components(colour_mask(as_rgb_frame(frame), colour), min_area)
    if components is None:  # nothing to cluster (most frames)
        return None
    stats, _, has_core = components
    best = -1
    best_area = 0
    for k in range(1, stats.shape[0]):
        area = int(stats[k, cv2.CC_STAT_AREA])
        w = int(stats[k, cv2.CC_STAT_WIDTH])
        h = int(stats[k, cv2.CC_STAT_HEIGHT])
        if has_core[k] and area >= min_area and area >= min_fill * w * h and area > best_area:
            best, best_area = k, area
    if best < 0:
        return None
    return component_detection(components, best)


def find_components(
    mask: UInt8Array, min_area: int
) -> tuple[IntArray, FloatArray, BoolArray] | None:
    """The 8-connected components of a binary ``mask``: ``(stats, centroids, has_core)``.

    ``stats`` and ``centroids`` are OpenCV's (row 0 the background); ``has_core[k]`` says
    whether component ``k`` holds a solid :data:`CORE_SIZE` x :data:`CORE_SIZE` block.
    None when the mask has fewer than ``min_area`` pixels (nothing to cluster).
    """
    import cv2

    if cv2.countNonZero(mask) < min_area:
        return None
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
    # pixels whose whole CORE_SIZE x CORE_SIZE neighbourhood is target-coloured
    core = cv2.erode(mask, _CORE, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    has_core = np.zeros(n, dtype=np.bool_)
    has_core[np.asarray(labels, dtype=np.intp)[core > 0]] = True
    return np.asarray(stats, dtype=np.int64), np.asarray(centroids, dtype=np.float64), has_core


def component_detection(
    components: tuple[IntArray, FloatArray, BoolArray], k: int
) -> TargetDetection:
    """The :class:`TargetDetection` of component ``k`` of :func:`find_components`."""
    stats, centroids, _ = components
    left, top, w, h, area = (int(x) for x in stats[k, :5])  # OpenCV's CC_STAT_* order
    return TargetDetection(
        u=float(centroids[k, 0]) + 0.5,
        v=float(centroids[k, 1]) + 0.5,
        area=area,
        bbox=(left, top, w, h),
        fill=area / float(w * h),
    )


def frame_to_cell(
    frame: UInt8Array, colour: ColourRange = YELLOW, *, min_area: int = 4, min_fill: float = 0.3
) -> int:
    """The visual state of a frame: the grid cell of the densest target cluster, or NOT_SEEN."""
    detection = detect_target(frame, colour, min_area=min_area, min_fill=min_fill)
    if detection is None:
        return NOT_SEEN
    height, width = frame.shape[:2]
    return grid_cell(detection.u, detection.v, width, height)
