"""Claim: Prioritized Sweeping's priority rule (the paper's Algorithm 1).

* After a backup of (sp, ap) whose change delta is propagated, each predecessor
  (s~, a~) of sp is queued at priority **P = p(sp | s~, a~) * delta**; here with p < 1.
* A promotion only **raises** a queued priority (increase-key), never lowers it.
* Pairs are **popped in priority order**, highest first.

Observed through the public planner API only (``promote``, ``plan``, ``priority``,
``queue_length``, ``q``, ``updates``): a pop is seen as the one Q entry that a
``plan(max_updates=1)`` changes. Every model here is built so that each expected value
is an exact binary fraction or a one-step product, computed by hand below.

Broken on purpose (2026-12-15, on scratch copies of ``qorl/planning/_kernels.py``, see
"Claims guarded by tests" in docs/experiments.md), each test failed:

* heap comparisons reversed (a min-heap, so PS sweeps lowest priority first):
  ``test_pops_come_in_priority_order`` popped the predecessors in the order k = 1, 2, 3,
  5, 8 instead of 8, 5, 3, 2, 1; ``test_a_promotion_never_lowers_a_priority`` failed too
  (a promoted pair, priority +inf, was no longer popped first);
* the priority computed as the change alone (p dropped):
  ``test_priority_is_transition_probability_times_change`` failed with
  ``assert 2.0 == (0.25 * 2.0)``;
* increase-key replaced by "always set": ``test_a_promotion_never_lowers_a_priority``
  ("high first") failed with ``assert 0.5 == 2.0``.
"""

from __future__ import annotations

import numpy as np
import pytest

from qorl import PrioritizedSweeping, TabularModel

GAMMA = 0.95
THETA = 1e-4


def planner_behind(model: TabularModel) -> PrioritizedSweeping:
    """A planner built on the empty model (nothing queued); the caller fills the model."""
    assert model.n_observed == 0
    return PrioritizedSweeping(model, gamma=GAMMA, theta=THETA)


@pytest.mark.slow
def test_priority_is_transition_probability_times_change() -> None:
    # (0,0) -> 1 once and -> 2 three times: p(1|0,0) = 1/4. (1,0) ends with reward 2.
    model = TabularModel(4, 1)
    ps = planner_behind(model)
    model.update(0, 0, 0.0, 1, False)
    for _ in range(3):
        model.update(0, 0, 0.0, 2, False)
    model.update(1, 0, 2.0, 3, True)
    ps.promote(1, 0)
    assert ps.plan(max_updates=1) == 1
    assert ps.q[1, 0] == 2.0  # delta = |2 - 0| = 2
    assert ps.queue_length == 1
    assert ps.priority(0, 0) == 0.25 * 2.0  # P = p(1|0,0) * delta = 1/4 * 2
    assert ps.priority(2, 0) is None  # not a predecessor of state 1


@pytest.mark.slow
@pytest.mark.parametrize("order", ["high first", "low first"])
def test_a_promotion_never_lowers_a_priority(order: str) -> None:
    # (0,0) -> 1 or -> 2, each with p = 1/2; (1,0) ends with reward 4, (2,0) with 1:
    # backing up (1,0) offers (0,0) priority 1/2 * 4 = 2, backing up (2,0) offers 1/2.
    model = TabularModel(4, 1)
    ps = planner_behind(model)
    model.update(0, 0, 0.0, 1, False)
    model.update(0, 0, 0.0, 2, False)
    model.update(1, 0, 4.0, 3, True)
    model.update(2, 0, 1.0, 3, True)
    offers = {1: 0.5 * 4.0, 2: 0.5 * 1.0}
    sequence = (1, 2) if order == "high first" else (2, 1)
    expected = []
    for s in sequence:
        ps.promote(s, 0)
        assert ps.plan(max_updates=1) == 1  # the promoted pair, at the top
        assert ps.q[s, 0] == {1: 4.0, 2: 1.0}[s]
        expected.append(offers[s])
        assert ps.priority(0, 0) == max(expected)  # raised or kept, never lowered
    assert ps.queue_length == 1
    assert ps.priority(0, 0) == 2.0
    # an explicit promotion is the highest priority there is
    ps.promote(0, 0)
    assert ps.priority(0, 0) == np.inf


@pytest.mark.slow
def test_pops_come_in_priority_order() -> None:
    # State 8 ends with reward 1. Predecessors s = 0..4 reach 8 with p = k/8 (k of 8
    # experiences; the others go to the dead end 9, which ends with reward 0), first
    # seen in a shuffled order so that insertion order is not priority order.
    n_pred = 5
    k_of = {0: 3, 1: 8, 2: 1, 3: 5, 4: 2}  # state -> k, p(8|s,0) = k/8
    model = TabularModel(11, 1)
    ps = planner_behind(model)
    for s in range(n_pred):
        for j in range(8):
            model.update(s, 0, 0.0, 8 if j < k_of[s] else 9, False)
    model.update(8, 0, 1.0, 10, True)
    model.update(9, 0, 0.0, 10, True)
    ps.promote(8, 0)
    assert ps.plan(max_updates=1) == 1 and ps.q[8, 0] == 1.0  # delta = 1
    for s in range(n_pred):
        assert ps.priority(s, 0) == k_of[s] / 8 * 1.0
    assert ps.queue_length == n_pred
    popped = []
    for _ in range(n_pred):
        before = np.array(ps.q)
        assert ps.plan(max_updates=1) == 1
        changed = np.flatnonzero(np.array(ps.q)[:, 0] != before[:, 0])
        assert changed.size == 1
        s = int(changed[0])
        assert ps.q[s, 0] == k_of[s] / 8 * GAMMA * 1.0  # its backup: p * gamma * V(8)
        popped.append(s)
    assert [k_of[s] for s in popped] == sorted(k_of.values(), reverse=True)
    assert ps.queue_length == 0 and ps.plan() == 0
