"""Colour thresholding of camera frames (OpenCV HSV ranges).

The paper's robot "looks for clusters of densely packed pixels of certain color
(yellow in this case)" (Sec. IV-B). A pixel is *target-coloured* when its HSV value
(OpenCV convention: hue 0..179, saturation and value 0..255) lies in a
:class:`ColourRange`. Hue is unchanged by a uniform change of brightness, and the
saturation floor rejects the washed-out floor and walls, so the threshold survives
lighting changes; the value floor rejects dark, noisy pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qorl._types import UInt8Array


@dataclass(frozen=True)
class ColourRange:
    """An HSV box in OpenCV units (hue 0..179, wrapping if ``hue_min > hue_max``)."""

    hue_min: int = 18
    """Lowest hue (OpenCV units, degrees / 2); 18 = 36 deg, between orange and yellow."""
    hue_max: int = 38
    """Highest hue; 38 = 76 deg, before yellow-green."""
    sat_min: int = 100
    """Lowest saturation: grey floors and white walls stay out."""
    val_min: int = 50
    """Lowest value (brightness): keeps a dimly lit cup, drops near-black noise."""

    def __post_init__(self) -> None:
        for name, upper in (("hue_min", 179), ("hue_max", 179), ("sat_min", 255), ("val_min", 255)):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, np.integer))
                or not 0 <= value <= upper
            ):
                raise ValueError(f"{name} must be an int in [0, {upper}], got {value!r}")


#: The yellow cup of the paper.
YELLOW = ColourRange()


def as_rgb_frame(frame: object) -> UInt8Array:
    """Validate an RGB frame: a ``uint8`` array of shape (H, W, 3) with H, W >= 1."""
    if not isinstance(frame, np.ndarray):
        raise ValueError(f"frame must be a numpy array, got {type(frame).__name__}")
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.shape[0] < 1 or frame.shape[1] < 1:
        raise ValueError(f"frame must have shape (H, W, 3), got {frame.shape}")
    if frame.dtype != np.uint8:
        raise ValueError(f"frame must have dtype uint8, got {frame.dtype}")
    return np.ascontiguousarray(frame)


def colour_mask(frame: UInt8Array, colour: ColourRange = YELLOW) -> UInt8Array:
    """255 where a pixel of the RGB ``frame`` is target-coloured, else 0 (``uint8`` H x W)."""
    import cv2

    rgb = as_rgb_frame(frame)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    if colour.hue_min <= colour.hue_max:
        lower = np.array([colour.hue_min, colour.sat_min, colour.val_min], dtype=np.uint8)
        upper = np.array([colour.hue_max, 255, 255], dtype=np.uint8)
        return np.asarray(cv2.inRange(hsv, lower, upper), dtype=np.uint8)
    low = cv2.inRange(
        hsv,
        np.array([colour.hue_min, colour.sat_min, colour.val_min], np.uint8),
        np.array([179, 255, 255], np.uint8),
    )
    high = cv2.inRange(
        hsv,
        np.array([0, colour.sat_min, colour.val_min], np.uint8),
        np.array([colour.hue_max, 255, 255], np.uint8),
    )
    return np.asarray(cv2.bitwise_or(low, high), dtype=np.uint8)
