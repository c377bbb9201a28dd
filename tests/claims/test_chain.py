"""Claim: on a chain with the reward at the end, Prioritized Sweeping propagates the value
with about n backups, value iteration in first-seen order needs about n^2.

The chain (built directly as a :class:`qorl.TabularModel`): states 0 .. n-1, one
action; ``(s, 0) -> s + 1`` with reward 0 for ``s < n - 1``, and ``(n-1, 0)`` ends the
episode with reward 1. The pairs are first seen in the order 0, 1, ..., n-1, the order
in which a robot driving down the chain would see them. Q*(s, 0) = gamma^(n-1-s).
Worked out by hand (gamma = 0.95, theta = 1e-4, the paper's values; every value
gamma^k for k < n is far above theta for the n used here, so no propagation stops
early):

* **PS** from the one promoted pair (n-1, 0): its backup sets Q(n-1, 0) = 1, a change of
  1 > theta at the max, so its one predecessor (n-2, 0) is queued at priority
  p * delta = 1 * 1; that backup gives gamma, which queues (n-3, 0) at gamma, and so on
  down to state 0, which has no predecessor. Exactly **n** backups, then the queue is
  empty.
* **Value iteration** sweeps the observed pairs in first-seen order (Gauss-Seidel),
  which on this chain is against the flow of value: sweep k (k = 1 .. n) sets only
  Q(n-k, 0) = gamma^(k-1) (the entries before it read successors that are still 0);
  sweep n + 1 changes nothing (largest change 0 <= theta) and is the converged sweep.
  Exactly **n (n + 1)** backups.

Broken on purpose (2026-12-15, on scratch copies of the source, see "Claims guarded by
tests" in docs/experiments.md): with PS's propagation to predecessors removed (both
loops over the predecessors of sp in ``qorl/planning/_kernels.py`` skipped), PS did 1
backup instead of n and ``test_ps_propagates_the_end_reward_in_n_backups`` failed for
every n (``assert 1 == 20``); with value iteration sweeping the observed pairs in
last-seen-first order, it converged after 2n backups and
``test_vi_in_first_seen_order_needs_n_times_n_plus_1_backups`` failed for every n
(``assert 40 == (20 * (20 + 1))``), as did ``test_vi_value_reaches_state_0_only_in_sweep_n``.
"""

from __future__ import annotations

import numpy as np
import pytest

from qorl import PrioritizedSweeping, TabularModel, ValueIteration

GAMMA = 0.95
THETA = 1e-4
LENGTHS = (5, 10, 20, 40)


def chain(n: int) -> TabularModel:
    """The chain of n states (plus the terminal state n), first seen from state 0 on."""
    model = TabularModel(n + 1, 1)
    for s in range(n - 1):
        model.update(s, 0, 0.0, s + 1, False)
    model.update(n - 1, 0, 1.0, n, True)
    return model


def q_star(n: int) -> np.ndarray:
    return GAMMA ** (n - 1 - np.arange(n, dtype=np.float64))


def bound(factor: float) -> float:
    """The planners' documented bound: factor * gamma * theta / (1 - gamma)."""
    return factor * GAMMA * THETA / (1.0 - GAMMA) + 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("n", LENGTHS)
def test_ps_propagates_the_end_reward_in_n_backups(n: int) -> None:
    assert GAMMA ** (n - 1) > THETA  # the hand count assumes no propagation stops early
    model = TabularModel(n + 1, 1)
    ps = PrioritizedSweeping(model, gamma=GAMMA, theta=THETA)  # empty model: empty queue
    for s in range(n - 1):  # the same chain as chain(n), added behind the planner's back
        model.update(s, 0, 0.0, s + 1, False)
    model.update(n - 1, 0, 1.0, n, True)
    assert ps.queue_length == 0
    ps.promote(n - 1, 0)  # the one promoted pair: where the reward is
    assert ps.plan() == n
    assert ps.updates == n and ps.queue_length == 0
    np.testing.assert_allclose(ps.q[:n, 0], q_star(n), rtol=0, atol=bound(2.0))


@pytest.mark.slow
@pytest.mark.parametrize("n", LENGTHS)
def test_vi_in_first_seen_order_needs_n_times_n_plus_1_backups(n: int) -> None:
    assert GAMMA ** (n - 1) > THETA
    vi = ValueIteration(chain(n), gamma=GAMMA, theta=THETA)
    assert vi.plan() == n * (n + 1)
    assert vi.converged and vi.updates == n * (n + 1)
    np.testing.assert_allclose(vi.q[:n, 0], q_star(n), rtol=0, atol=bound(1.0))


@pytest.mark.slow
def test_vi_value_reaches_state_0_only_in_sweep_n() -> None:
    """The mechanism behind the n^2: after k full sweeps only the last k states hold value."""
    n = 10
    vi = ValueIteration(chain(n), gamma=GAMMA, theta=THETA)
    for k in range(1, n + 1):
        assert vi.plan(max_updates=n) == n
        nonzero = np.flatnonzero(vi.q[:n, 0])
        np.testing.assert_array_equal(nonzero, np.arange(n - k, n))
    assert not vi.converged
    assert vi.plan() == n and vi.converged
