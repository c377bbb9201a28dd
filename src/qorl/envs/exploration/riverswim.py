"""``qorl/RiverSwim-v0``: the six-state river of Strehl & Littman."""

from __future__ import annotations

import numpy as np

from qorl.envs.exploration._tabular import TabularMDP, TabularMDPEnv

#: Number of states and the two rewards of the original.
N_STATES = 6
SMALL_REWARD = 5.0
LARGE_REWARD = 10_000.0


def riverswim_model(n_states: int = N_STATES) -> TabularMDP:
    """The true model of RiverSwim (Strehl & Littman 2004, 2008, Fig. 1).

    Actions: 0 = swim left (with the current), 1 = swim right (against it).

    * left: from state s > 0 to s - 1 with probability 1, reward 0; in state 0 the
      agent stays and earns 5.
    * right, state 0: stay 0.7, move to 1 with 0.3.
    * right, a middle state s: move to s + 1 with 0.3, stay 0.6, drift to s - 1 with 0.1.
    * right, the last state: stay with 0.3 and earn 10,000, drift back with 0.7.
    * start: state 1 or 2, with probability 1/2 each.
    """
    if n_states < 3:
        raise ValueError(f"RiverSwim needs n_states >= 3, got {n_states!r}")
    last = n_states - 1
    p = np.zeros((n_states, 2, n_states))
    r = np.zeros((n_states, 2, n_states))
    for s in range(n_states):
        p[s, 0, max(s - 1, 0)] = 1.0
    r[0, 0, 0] = SMALL_REWARD
    p[0, 1, 0], p[0, 1, 1] = 0.7, 0.3
    for s in range(1, last):
        p[s, 1, s + 1], p[s, 1, s], p[s, 1, s - 1] = 0.3, 0.6, 0.1
    p[last, 1, last], p[last, 1, last - 1] = 0.3, 0.7
    r[last, 1, last] = LARGE_REWARD
    start = np.zeros(n_states)
    start[1] = start[2] = 0.5
    return TabularMDP(p, r, start)


class RiverSwimEnv(TabularMDPEnv):
    """Swim upstream to the far bank, past a small sure reward at the near one.

    ## Description
    RiverSwim (Strehl & Littman, "A theoretical analysis of model-based interval
    estimation", ICML 2005 workshop / 2004 tech. report, and "An analysis of
    model-based Interval Estimation for Markov Decision Processes", JCSS 74(8), 2008,
    Fig. 1): a chain of six states in a river. Swimming with the current (left) always
    succeeds and, at the near bank, pays a small reward; swimming against it (right)
    succeeds with probability 0.3 and may drift back, and only at the far bank does it
    pay the large reward. An agent that does not explore deliberately settles at the
    near bank. Transition probabilities: :func:`riverswim_model` (cross-checked with
    the MushroomRL reproduction's ``compute_probabilities_river``).

    ## Action Space
    ``Discrete(2)``: 0 = swim left (with the current), 1 = swim right (against it).

    ## Observation Space
    ``Discrete(6)``: the position in the river, 0 = near bank, 5 = far bank.

    ## Rewards
    5 for swimming left in state 0; 10,000 for swimming right in state 5 and staying
    there (probability 0.3); 0 otherwise. The optimal gain is about 668 per step.

    ## Starting State
    State 1 or 2, with probability 1/2 each.

    ## Episode End
    Never: a continuing task, as in the paper. ``qorl/RiverSwim-v0`` truncates after
    5000 steps, the paper's run length.

    ## Arguments
    ``n_states`` (default 6): the river's length (the original is 6).
    """

    def __init__(self, n_states: int = N_STATES) -> None:
        super().__init__(riverswim_model(n_states))
