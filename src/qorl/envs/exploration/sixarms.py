"""``qorl/SixArms-v0``: the seven-state, six-armed room of Strehl & Littman."""

from __future__ import annotations

import numpy as np

from qorl.envs.exploration._tabular import TabularMDP, TabularMDPEnv

#: Probability that arm i (from the centre) opens room i + 1, and each room's reward.
ARM_PROBABILITIES = (1.0, 0.15, 0.10, 0.05, 0.03, 0.01)
ROOM_REWARDS = (50.0, 133.0, 300.0, 800.0, 1660.0, 6000.0)


def sixarms_model() -> TabularMDP:
    """The true model of SixArms (Strehl & Littman 2004, 2008, Fig. 1).

    State 0 is the centre, states 1..6 the rooms; six actions.

    * centre, action i: to room i + 1 with probability ``ARM_PROBABILITIES[i]``, else
      stay in the centre; reward 0.
    * room 1: actions 0, 1, 2, 3 and 5 stay in it and pay 50; action 4 leads back to
      the centre (reward 0).
    * room k = 2..6: action k - 1 stays in it and pays ``ROOM_REWARDS[k - 1]``; every
      other action leads back to the centre (reward 0).
    * start: the centre.

    (As in the MushroomRL reproduction, ``compute_probabilities_arms``.)
    """
    n_states, n_actions = 7, 6
    p = np.zeros((n_states, n_actions, n_states))
    r = np.zeros((n_states, n_actions, n_states))
    for a, prob in enumerate(ARM_PROBABILITIES):
        p[0, a, a + 1] = prob
        p[0, a, 0] += 1.0 - prob
    for a in range(n_actions):
        if a == 4:
            p[1, a, 0] = 1.0
        else:
            p[1, a, 1], r[1, a, 1] = 1.0, ROOM_REWARDS[0]
    for room in range(2, n_states):
        for a in range(n_actions):
            if a == room - 1:
                p[room, a, room], r[room, a, room] = 1.0, ROOM_REWARDS[room - 1]
            else:
                p[room, a, 0] = 1.0
    start = np.zeros(n_states)
    start[0] = 1.0
    return TabularMDP(p, r, start)


class SixArmsEnv(TabularMDPEnv):
    """Six doors out of one room; the best room is the hardest to open.

    ## Description
    SixArms (Strehl & Littman, JCSS 74(8), 2008, Fig. 1; first in their 2004 report):
    from the centre, each of six actions opens one of six rooms with a probability that
    falls as the room's reward rises (1 for the 50-reward room, 0.01 for the
    6000-reward room). Inside a room one action (five in room 1) keeps paying its
    reward, every other one returns to the centre. Greedy learners stay in room 1.
    Model: :func:`sixarms_model`.

    ## Action Space
    ``Discrete(6)``: in the centre, which door to try; in a room, which lever to pull.

    ## Observation Space
    ``Discrete(7)``: 0 = the centre, 1..6 = the rooms.

    ## Rewards
    The room's reward (50, 133, 300, 800, 1660, 6000) for the action that stays in it;
    0 otherwise. The optimal gain is 6000 per step (room 6, once in it).

    ## Starting State
    The centre (state 0).

    ## Episode End
    Never: a continuing task, as in the paper. ``qorl/SixArms-v0`` truncates after 5000
    steps, the paper's run length.

    ## Arguments
    None.
    """

    def __init__(self) -> None:
        super().__init__(sixarms_model())
