"""Learn a target's colour range (and its size per row) from marked sample frames.

``qorl vision calibrate`` calls :func:`calibrate` with a few frames of the robot's own
camera in which the target is marked (a mask per frame, or a box: :func:`box_mask`).

**Colour** (OpenCV HSV): with ``Q = QUANTILE`` (robust to that share of mis-marked
pixels: highlights, shadow, background at the mask's edge),

* ``sat_min = SAT_FACTOR * q_Q(saturation)`` and ``val_min = VAL_FACTOR *
  q_Q(value)`` of the marked pixels: the factors leave room for a dimmer room and
  camera noise than in the samples (value scales with the light, saturation barely);
* the hue range: the marked pixels that pass those floors, their circular mean hue
  ``m``, and ``m + q_Q(d) - HUE_MARGIN .. m + q_{1-Q}(d) + HUE_MARGIN`` of their hue
  offsets ``d`` from it (wrapping through red).

Refused, with a one-line ValueError: a frame whose mask marks fewer than
``MIN_TARGET_PIXELS`` (target not visible), grey or white targets (``q_Q`` of their
saturation below ``MIN_SATURATION``: a hue range cannot single them out), hues wider
than ``MAX_HUE_SPAN`` (more than one colour marked), and ranges that cover more than
``MAX_BACKGROUND`` of the unmarked pixels of any frame.

**Size** (optional, :class:`~qorl.vision.target.SizeModel`): each frame whose mask
touches no image edge gives the target's width and bottom row; with the horizon known
``width_per_row`` is the median of ``width / (y_bottom - horizon)``, otherwise a
least-squares line ``width = k (y_bottom - y0)`` through frames taken at different
distances gives both (the distances themselves are not needed: for a level camera
the bottom row *is* the distance, see :mod:`qorl.vision.target`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from qorl._types import BoolArray, UInt8Array
from qorl.vision.colour import ColourRange, as_rgb_frame, colour_mask
from qorl.vision.target import DetectionRules, SizeModel, VisionTarget

#: Share of marked pixels each quantile may ignore (5 %: highlights and mask edges).
QUANTILE = 0.05
#: ``sat_min`` is this share of the marked pixels' low saturation quantile. With
#: ``HUE_MARGIN``, the best of three settings tried on ``bench/vision.py``'s tuning
#: photographs (0.7/3, 0.9/1, 0.9/2: fewest false positives; docs/benchmarks.md).
SAT_FACTOR = 0.9
#: ``val_min`` is this share of their low value quantile (a room 50 % dimmer keeps it;
#: not tuned).
VAL_FACTOR = 0.5
#: Hue units (OpenCV, degrees / 2) added on each side of the hue quantiles.
HUE_MARGIN = 1
#: Fewest marked pixels per frame (a 3 x 3 core, as the detector asks).
MIN_TARGET_PIXELS = 9
#: Lowest low-quantile saturation of a target that a colour range can single out.
MIN_SATURATION = 40
#: Widest hue range (OpenCV units): 40 = 80 degrees, e.g. orange to yellow-green.
MAX_HUE_SPAN = 40
#: Largest share of a frame's unmarked pixels the range may cover.
MAX_BACKGROUND = 0.5
#: Smallest spread of bottom rows (image heights) that fits size and horizon together.
MIN_ROW_SPREAD = 0.05


def _hsv(frame: UInt8Array) -> UInt8Array:
    import cv2

    return np.asarray(cv2.cvtColor(frame, cv2.COLOR_RGB2HSV), dtype=np.uint8)


def _as_mask(mask: object, shape: tuple[int, int], index: int) -> BoolArray:
    if not isinstance(mask, np.ndarray) or mask.ndim != 2:
        raise ValueError(f"mask {index} must be a 2-D array")
    if mask.shape != shape:
        raise ValueError(f"mask {index} has shape {mask.shape}, its frame {shape}")
    return np.asarray(mask != 0, dtype=np.bool_)


def box_mask(frame: UInt8Array, box: tuple[int, int, int, int]) -> BoolArray:
    """The target's pixels inside ``box = (left, top, width, height)`` of ``frame``.

    A box holds background too. A pixel of the box is marked when its hue/saturation
    bin (18 hues x 4 saturations) is more than twice as common inside the box as
    outside it: the colours the box adds to the frame are the target's.
    """
    rgb = as_rgb_frame(frame)
    left, top, width, height = (int(x) for x in box)
    frame_h, frame_w = rgb.shape[:2]
    if width < 1 or height < 1 or left < 0 or top < 0:
        raise ValueError(f"box {box} must have x, y >= 0 and w, h >= 1")
    if left + width > frame_w or top + height > frame_h:
        raise ValueError(f"box {box} extends beyond the {frame_w}x{frame_h} frame")
    hsv = _hsv(rgb)
    bins = (hsv[..., 0].astype(np.intp) // 10) * 4 + hsv[..., 1].astype(np.intp) // 64
    inside = np.zeros((frame_h, frame_w), dtype=np.bool_)
    inside[top : top + height, left : left + width] = True
    p_in = np.bincount(bins[inside], minlength=72) / max(1, int(inside.sum()))
    n_out = int((~inside).sum())
    p_out = np.bincount(bins[~inside], minlength=72) / max(1, n_out)
    target_bins = p_in > 2.0 * p_out if n_out else p_in > 0
    return inside & target_bins[bins]


def _hue_range(hue: UInt8Array) -> tuple[int, int, int]:
    """``(hue_min, hue_max, span)`` around the circular mean (OpenCV hue units)."""
    angle = hue.astype(np.float64) * (2.0 * math.pi / 180.0)
    mean = math.atan2(float(np.sin(angle).mean()), float(np.cos(angle).mean()))
    centre = mean * 180.0 / (2.0 * math.pi)
    offsets = (hue.astype(np.float64) - centre + 90.0) % 180.0 - 90.0
    low = centre + float(np.quantile(offsets, QUANTILE)) - HUE_MARGIN
    high = centre + float(np.quantile(offsets, 1.0 - QUANTILE)) + HUE_MARGIN
    span = int(math.ceil(high - low))
    return int(math.floor(low)) % 180, int(math.ceil(high)) % 180, span


def _size_model(masks: Sequence[BoolArray], horizon: float | None) -> tuple[SizeModel, int]:
    widths, bottoms = [], []
    for mask in masks:
        height, width = mask.shape
        rows = np.flatnonzero(mask.any(axis=1))
        cols = np.flatnonzero(mask.any(axis=0))
        if rows[0] == 0 or cols[0] == 0 or rows[-1] == height - 1 or cols[-1] == width - 1:
            continue  # clipped by the frame: its box is not the target's
        widths.append((cols[-1] - cols[0] + 1) / height)
        bottoms.append((rows[-1] + 1) / height)
    w = np.array(widths)
    y = np.array(bottoms)
    if horizon is not None:
        if len(w) == 0:
            raise ValueError("--size: every marked target touches the frame's edge")
        if np.any(y <= horizon):
            raise ValueError(f"--size: a marked target's bottom is not below horizon {horizon}")
        return SizeModel(horizon=horizon, width_per_row=float(np.median(w / (y - horizon)))), len(w)
    if len(w) < 2 or float(y.max() - y.min()) < MIN_ROW_SPREAD:
        raise ValueError(
            f"--size needs targets marked at two or more distances (bottom rows at least "
            f"{MIN_ROW_SPREAD:g} of the image height apart, not at the frame's edge), or "
            "--horizon"
        )
    slope, intercept = np.polyfit(y, w, 1)
    if not slope > 0:
        raise ValueError(
            "--size: the marked targets do not get wider lower in the image (a level "
            "camera over a flat floor sees nearer targets lower and wider)"
        )
    return SizeModel(horizon=float(-intercept / slope), width_per_row=float(slope)), len(w)


def calibrate(
    frames: Sequence[UInt8Array],
    masks: Sequence[object],
    *,
    size: bool = False,
    horizon: float | None = None,
    rules: DetectionRules | None = None,
) -> VisionTarget:
    """A :class:`VisionTarget` from ``frames`` (RGB ``uint8``) and their target ``masks``.

    ``masks[i]`` is nonzero on frame ``i``'s target pixels. ``size`` also fits the size
    per row (with ``horizon``, the horizon's row as a fraction of the image height, if
    it is known). ValueError (one line) for unusable samples, see the module docstring.
    """
    if len(frames) == 0:
        raise ValueError("calibration needs at least one frame")
    if len(masks) != len(frames):
        raise ValueError(f"got {len(frames)} frames but {len(masks)} masks")
    checked = [as_rgb_frame(f) for f in frames]
    marked = [
        _as_mask(m, f.shape[:2], i) for i, (f, m) in enumerate(zip(checked, masks, strict=True))
    ]
    hsv = [_hsv(f) for f in checked]
    for i, mask in enumerate(marked):
        n = int(mask.sum())
        if n < MIN_TARGET_PIXELS:
            raise ValueError(
                f"frame {i}: target not visible ({n} marked pixels, at least "
                f"{MIN_TARGET_PIXELS} needed)"
            )
    pixels = np.concatenate([h[m] for h, m in zip(hsv, marked, strict=True)])
    sat_q = float(np.quantile(pixels[:, 1], QUANTILE))
    val_q = float(np.quantile(pixels[:, 2], QUANTILE))
    if sat_q < MIN_SATURATION:
        raise ValueError(
            f"the target is grey or white (saturation {sat_q:.0f} at the {QUANTILE:.0%} "
            f"quantile, below {MIN_SATURATION}): a colour range cannot single it out"
        )
    sat_min, val_min = int(SAT_FACTOR * sat_q), int(VAL_FACTOR * val_q)
    kept = pixels[(pixels[:, 1] >= sat_min) & (pixels[:, 2] >= val_min)]
    hue_min, hue_max, span = _hue_range(kept[:, 0])
    if span > MAX_HUE_SPAN:
        raise ValueError(
            f"the marked pixels span {span} hue units (more than {MAX_HUE_SPAN}): more than "
            "one colour is marked; mark only the target"
        )
    colour = ColourRange(hue_min=hue_min, hue_max=hue_max, sat_min=sat_min, val_min=val_min)
    covers, in_range = [], 0
    for i, (frame, mask) in enumerate(zip(checked, marked, strict=True)):
        hit = colour_mask(frame, colour) > 0
        in_range += int(hit[mask].sum())
        background = int((~mask).sum())
        cover = float(hit[~mask].sum()) / background if background else 0.0
        covers.append(cover)
        if cover > MAX_BACKGROUND:
            raise ValueError(
                f"frame {i}: the target's colour range {hue_min}..{hue_max} (hue), "
                f"sat >= {sat_min}, val >= {val_min} also covers {cover:.0%} of the "
                f"background (at most {MAX_BACKGROUND:.0%}): the target does not stand out"
            )
    samples: dict[str, object] = {
        "frames": len(checked),
        "target_pixels": int(pixels.shape[0]),
        "target_in_range": round(in_range / pixels.shape[0], 4),
        "background_cover": round(max(covers), 4),
    }
    model = None
    if size or horizon is not None:
        model, used = _size_model(marked, horizon)
        samples["size_frames"] = used
    return VisionTarget(
        colour=colour,
        rules=rules if rules is not None else DetectionRules(),
        size=model,
        samples=samples,
    )
