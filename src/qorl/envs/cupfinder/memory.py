"""A little memory in CupFinder's observation: where the cup was last seen, and how recently.

The 189 memoryless observations cannot tell "the cup just left the image on the left"
from "the cup has not been seen for a minute": both are *not seen*. With the opt-in
option ``memory=K`` (``gymnasium.make("qorl/CupFinder-v0", memory=K)``, K >= 1) the
*not seen* cell is split by the side of the last sighting, if it was within the last
K actions:

    cell' = cell                  if the cup is in view (0..19)
    cell' = 20                    not seen, and not seen within the last K actions
    cell' = 20 + side             not seen now, last seen `age` <= K actions ago
                                  side 1 = left (columns 0-1), 2 = centre (column 2),
                                  3 = right (columns 3-4)

    obs = (3 * front + back) * 24 + cell'         in 0 .. 215

State of the memory: the side of the most recent sighting (0 = none since the start of
the episode) and its age, the number of actions since then. After every percept:
seen -> side = side of the cell, age = 0; not seen -> age += 1. The same rule runs in
the env (:class:`SightingMemory`), in its compiled rollout (:func:`memory_update`,
:func:`memory_observation`) and on the real robot (``examples/robot_template.py``).

The potential of the transformed reward is unchanged: Phi = 0 whenever the cup is not
in view, memory or not (:func:`potential_table` with ``memory``).
"""

from __future__ import annotations

import numba
import numpy as np

from qorl._types import FloatArray
from qorl.envs.cupfinder.observation import (
    GRID_COLS,
    N_SONAR,
    NOT_SEEN,
    cell_coordinates,
)

#: Cells with memory: the 20 image cells, "not seen" and three "last seen on a side".
N_MEMORY_CELLS: int = NOT_SEEN + 4  # 24
#: Observations with memory: 3 x 3 sonar pairs x 24 cells.
N_MEMORY_STATES: int = N_SONAR * N_SONAR * N_MEMORY_CELLS  # 216
#: Sides of the last sighting (0 = none).
SIDE_NONE, SIDE_LEFT, SIDE_CENTRE, SIDE_RIGHT = range(4)
SIDE_NAMES: tuple[str, ...] = ("none", "left", "centre", "right")


def check_memory(memory: object) -> int:
    """``memory`` as an int >= 0 (0 = off), else ValueError naming the value."""
    if isinstance(memory, bool) or not isinstance(memory, (int, np.integer)) or memory < 0:
        raise ValueError(f"memory must be an int >= 0 (0 = off), got {memory!r}")
    return int(memory)


def n_states(memory: int = 0) -> int:
    """The number of observations: 189 without memory, 216 with it."""
    return N_MEMORY_STATES if check_memory(memory) > 0 else N_SONAR * N_SONAR * (NOT_SEEN + 1)


def side_of(cell: int) -> int:
    """Side of an image cell: 1 = left (columns 0-1), 2 = centre, 3 = right (columns 3-4)."""
    col = cell % GRID_COLS
    if col < GRID_COLS // 2:
        return SIDE_LEFT
    return SIDE_CENTRE if col == GRID_COLS // 2 else SIDE_RIGHT


def encode_memory(front: int, back: int, cell: int, side: int = SIDE_NONE) -> int:
    """Pack a percept and the remembered side (used only when ``cell`` is not seen) into
    an observation in 0..215; see the module docstring."""
    for name, value, upper in (
        ("front", front, N_SONAR),
        ("back", back, N_SONAR),
        ("cell", cell, NOT_SEEN + 1),
        ("side", side, 4),
    ):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name} must be an int in [0, {upper}), got {value!r}")
        if not 0 <= int(value) < upper:
            raise ValueError(f"{name} must be in [0, {upper}), got {value!r}")
    c = int(cell) if cell != NOT_SEEN else NOT_SEEN + int(side)
    return (int(front) * N_SONAR + int(back)) * N_MEMORY_CELLS + c


def decode_memory(obs: int) -> tuple[int, int, int, int]:
    """Unpack an observation with memory into ``(front, back, cell, side)``: ``cell`` is
    0..19 or NOT_SEEN (20), ``side`` the remembered side (0 when the cup is in view or
    nothing is remembered). Inverse of :func:`encode_memory`."""
    if isinstance(obs, bool) or not isinstance(obs, (int, np.integer)):
        raise ValueError(f"obs must be an int in [0, {N_MEMORY_STATES}), got {obs!r}")
    if not 0 <= int(obs) < N_MEMORY_STATES:
        raise ValueError(f"obs must be in [0, {N_MEMORY_STATES}), got {obs!r}")
    sonar, c = divmod(int(obs), N_MEMORY_CELLS)
    front, back = divmod(sonar, N_SONAR)
    if c >= NOT_SEEN:
        return front, back, NOT_SEEN, c - NOT_SEEN
    return front, back, c, SIDE_NONE


def potential_table(memory: int = 0) -> FloatArray:
    """Phi for every observation (paper, Eq. 4): 6 - |x| - y with the cup in view, else
    0. Shape (189,) without memory, (216,) with it (remembered sides have Phi = 0)."""
    from qorl.envs.cupfinder.observation import potential_table as memoryless

    if check_memory(memory) == 0:
        return memoryless()
    table = np.zeros(N_MEMORY_STATES, dtype=np.float64)
    for s in range(N_MEMORY_STATES):
        cell = decode_memory(s)[2]
        xy = cell_coordinates(cell)
        if xy is not None:
            table[s] = 6.0 - abs(xy[0]) - xy[1]
    return table


class SightingMemory:
    """The memory of the last sighting (pure Python; the env's and the robot's).

    ``reset(cell)`` at the start of an episode with its first percept, then
    ``update(cell)`` after every action; :meth:`cell` is the cell of the observation
    (0..19, 20, or 21..23) with the memory horizon ``steps``.
    """

    def __init__(self, steps: int) -> None:
        self.steps = check_memory(steps)
        if self.steps == 0:
            raise ValueError("SightingMemory needs steps >= 1 (memory=0 means no memory)")
        self.side = SIDE_NONE
        self.age = 0

    def reset(self, cell: int) -> int:
        """Forget everything, then take the episode's first percept; returns :meth:`cell`."""
        self.side = SIDE_NONE
        self.age = 0
        return self.update(cell)

    def update(self, cell: int) -> int:
        """Take a new percept's cell (0..20); returns the observation's cell."""
        if cell != NOT_SEEN:
            self.side = side_of(cell)
            self.age = 0
            return int(cell)
        self.age += 1
        if self.side != SIDE_NONE and self.age <= self.steps:
            return NOT_SEEN + self.side
        return NOT_SEEN


@numba.njit(cache=True)
def memory_update(cell: int, mem: np.ndarray) -> None:
    """Compiled :meth:`SightingMemory.update` on ``mem = [side, age]`` (in place)."""
    if cell != 20:
        col = cell % 5
        mem[0] = 1 if col < 2 else (2 if col == 2 else 3)
        mem[1] = 0
    else:
        mem[1] += 1


@numba.njit(cache=True)
def memory_observation(out: np.ndarray, mem: np.ndarray, steps: int) -> int:
    """The observation of percept ``out = (front, back, cell)``: 0..188 with
    ``steps == 0``, else 0..215 with the memory ``mem = [side, age]``."""
    if steps <= 0:
        return (out[0] * 3 + out[1]) * 21 + out[2]
    c = out[2]
    if c == 20 and mem[0] > 0 and mem[1] <= steps:
        c = 20 + mem[0]
    return (out[0] * 3 + out[1]) * 24 + c
