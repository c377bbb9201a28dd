"""qorl.vision: the paper's colour-vision pipeline (frame -> target cluster -> 5 x 4 grid cell).

Works on any RGB ``uint8`` frame, simulated or from a real camera; OpenCV is imported
only when a frame is processed. :func:`detect_target` is the paper's pipeline (the fixed
yellow range); :func:`detect_robust` adds a calibrated target's colour, shape, size and
position rules (:class:`VisionTarget`, learnt by :func:`calibrate`, stored with
:func:`write_target` / :func:`read_target`).
"""

from qorl.vision.calibration import box_mask, calibrate
from qorl.vision.colour import YELLOW, ColourRange, colour_mask
from qorl.vision.pipeline import (
    CORE_SIZE,
    GRID_COLS,
    GRID_ROWS,
    NOT_SEEN,
    TargetDetection,
    detect_target,
    frame_to_cell,
    grid_cell,
)
from qorl.vision.robust import ConsecutiveFilter, detect_robust, robust_cell
from qorl.vision.target import (
    TARGET_VERSION,
    DetectionRules,
    SizeModel,
    VisionTarget,
    read_target,
    write_target,
)

__all__ = [
    "CORE_SIZE",
    "GRID_COLS",
    "GRID_ROWS",
    "NOT_SEEN",
    "TARGET_VERSION",
    "YELLOW",
    "ColourRange",
    "ConsecutiveFilter",
    "DetectionRules",
    "SizeModel",
    "TargetDetection",
    "VisionTarget",
    "box_mask",
    "calibrate",
    "colour_mask",
    "detect_robust",
    "detect_target",
    "frame_to_cell",
    "grid_cell",
    "read_target",
    "robust_cell",
    "write_target",
]
