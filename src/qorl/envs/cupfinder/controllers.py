"""Reference policies on CupFinder's discrete observation: scripted and random.

:class:`ScriptedController` is the hand-written reference for good behaviour (SPEC
Sec. 4): turn until the cup is seen, centre it, approach, back off after a bump. It
sees only the 189-valued observation, like the learners, plus a few steps of memory.
:class:`RandomController` picks uniformly among the six actions.
"""

from __future__ import annotations

from collections import deque

from qorl._types import SeedLike, as_generator
from qorl.envs.cupfinder.codec import (
    BACKWARD,
    FORWARD,
    LEFT_FORWARD,
    N_ACTIONS,
    NOT_SEEN,
    RIGHT_FORWARD,
    SONAR_BUMP,
    SONAR_FAR,
    SONAR_NEAR,
    TURN_LEFT,
    TURN_RIGHT,
    decode,
)

#: Consecutive search turns (20 deg each) that make one full circle.
FULL_CIRCLE_TURNS = 18
#: Forward moves of one exploration leg (cut short when the front sonar sees something).
EXPLORE_LEG = 6


class ScriptedController:
    """Turn until the cup is seen, centre it, approach it; back off after a bump.

    Rules, first match wins:

    1. pending manoeuvre (a back-off or an exploration leg): continue it;
    2. front sonar "bump": back off (reverse unless the back sonar reads bump, then turn
       away twice; towards the cup if it is in view);
    3. cup in view, at grid column x (-2..2, 0 = centre): x = 0 -> forward;
       |x| = 1 -> turn + forward towards it; |x| = 2 -> turn towards it;
    4. cup not seen, front "near": turn left (away from the obstacle ahead);
    5. cup not seen: turn left to search; after a full circle without seeing it, turn to
       a new direction (7 more turns per leg, modulo a circle) and drive forward up to
       6 steps (while the front is free) to search from elsewhere.
    """

    def __init__(self) -> None:
        self._plan: deque[int] = deque()
        self._search_turns = 0
        self._legs = 0

    def reset(self) -> None:
        """Forget the manoeuvre in progress (call at the start of every episode)."""
        self._plan.clear()
        self._search_turns = 0
        self._legs = 0

    def act(self, obs: int) -> int:
        """The action for observation ``obs``."""
        front, back, cell = decode(obs)
        seen = cell != NOT_SEEN
        x = (cell % 5) - 2 if seen else 0
        if front == SONAR_BUMP:
            self._plan.clear()
            self._search_turns = 0
            turn = TURN_RIGHT if x > 0 else TURN_LEFT
            if back != SONAR_BUMP:
                self._plan.extend([turn, turn])
                return BACKWARD
            self._plan.append(turn)
            return turn
        if self._plan:
            action = self._plan.popleft()
            if action == FORWARD and front != SONAR_FAR:
                self._plan.clear()
            else:
                return action
        if seen:
            self._search_turns = 0
            if x == 0:
                return FORWARD
            if abs(x) == 1:
                return LEFT_FORWARD if x < 0 else RIGHT_FORWARD
            return TURN_LEFT if x < 0 else TURN_RIGHT
        if front == SONAR_NEAR:
            return TURN_LEFT
        self._search_turns += 1
        if self._search_turns > FULL_CIRCLE_TURNS:
            # searched a full circle: head off in a new direction, drive until blocked
            self._search_turns = 0
            self._legs += 1
            self._plan.extend([TURN_LEFT] * ((7 * self._legs) % FULL_CIRCLE_TURNS))
            self._plan.extend([FORWARD] * EXPLORE_LEG)
            return self._plan.popleft()
        return TURN_LEFT

    def __call__(self, obs: int) -> int:
        return self.act(obs)


class RandomController:
    """Uniformly random actions from its own :class:`numpy.random.Generator`."""

    def __init__(self, seed: SeedLike = None) -> None:
        self._rng = as_generator(seed)

    def reset(self) -> None:
        """Nothing to forget (the random stream continues)."""

    def act(self, obs: int) -> int:
        """A uniformly random action (``obs`` is ignored)."""
        return int(self._rng.integers(N_ACTIONS))

    def __call__(self, obs: int) -> int:
        return self.act(obs)
