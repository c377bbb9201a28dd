"""McCallum's cheese maze (``qorl/CheeseMaze-v0``).

The maze of McCallum (1993, "Overcoming incomplete perception with utile distinction
memory"), a benchmark of Littman, Cassandra & Kaelbling (1995, the file ``cheese.95``)
and of Loch & Singh (ICML 1998)::

    0  1  2  3  4
    5     6     7          the cheese is cell 10, below 6
    8    10     9

Actions north, east, south, west (0..3) are deterministic; a move into a wall leaves
the agent where it is. Entering the cheese gives +1 and ends the episode; every other
step gives 0 (discount 0.95). Episodes start in a uniformly random cell other than the
cheese.

The agent senses only the walls around its cell (north, east, south, west), which
gives 7 observations: cell 0 (walls N, W), cells 1 and 3 (N, S), cell 2 (N), cell 4
(N, E), cells 5, 6, 7 (E, W), cells 8 and 9 (E, S, W), and the cheese. The aliasing
defeats every deterministic memoryless policy: in the corridors 5/6/7 "south" is right
only in 6 (from 5 and 7 it leads into the dead ends 8 and 9, from which "north" leads
back), so a memoryless policy that reaches the cheese from everywhere must be
stochastic. Registered with a time limit of 100 steps.
"""

from __future__ import annotations

import numpy as np

from qorl.envs.pomdp.tabular import TabularPOMDPEnv

#: Cell positions (column, row from the top) of cells 0..10.
CELLS: tuple[tuple[int, int], ...] = (
    (0, 0), (1, 0), (2, 0), (3, 0), (4, 0),
    (0, 1), (2, 1), (4, 1),
    (0, 2), (4, 2), (2, 2),
)  # fmt: skip
CHEESE: int = 10
#: Action names (moves), in index order.
ACTIONS: tuple[str, ...] = ("north", "east", "south", "west")
_MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))


def _wall_pattern(cell: int) -> tuple[bool, ...]:
    x, y = CELLS[cell]
    return tuple((x + dx, y + dy) not in CELLS for dx, dy in _MOVES)


#: The observation of each wall pattern (north, east, south, west blocked), by first
#: appearance in cell order; the cheese is the last observation.
PATTERNS: tuple[tuple[bool, ...], ...] = tuple(
    dict.fromkeys(_wall_pattern(c) for c in range(len(CELLS)) if c != CHEESE)
)


class CheeseMazeEnv(TabularPOMDPEnv):
    """McCallum's cheese maze (module docstring); ``gamma`` is the benchmark's 0.95."""

    def __init__(self, gamma: float = 0.95) -> None:
        n = len(CELLS)
        transitions = np.zeros((n, 4, n))
        for s, (x, y) in enumerate(CELLS):
            for a, (dx, dy) in enumerate(_MOVES):
                target = (x + dx, y + dy)
                transitions[s, a, CELLS.index(target) if target in CELLS else s] = 1.0
        rewards = np.zeros(n)
        rewards[CHEESE] = 1.0
        terminal = np.zeros(n, dtype=bool)
        terminal[CHEESE] = True
        start = np.where(terminal, 0.0, 1.0 / (n - 1))
        observations = [
            len(PATTERNS) if c == CHEESE else PATTERNS.index(_wall_pattern(c)) for c in range(n)
        ]
        super().__init__(transitions, rewards, terminal, observations, start, gamma)
