"""CupFinder's observation codec: sizes, encode/decode, the sighting memory and Phi.

This module is the one owner of CupFinder's discrete observation. The env, its compiled
rollouts, the ceiling search, the experiments, the CLI and the real robot's side
(``examples/robot_template.py``) all call it; no other place writes a size or the
formula. Each rule is written once, as a numba kernel (usable inside other kernels),
with a validating Python wrapper where callers need one.

**The percept** (paper, Sec. IV-B):

* ``front``, ``back``: ultrasound category, ``SONAR_FAR`` (0, no obstacle, > 0.30 m),
  ``SONAR_NEAR`` (1, 0.15-0.30 m) or ``SONAR_BUMP`` (2, at the 15 cm margin or closer);
* ``cell``: the 5 x 4 image-grid cell holding the centre of the target-coloured cluster,
  ``cell = 5 * row + col`` with ``row`` 0 at the *top* of the image and ``col`` 0 at the
  left (image order), or ``NOT_SEEN`` (20). The grid is :mod:`qorl.vision`'s.

**The observation** without memory (the paper's task, 189 observations):

    obs = (3 * front + back) * 21 + cell          in 0 .. 188

**The sighting memory** (opt-in, ``memory=K``, K >= 1; 216 observations). The 189
memoryless observations cannot tell "the cup just left the image on the left" from
"the cup has not been seen for a minute". With memory the *not seen* cell is split by
the side of the last sighting, if it was within the last K actions:

    cell' = cell                  if the cup is in view (0..19)
    cell' = 20                    not seen, and not seen within the last K actions
    cell' = 20 + side             not seen now, last seen `age` <= K actions ago
                                  side 1 = left (columns 0-1), 2 = centre (column 2),
                                  3 = right (columns 3-4)

    obs = (3 * front + back) * 24 + cell'         in 0 .. 215

The memory's state is ``mem = [side, age]``: the side of the most recent sighting (0 =
none since the start of the episode) and the number of actions since then. After every
percept (:func:`memory_update`): seen -> side = side of the cell, age = 0; not seen ->
age += 1. :func:`observe` turns the percept and the memory into the observation;
:class:`SightingMemory` is the same rule for Python callers (the robot's side).

**The potential** of the transformed reward (paper, Eq. 4) uses grid coordinates
centred on the image's bottom middle, ``x = col - 2`` (-2..2, 0 = centre column) and
``y = 3 - row`` (0 = bottom row):

    Phi(s) = 6 - |x| - y   if the target is in view,   0 otherwise

(memory or not: a remembered side has Phi = 0).

**The task spec** (:class:`TaskSpec`, :func:`task_spec`): the sizes, the horizon and the
potential table of the task with a given memory, the one object callers check an env
or a robot against.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba
import numpy as np

from qorl._types import FloatArray, read_only
from qorl.envs import CUPFINDER_MAX_EPISODE_STEPS
from qorl.vision.pipeline import GRID_COLS, GRID_ROWS, NOT_SEEN

__all__ = [
    "ACTION_NAMES",
    "BACKWARD",
    "FORWARD",
    "GRID_COLS",
    "GRID_ROWS",
    "HORIZON",
    "LEFT_FORWARD",
    "N_ACTIONS",
    "N_CELLS",
    "N_MEMORY_CELLS",
    "N_MEMORY_STATES",
    "N_SIDES",
    "N_SONAR",
    "N_STATES",
    "NOT_SEEN",
    "RIGHT_FORWARD",
    "SIDE_CENTRE",
    "SIDE_LEFT",
    "SIDE_NAMES",
    "SIDE_NONE",
    "SIDE_RIGHT",
    "SONAR_BUMP",
    "SONAR_FAR",
    "SONAR_NAMES",
    "SONAR_NEAR",
    "TURN_LEFT",
    "TURN_RIGHT",
    "SightingMemory",
    "TaskSpec",
    "cell_coordinates",
    "cell_potential",
    "check_memory",
    "decode",
    "decode_memory",
    "encode",
    "encode_memory",
    "memory_update",
    "n_states",
    "observe",
    "pack",
    "potential",
    "potential_table",
    "remembered_side",
    "side_of",
    "task_spec",
]

N_SONAR: int = 3
#: Visual cells without memory: the 20 image cells and "not seen".
N_CELLS: int = NOT_SEEN + 1  # 21
#: Sides of the last sighting, "none" included.
N_SIDES: int = 4
#: Cells with memory: the 20 image cells, "not seen" and three "last seen on a side".
N_MEMORY_CELLS: int = NOT_SEEN + N_SIDES  # 24
N_STATES: int = N_SONAR * N_SONAR * N_CELLS  # 189
#: Observations with memory: 3 x 3 sonar pairs x 24 cells.
N_MEMORY_STATES: int = N_SONAR * N_SONAR * N_MEMORY_CELLS  # 216
N_ACTIONS: int = 6
#: Actions per episode before truncation (the registered ``max_episode_steps``).
HORIZON: int = CUPFINDER_MAX_EPISODE_STEPS

SONAR_FAR: int = 0
SONAR_NEAR: int = 1
SONAR_BUMP: int = 2
SONAR_NAMES: tuple[str, str, str] = ("far", "near", "bump")

#: Sides of the last sighting (0 = none).
SIDE_NONE, SIDE_LEFT, SIDE_CENTRE, SIDE_RIGHT = range(N_SIDES)
SIDE_NAMES: tuple[str, ...] = ("none", "left", "centre", "right")

#: Action indices (paper, Sec. IV-A): the robot's six basic motor commands.
FORWARD, BACKWARD, TURN_LEFT, TURN_RIGHT, LEFT_FORWARD, RIGHT_FORWARD = range(N_ACTIONS)
ACTION_NAMES: tuple[str, ...] = (
    "forward",
    "backward",
    "turn left",
    "turn right",
    "left+forward",
    "right+forward",
)


# ------------------------------------------------------------------ kernels (no checks)
@numba.njit(cache=True)
def pack(front: int, back: int, cell: int, n_cells: int) -> int:
    """``(N_SONAR * front + back) * n_cells + cell``: the one observation formula
    (``n_cells`` = :data:`N_CELLS`, or :data:`N_MEMORY_CELLS` with memory)."""
    return (front * N_SONAR + back) * n_cells + cell


@numba.njit(cache=True)
def side_of(cell: int) -> int:
    """Side of an image cell: 1 = left (columns 0-1), 2 = centre, 3 = right (columns 3-4)."""
    col = cell % GRID_COLS
    if col < GRID_COLS // 2:
        return SIDE_LEFT
    return SIDE_CENTRE if col == GRID_COLS // 2 else SIDE_RIGHT


@numba.njit(cache=True)
def memory_update(cell: int, mem: np.ndarray) -> None:
    """The memory rule on ``mem = [side, age]`` (in place), after a percept's ``cell``:
    seen -> ``[side_of(cell), 0]``; not seen -> age + 1."""
    if cell != NOT_SEEN:
        mem[0] = side_of(cell)
        mem[1] = 0
    else:
        mem[1] += 1


@numba.njit(cache=True)
def remembered_side(cell: int, mem: np.ndarray, steps: int) -> int:
    """The side that enters the observation: ``mem[0]`` if the cup is not seen now and
    was last seen at most ``steps`` actions ago, else :data:`SIDE_NONE`."""
    if cell == NOT_SEEN and mem[0] > 0 and mem[1] <= steps:
        return int(mem[0])
    return SIDE_NONE


@numba.njit(cache=True)
def observe(out: np.ndarray, mem: np.ndarray, steps: int) -> int:
    """The observation of percept ``out = (front, back, cell)``: 0..188 with
    ``steps == 0`` (no memory), else 0..215 with the memory ``mem = [side, age]``
    (already updated with this percept by :func:`memory_update`)."""
    if steps <= 0:
        return pack(out[0], out[1], out[2], N_CELLS)
    # a remembered side only ever replaces NOT_SEEN, so cell' = cell + side
    return pack(out[0], out[1], out[2] + remembered_side(out[2], mem, steps), N_MEMORY_CELLS)


@numba.njit(cache=True)
def cell_potential(cell: int) -> float:
    """Phi of a (memory) cell: ``6 - |x| - y`` for an image cell, 0 otherwise."""
    if cell >= NOT_SEEN:
        return 0.0
    row = cell // GRID_COLS
    col = cell % GRID_COLS
    x = col - GRID_COLS // 2
    y = GRID_ROWS - 1 - row
    return float(6 - abs(x) - y)


# ------------------------------------------------------------------ validating wrappers
def _check_int(name: str, value: object, upper: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an int in [0, {upper}), got {value!r}")
    if not 0 <= int(value) < upper:
        raise ValueError(f"{name} must be in [0, {upper}), got {value!r}")
    return int(value)


def check_memory(memory: object) -> int:
    """``memory`` as an int >= 0 (0 = off), else ValueError naming the value."""
    if isinstance(memory, bool) or not isinstance(memory, (int, np.integer)) or memory < 0:
        raise ValueError(f"memory must be an int >= 0 (0 = off), got {memory!r}")
    return int(memory)


def n_states(memory: int = 0) -> int:
    """The number of observations: 189 without memory, 216 with it."""
    return N_MEMORY_STATES if check_memory(memory) > 0 else N_STATES


def encode(front: int, back: int, cell: int) -> int:
    """Pack (front sonar, back sonar, visual cell) into one observation in 0..188."""
    f = _check_int("front", front, N_SONAR)
    b = _check_int("back", back, N_SONAR)
    c = _check_int("cell", cell, N_CELLS)
    return int(pack(f, b, c, N_CELLS))


def decode(obs: int) -> tuple[int, int, int]:
    """Unpack an observation into ``(front, back, cell)``; inverse of :func:`encode`."""
    o = _check_int("obs", obs, N_STATES)
    sonar, cell = divmod(o, N_CELLS)
    front, back = divmod(sonar, N_SONAR)
    return front, back, cell


def encode_memory(front: int, back: int, cell: int, side: int = SIDE_NONE) -> int:
    """Pack a percept and the remembered side (used only when ``cell`` is not seen) into
    an observation in 0..215; see the module docstring."""
    f = _check_int("front", front, N_SONAR)
    b = _check_int("back", back, N_SONAR)
    c = _check_int("cell", cell, N_CELLS)
    d = _check_int("side", side, N_SIDES)
    return int(pack(f, b, c + d if c == NOT_SEEN else c, N_MEMORY_CELLS))


def decode_memory(obs: int) -> tuple[int, int, int, int]:
    """Unpack an observation with memory into ``(front, back, cell, side)``: ``cell`` is
    0..19 or NOT_SEEN (20), ``side`` the remembered side (0 when the cup is in view or
    nothing is remembered). Inverse of :func:`encode_memory`."""
    o = _check_int("obs", obs, N_MEMORY_STATES)
    sonar, c = divmod(o, N_MEMORY_CELLS)
    front, back = divmod(sonar, N_SONAR)
    if c >= NOT_SEEN:
        return front, back, NOT_SEEN, c - NOT_SEEN
    return front, back, c, SIDE_NONE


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
    return float(cell_potential(decode(obs)[2]))


def potential_table(memory: int = 0) -> FloatArray:
    """Phi for every observation (paper, Eq. 4): 6 - |x| - y with the cup in view, else
    0. Shape (189,) without memory, (216,) with it (remembered sides have Phi = 0);
    ``table[s] = potential(s)``. This is what ``make_agent(..., potential=...)`` takes."""
    n_cells = N_MEMORY_CELLS if check_memory(memory) > 0 else N_CELLS
    return np.array(
        [cell_potential(s % n_cells) for s in range(N_SONAR * N_SONAR * n_cells)],
        dtype=np.float64,
    )


class SightingMemory:
    """The memory of the last sighting for Python callers (the robot's side): the rule
    of :func:`memory_update` and :func:`remembered_side` on its own ``[side, age]``.

    ``reset(cell)`` at the start of an episode with its first percept, then
    ``update(cell)`` after every action; each returns the observation's cell
    (0..19, 20, or 21..23) with the memory horizon ``steps``.
    """

    def __init__(self, steps: int) -> None:
        self.steps = check_memory(steps)
        if self.steps == 0:
            raise ValueError("SightingMemory needs steps >= 1 (memory=0 means no memory)")
        self._mem = np.zeros(2, dtype=np.int64)

    @property
    def side(self) -> int:
        """The side of the most recent sighting (0 = none this episode)."""
        return int(self._mem[0])

    @property
    def age(self) -> int:
        """Actions since the most recent sighting."""
        return int(self._mem[1])

    def reset(self, cell: int) -> int:
        """Forget everything, then take the episode's first percept; returns the cell."""
        self._mem[:] = 0
        return self.update(cell)

    def update(self, cell: int) -> int:
        """Take a new percept's cell (0..20); returns the observation's cell."""
        c = _check_int("cell", cell, N_CELLS)
        memory_update(c, self._mem)
        return c + int(remembered_side(c, self._mem, self.steps))

    def observe(self, front: int, back: int, cell: int, *, first: bool = False) -> int:
        """Take a percept (the episode's first with ``first``: :meth:`reset`, else
        :meth:`update`) and return its observation with memory, in 0..215."""
        c = self.reset(cell) if first else self.update(cell)
        side = c - NOT_SEEN if c > NOT_SEEN else SIDE_NONE
        return encode_memory(front, back, c - side, side)


# ------------------------------------------------------------------ the task spec
@dataclass(frozen=True, eq=False)
class TaskSpec:
    """What a learner needs to know of the task, checked once where it meets an env
    or a robot: the sizes of the discrete spaces, the episode horizon and Phi."""

    n_observations: int
    """Size of the ``Discrete`` observation space (189, or 216 with memory)."""
    n_actions: int
    """Size of the ``Discrete`` action space (6)."""
    horizon: int
    """Actions per episode before truncation (:data:`HORIZON`)."""
    potential: FloatArray = field(repr=False)
    """Phi per observation (read-only, shape ``(n_observations,)``)."""

    def check_sizes(self, n_observations: int, n_actions: int, what: str = "env") -> None:
        """ValueError unless ``what`` has this task's numbers of observations and actions."""
        if (n_observations, n_actions) != (self.n_observations, self.n_actions):
            raise ValueError(
                f"{what} has {n_observations} observations and {n_actions} actions; "
                f"CupFinder has {self.n_observations} and {self.n_actions}"
            )


def task_spec(memory: int = 0) -> TaskSpec:
    """The :class:`TaskSpec` of CupFinder with the sighting memory ``memory`` (0 = off)."""
    table = potential_table(memory)
    return TaskSpec(
        n_observations=n_states(memory),
        n_actions=N_ACTIONS,
        horizon=HORIZON,
        potential=read_only(table),
    )
