"""``qorl/ResetChain-v0``: a chain where every wrong step sends the agent back to the start."""

from __future__ import annotations

import numpy as np

from qorl.envs.exploration._tabular import TabularMDP, TabularMDPEnv

#: The chain length of the registered id.
N_STATES = 50
#: Mixed into the layout's seed, so that a layout and an agent seeded with the same
#: number draw independent streams (``default_rng(k)`` would hand both the same bits).
LAYOUT_SEED_TAG = 0x52_45_53_45_54


def reset_chain_model(n_states: int = N_STATES, layout_seed: int = 0) -> TabularMDP:
    """The true model of the reset chain.

    States 0..n-1, two actions. In every state one action (drawn per state from
    ``numpy.random.default_rng([LAYOUT_SEED_TAG, layout_seed])``, so the forward action
    is not always the same index) moves forward, s -> s + 1, the other returns to state
    0. In the last state the forward action stays there and pays 1; every other reward
    is 0.
    Deterministic; start: state 0. Finding the reward by undirected exploration takes
    about 2^n steps; an agent that plans towards untried actions needs about n^2.
    """
    if not isinstance(n_states, int) or n_states < 2:
        raise ValueError(f"a reset chain needs an integer n_states >= 2, got {n_states!r}")
    if not isinstance(layout_seed, int) or layout_seed < 0:
        raise ValueError(f"layout_seed must be an integer >= 0, got {layout_seed!r}")
    rng = np.random.default_rng([LAYOUT_SEED_TAG, layout_seed])
    forward = rng.integers(0, 2, size=n_states)
    p = np.zeros((n_states, 2, n_states))
    r = np.zeros((n_states, 2, n_states))
    for s in range(n_states):
        f = int(forward[s])
        p[s, f, min(s + 1, n_states - 1)] = 1.0
        p[s, 1 - f, 0] = 1.0
    r[n_states - 1, int(forward[n_states - 1]), n_states - 1] = 1.0
    start = np.zeros(n_states)
    start[0] = 1.0
    return TabularMDP(p, r, start)


class ResetChainEnv(TabularMDPEnv):
    """Walk to the far end of a chain where one wrong step means starting over.

    ## Description
    A chain of ``n_states`` states (50 by default). In each state one of the two actions
    moves one state forward and the other sends the agent back to state 0; which is
    which is drawn per state from ``layout_seed`` (a seeded permutation of the two
    actions per state). The only reward is at the far end. It is the combination lock
    of exploration theory (Whitehead 1991; Koenig & Simmons 1993; Kakade 2003): a
    random walk needs on the order of 2^n steps to reach the end, while an agent whose
    planner values untried actions optimistically needs on the order of n^2. Model:
    :func:`reset_chain_model`.

    ## Action Space
    ``Discrete(2)``; which action goes forward depends on the state.

    ## Observation Space
    ``Discrete(n_states)``: the position, 0 = the start.

    ## Rewards
    1 for the forward action in the last state (which stays there); 0 otherwise. The
    optimal gain is 1 per step.

    ## Starting State
    State 0.

    ## Episode End
    Never: a continuing task. ``qorl/ResetChain-v0`` truncates after 5000 steps.

    ## Arguments
    ``n_states`` (default 50), ``layout_seed`` (default 0): the seed of the per-state
    choice of the forward action.
    """

    def __init__(self, n_states: int = N_STATES, layout_seed: int = 0) -> None:
        self.layout_seed = layout_seed
        super().__init__(reset_chain_model(n_states, layout_seed))
