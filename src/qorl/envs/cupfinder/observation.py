"""The 189 discrete observations of CupFinder and the potential Phi of the transformed reward.

An observation packs three percepts (paper, Sec. IV-B):

* ``front``, ``back``: ultrasound category, ``SONAR_FAR`` (0, no obstacle, > 0.30 m),
  ``SONAR_NEAR`` (1, 0.15-0.30 m) or ``SONAR_BUMP`` (2, at the 15 cm margin or closer);
* ``cell``: the 5 x 4 image-grid cell holding the centre of the target-coloured cluster,
  ``cell = 5 * row + col`` with ``row`` 0 at the *top* of the image and ``col`` 0 at the
  left (image order), or ``NOT_SEEN`` (20).

    obs = (3 * front + back) * 21 + cell          in 0 .. 188

The potential (paper, Eq. 4) uses grid coordinates centred on the image's bottom middle:
``x = col - 2`` (-2..2, 0 = centre column) and ``y = 3 - row`` (0 = bottom row):

    Phi(s) = 6 - |x| - y   if the target is in view,   0 otherwise.
"""

from __future__ import annotations

import numpy as np

from qorl._types import FloatArray

N_SONAR: int = 3
N_CELLS: int = 21
N_STATES: int = N_SONAR * N_SONAR * N_CELLS  # 189
N_ACTIONS: int = 6
GRID_COLS: int = 5
GRID_ROWS: int = 4
NOT_SEEN: int = GRID_COLS * GRID_ROWS  # 20

SONAR_FAR: int = 0
SONAR_NEAR: int = 1
SONAR_BUMP: int = 2
SONAR_NAMES: tuple[str, str, str] = ("far", "near", "bump")

#: Action indices (paper, Sec. IV-A): the robot's six basic motor commands.
FORWARD, BACKWARD, TURN_LEFT, TURN_RIGHT, LEFT_FORWARD, RIGHT_FORWARD = range(6)
ACTION_NAMES: tuple[str, ...] = (
    "forward",
    "backward",
    "turn left",
    "turn right",
    "left+forward",
    "right+forward",
)


def _check_int(name: str, value: object, upper: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an int in [0, {upper}), got {value!r}")
    if not 0 <= int(value) < upper:
        raise ValueError(f"{name} must be in [0, {upper}), got {value!r}")
    return int(value)


def encode(front: int, back: int, cell: int) -> int:
    """Pack (front sonar, back sonar, visual cell) into one observation in 0..188."""
    f = _check_int("front", front, N_SONAR)
    b = _check_int("back", back, N_SONAR)
    c = _check_int("cell", cell, N_CELLS)
    return (f * N_SONAR + b) * N_CELLS + c


def decode(obs: int) -> tuple[int, int, int]:
    """Unpack an observation into ``(front, back, cell)``; inverse of :func:`encode`."""
    o = _check_int("obs", obs, N_STATES)
    sonar, cell = divmod(o, N_CELLS)
    front, back = divmod(sonar, N_SONAR)
    return front, back, cell


def cell_coordinates(cell: int) -> tuple[int, int] | None:
    """The potential's grid coordinates ``(x, y)`` of a visual cell, or None if not seen.

    ``x = col - 2`` (negative = target left of centre), ``y = 3 - row`` (0 = bottom row,
    i.e. the target is close).
    """
    c = _check_int("cell", cell, N_CELLS)
    if c == NOT_SEEN:
        return None
    row, col = divmod(c, GRID_COLS)
    return col - GRID_COLS // 2, GRID_ROWS - 1 - row


def potential(obs: int) -> float:
    """Phi(s) = 6 - |x| - y if the target is in view, else 0 (paper, Eq. 4)."""
    _, _, cell = decode(obs)
    xy = cell_coordinates(cell)
    if xy is None:
        return 0.0
    x, y = xy
    return float(6 - abs(x) - y)


def potential_table() -> FloatArray:
    """Phi for every observation: a float64 array of shape (189,), ``table[s] = potential(s)``."""
    return np.array([potential(s) for s in range(N_STATES)], dtype=np.float64)
