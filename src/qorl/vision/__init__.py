"""qorl.vision: the paper's colour-vision pipeline (frame -> target cluster -> 5 x 4 grid cell).

Works on any RGB ``uint8`` frame, simulated or from a real camera; OpenCV is imported
only when a frame is processed.
"""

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

__all__ = [
    "CORE_SIZE",
    "GRID_COLS",
    "GRID_ROWS",
    "NOT_SEEN",
    "YELLOW",
    "ColourRange",
    "TargetDetection",
    "colour_mask",
    "detect_target",
    "frame_to_cell",
    "grid_cell",
]
