"""Parr & Russell's 4x3 grid with the wall-sensing observation (``qorl/FourByThree-v0``).

The grid of Russell & Norvig's textbook as a POMDP: Parr & Russell (IJCAI 1995), used
by Littman, Cassandra & Kaelbling (1995, the file ``4x3.95``) and by Loch & Singh (ICML
1998) as a benchmark for memoryless policies::

    y=3   .  .  .  +1        columns x = 1..4, rows y = 1..3; the cell (2, 2) is a wall
    y=2   .  #  .  -1
    y=1   .  .  .  .

Actions north, east, south, west (0..3) move in the intended direction with
probability 0.8 and at right angles to it with 0.1 each; a move into the border or the
wall leaves the agent where it is. Entering (4, 3) gives +1, entering (4, 2) gives -1,
and both end the episode; every other step gives 0 (the discount 0.95 makes a short
path worth more). Episodes start in a uniformly random non-terminal cell.

The agent does not see its cell, only whether a wall (border or the obstacle) lies
immediately to its west and/or east: ``left``, ``right``, ``neither``, ``both`` (0..3),
and ``good`` / ``bad`` (4, 5) in the terminal cells, never acted in. So the three
``left`` cells (1, 1), (1, 3), (3, 2) look alike, as do the four ``neither`` cells.
This observation model is the one of the ``4x3.95`` file as its observation names
describe it (reconstructed here from that description and the layout, not copied from
the file). Registered with a time limit of 100 steps.
"""

from __future__ import annotations

import numpy as np

from qorl.envs.pomdp.tabular import TabularPOMDPEnv

#: Non-wall cells (x, y) in state order: the top row first, as in the ``4x3.95`` file.
CELLS: tuple[tuple[int, int], ...] = tuple(
    (x, y) for y in (3, 2, 1) for x in (1, 2, 3, 4) if (x, y) != (2, 2)
)
GOAL, PIT = CELLS.index((4, 3)), CELLS.index((4, 2))
#: Observation names, in index order.
OBSERVATIONS: tuple[str, ...] = ("left", "right", "neither", "both", "good", "bad")
#: Action names (moves), in index order.
ACTIONS: tuple[str, ...] = ("north", "east", "south", "west")
_MOVES = ((0, 1), (1, 0), (0, -1), (-1, 0))


def _open(x: int, y: int) -> bool:
    return 1 <= x <= 4 and 1 <= y <= 3 and (x, y) != (2, 2)


def _observation(cell: tuple[int, int]) -> int:
    if cell == CELLS[GOAL]:
        return OBSERVATIONS.index("good")
    if cell == CELLS[PIT]:
        return OBSERVATIONS.index("bad")
    x, y = cell
    west, east = not _open(x - 1, y), not _open(x + 1, y)
    name = "both" if west and east else "left" if west else "right" if east else "neither"
    return OBSERVATIONS.index(name)


class FourByThreeEnv(TabularPOMDPEnv):
    """Parr & Russell's 4x3 POMDP (module docstring); ``gamma`` is the benchmark's 0.95."""

    def __init__(self, gamma: float = 0.95) -> None:
        n = len(CELLS)
        transitions = np.zeros((n, 4, n))
        for s, (x, y) in enumerate(CELLS):
            for a in range(4):
                for direction, p in ((a, 0.8), ((a + 1) % 4, 0.1), ((a + 3) % 4, 0.1)):
                    dx, dy = _MOVES[direction]
                    target = (x + dx, y + dy) if _open(x + dx, y + dy) else (x, y)
                    transitions[s, a, CELLS.index(target)] += p
        rewards = np.zeros(n)
        rewards[GOAL], rewards[PIT] = 1.0, -1.0
        terminal = np.zeros(n, dtype=bool)
        terminal[[GOAL, PIT]] = True
        start = np.where(terminal, 0.0, 1.0 / (n - 2))
        observations = [_observation(c) for c in CELLS]
        super().__init__(transitions, rewards, terminal, observations, start, gamma)
