"""Planners: hand-computed backups, convergence to a naive VI's fixed point, anytime resume."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qorl.model.tabular import TabularModel
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.planning.value_iteration import ValueIteration

from ._reference import dense_model, naive_value_iteration

PLANNERS = [PrioritizedSweeping, ValueIteration]
FLOAT_SLACK = 1e-9
#: The planner property tests run at least 200 examples (more under a larger profile).
PROPERTY = settings(max_examples=max(200, settings.default.max_examples))


def bound(planner: type, gamma: float, theta: float) -> float:
    """The documented bounds: PS 2*gamma*theta/(1-gamma), VI gamma*theta/(1-gamma)."""
    factor = 2.0 if planner is PrioritizedSweeping else 1.0
    return factor * gamma * theta / (1.0 - gamma) + FLOAT_SLACK


@st.composite
def mdps(draw: st.DrawFn) -> tuple[int, int, list[tuple[int, int, float, int, bool]], float, float]:
    n_states = draw(st.integers(1, 7))
    n_actions = draw(st.integers(1, 3))
    exp = st.tuples(
        st.integers(0, n_states - 1),
        st.integers(0, n_actions - 1),
        st.floats(-5, 5, allow_nan=False, allow_infinity=False),
        st.integers(0, n_states - 1),
        st.booleans(),
    )
    experiences = draw(st.lists(exp, min_size=1, max_size=60))
    gamma = draw(st.sampled_from([0.0, 0.5, 0.9, 0.95]))
    theta = draw(st.sampled_from([1e-8, 1e-5, 1e-4, 1e-2]))
    return n_states, n_actions, experiences, gamma, theta


def build(n_states: int, n_actions: int, experiences: list) -> TabularModel:
    m = TabularModel(n_states, n_actions)
    for s, a, r, s2, t in experiences:
        m.update(s, a, r, s2, t)
    return m


@pytest.mark.parametrize("planner", PLANNERS)
@PROPERTY
@given(mdps())
def test_converges_to_naive_fixed_point(planner: type, case: tuple) -> None:
    n_states, n_actions, experiences, gamma, theta = case
    model = build(n_states, n_actions, experiences)
    q_star = naive_value_iteration(*dense_model(n_states, n_actions, experiences), gamma)
    p = planner(model, gamma, theta)
    p.plan()
    assert np.abs(p.q - q_star).max() <= bound(planner, gamma, theta)
    assert p.plan() == 0  # PS: queue empty; VI: converged -> nothing left to do


@PROPERTY
@given(mdps(), st.integers(1, 7))
def test_ps_interleaved_with_model_updates_converges(case: tuple, chunk: int) -> None:
    """As in the agents: update the model, promote the pair, plan a little; finally plan out."""
    n_states, n_actions, experiences, gamma, theta = case
    model = TabularModel(n_states, n_actions)
    ps = PrioritizedSweeping(model, gamma, theta)
    for s, a, r, s2, t in experiences:
        model.update(s, a, r, s2, t)
        ps.promote(s, a)
        ps.plan(max_updates=chunk)
    ps.plan()
    q_star = naive_value_iteration(*dense_model(n_states, n_actions, experiences), gamma)
    assert np.abs(ps.q - q_star).max() <= bound(PrioritizedSweeping, gamma, theta)


@PROPERTY
@given(mdps(), st.integers(1, 7))
def test_vi_interleaved_with_model_updates_converges(case: tuple, chunk: int) -> None:
    n_states, n_actions, experiences, gamma, theta = case
    model = TabularModel(n_states, n_actions)
    vi = ValueIteration(model, gamma, theta)
    for s, a, r, s2, t in experiences:
        model.update(s, a, r, s2, t)
        vi.plan(max_updates=chunk)
    vi.plan()
    assert vi.converged
    q_star = naive_value_iteration(*dense_model(n_states, n_actions, experiences), gamma)
    assert np.abs(vi.q - q_star).max() <= bound(ValueIteration, gamma, theta)


@pytest.mark.parametrize("planner", PLANNERS)
@PROPERTY
@given(mdps(), st.integers(1, 5))
def test_stopped_and_resumed_equals_uninterrupted(planner: type, case: tuple, step: int) -> None:
    n_states, n_actions, experiences, gamma, theta = case
    whole = planner(build(n_states, n_actions, experiences), gamma, theta)
    total = whole.plan()
    pieces = planner(build(n_states, n_actions, experiences), gamma, theta)
    done = 0
    for _ in range(100_000):
        d = pieces.plan(max_updates=step)
        done += d
        if d == 0:
            break
    assert done == total == whole.updates == pieces.updates
    np.testing.assert_array_equal(pieces.q, whole.q)


def test_one_expected_backup_by_hand() -> None:
    # (0,0) -> 1 w.p. 2/3 with rewards 1 and 2 (mean 1.5); -> terminal 2 w.p. 1/3, reward 3.
    # Q(1, .) = [0.5, 4.0] from terminal transitions only.
    m = TabularModel(3, 2)
    m.update(1, 0, 0.5, 2, True)
    m.update(1, 1, 4.0, 2, True)
    ps = PrioritizedSweeping(m, gamma=0.9, theta=0.0)
    ps.plan()
    np.testing.assert_allclose(ps.q[1], [0.5, 4.0])
    m.update(0, 0, 1.0, 1, False)
    m.update(0, 0, 2.0, 1, False)
    m.update(0, 0, 3.0, 2, True)
    expected = (2 / 3) * (1.5 + 0.9 * 4.0) + (1 / 3) * 3.0  # = 4.4
    ps.promote(0, 0)
    assert ps.plan(max_updates=1) == 1  # exactly one backup
    assert ps.q[0, 0] == pytest.approx(expected, abs=1e-12)
    assert ps.q[0, 1] == 0.0  # never observed: stays at 0
    # VI sweeps in first-seen order: (1,0), (1,1), (0,0) -> three backups suffice
    vi = ValueIteration(m, gamma=0.9, theta=0.0)
    assert vi.plan(max_updates=3) == 3
    assert vi.q[0, 0] == pytest.approx(expected, abs=1e-12)
    assert vi.q[0, 1] == 0.0


def test_max_condition_fix_propagates_a_dropped_max() -> None:
    """Q(1,0) is the max, then drops below Q(1,1): V(1) falls from 1 to 0.5.

    The paper's rule skips propagation (Q(1,0) is no longer the max), leaving
    Q(0,0) = 0.95 * 1; the fix propagates the change of V(1).
    """
    m = TabularModel(3, 2)
    m.update(0, 0, 0.0, 1, False)
    m.update(1, 0, 1.0, 2, True)
    m.update(1, 1, 0.5, 2, True)
    ps = PrioritizedSweeping(m, gamma=0.95, theta=1e-4)
    tol = bound(PrioritizedSweeping, 0.95, 1e-4)
    ps.plan()
    assert ps.q[0, 0] == pytest.approx(0.95, abs=tol)
    for _ in range(3):
        m.update(1, 0, -1.0, 2, True)  # mean reward of (1,0) becomes -0.5
    ps.promote(1, 0)
    ps.plan()
    assert ps.q[1, 0] == pytest.approx(-0.5, abs=tol)
    assert ps.q[0, 0] == pytest.approx(0.95 * 0.5, abs=tol)  # without the fix: 0.95


def test_promote_goes_to_the_top_and_queue_priorities() -> None:
    m = TabularModel(3, 1)
    m.update(0, 0, 0.0, 1, False)
    m.update(1, 0, 1.0, 2, True)
    ps = PrioritizedSweeping(m, gamma=0.5, theta=0.0)  # queues the observed pairs
    assert ps.queue_length == 2 and ps.priority(0, 0) == np.inf and ps.priority(1, 0) == np.inf
    ps2 = PrioritizedSweeping(TabularModel(3, 1), gamma=0.5, theta=0.0)
    ps2.model.update(0, 0, 0.0, 1, False)
    ps2.model.update(1, 0, 1.0, 2, True)
    ps2.promote(1, 0)
    assert ps2.plan(max_updates=1) == 1
    assert ps2.q[1, 0] == 1.0
    assert ps2.priority(0, 0) == 1.0  # p(1|0,0) * delta = 1 * 1
    ps2.plan()
    assert ps2.q[0, 0] == pytest.approx(0.5, abs=bound(PrioritizedSweeping, 0.5, 0.0))
    assert ps2.queue_length == 0
    # a promoted pair is backed up next, ahead of others at equal (infinite) priority
    m3 = TabularModel(4, 1)
    for s in range(3):
        m3.update(s, 0, float(s + 1), 3, True)
    ps3 = PrioritizedSweeping(m3, gamma=0.5, theta=0.0)
    for i, s in enumerate((2, 0, 1)):
        ps3.promote(s, 0)
        assert ps3.plan(max_updates=1) == 1
        assert ps3.q[s, 0] == s + 1
        assert np.count_nonzero(ps3.q[:3, 0]) == i + 1


def test_deadline_in_the_past_does_nothing_and_far_deadline_finishes() -> None:
    rng = np.random.default_rng(1)
    exps = [
        (
            int(rng.integers(10)),
            int(rng.integers(2)),
            float(rng.normal()),
            int(rng.integers(10)),
            False,
        )
        for _ in range(100)
    ]
    for planner in PLANNERS:
        p = planner(build(10, 2, exps), 0.9, 1e-6)
        assert p.plan(deadline=time.perf_counter() - 1.0) == 0
        ref = planner(build(10, 2, exps), 0.9, 1e-6)
        total = ref.plan()
        assert p.plan(deadline=time.perf_counter() + 3600.0) == total
        np.testing.assert_array_equal(p.q, ref.q)


def test_vi_idles_when_converged_until_the_model_changes() -> None:
    m = TabularModel(2, 1)
    m.update(0, 0, 1.0, 1, False)
    m.update(1, 0, 0.0, 1, True)
    vi = ValueIteration(m, 0.5, 1e-9)
    assert vi.plan() > 0 and vi.converged
    assert vi.plan() == 0
    m.update(1, 0, 2.0, 1, True)  # mean of (1,0): 1.0
    assert not vi.converged
    assert vi.plan() > 0
    assert vi.q[0, 0] == pytest.approx(1.0 + 0.5 * 1.0, abs=bound(ValueIteration, 0.5, 1e-9))


def test_q_is_read_only() -> None:
    for planner in PLANNERS:
        p = planner(TabularModel(2, 2))
        with pytest.raises(ValueError):
            p.q[0, 0] = 1.0


@pytest.mark.parametrize("planner", PLANNERS)
def test_bad_parameters(planner: type) -> None:
    m = TabularModel(2, 2)
    for gamma in (-0.1, 1.5, float("nan"), "0.9"):
        with pytest.raises(ValueError, match="gamma"):
            planner(m, gamma=gamma)
    for theta in (-1e-4, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="theta"):
            planner(m, theta=theta)
    p = planner(m)
    with pytest.raises(ValueError, match="max_updates"):
        p.plan(max_updates=-1)
    with pytest.raises(ValueError, match="max_updates"):
        p.plan(max_updates=2.5)
    with pytest.raises(ValueError, match="deadline"):
        p.plan(deadline=float("nan"))
    with pytest.raises(ValueError, match="model"):
        planner("not a model")


def test_promote_out_of_range() -> None:
    ps = PrioritizedSweeping(TabularModel(2, 2))
    with pytest.raises(ValueError, match="state"):
        ps.promote(2, 0)
    with pytest.raises(ValueError, match="action"):
        ps.promote(0, 2)
    assert ps.queue_length == 0


@pytest.mark.parametrize("interleaved", [False, True])
def test_ps_on_a_larger_model_with_index_rebuilds(interleaved: bool) -> None:
    """Enough records (1200 experiences) that the predecessor snapshot is rebuilt."""
    rng = np.random.default_rng(4)
    n_states, n_actions, gamma, theta = 40, 3, 0.9, 1e-6
    exps = [
        (
            int(rng.integers(n_states)),
            int(rng.integers(n_actions)),
            float(rng.normal()),
            int(rng.integers(n_states)),
            bool(rng.random() < 0.05),
        )
        for _ in range(1200)
    ]
    model = TabularModel(n_states, n_actions)
    ps = PrioritizedSweeping(model, gamma, theta)
    for s, a, r, s2, t in exps:
        model.update(s, a, r, s2, t)
        ps.promote(s, a)
        if interleaved:
            ps.plan(max_updates=5)
    ps.plan()
    assert int(model._sizes[2]) > 0
    q_star = naive_value_iteration(*dense_model(n_states, n_actions, exps), gamma)
    assert np.abs(ps.q - q_star).max() <= bound(PrioritizedSweeping, gamma, theta)


@pytest.mark.parametrize("planner", PLANNERS)
def test_deadline_stops_a_plan_that_would_never_end_and_resumes_exactly(planner: type) -> None:
    """gamma = 1 on a rewarding 2-cycle: values grow forever, so only the deadline stops
    ``plan``. Each call stops after a whole backup; the backups done by the deadline-bound
    calls equal, bit for bit, the same number done in one budgeted call; with both a
    budget and a deadline, the budget binds first when it is smaller."""

    def cycle() -> TabularModel:
        m = TabularModel(2, 2)
        m.update(0, 0, 1.0, 1, False)
        m.update(1, 0, 1.0, 0, False)
        m.update(1, 1, 0.5, 1, False)
        return m

    p = planner(cycle(), gamma=1.0, theta=0.0)
    counts = [p.plan(deadline=time.perf_counter() + 0.005) for _ in range(3)]
    assert all(c > 0 for c in counts) and p.updates == sum(counts)
    if planner is PrioritizedSweeping:
        assert p.queue_length > 0  # stopped by the clock, not by an empty queue
    else:
        assert not p.converged
    ref = planner(cycle(), gamma=1.0, theta=0.0)
    assert ref.plan(max_updates=sum(counts)) == sum(counts)
    np.testing.assert_array_equal(p.q, ref.q)
    assert p.plan(max_updates=7, deadline=time.perf_counter() + 3600.0) == 7
    assert ref.plan(max_updates=7) == 7
    np.testing.assert_array_equal(p.q, ref.q)
    assert p.q[0, 0] > 10.0  # it really kept going (V grows by about 1 per cycle)


@pytest.mark.parametrize("planner", PLANNERS)
def test_thousands_of_one_backup_resumes_equal_one_uninterrupted_plan(planner: type) -> None:
    """A larger model (40 x 3, 1200 experiences, predecessor snapshot rebuilt): resuming
    after every single backup, thousands of times, ends bit-identical to one plan()."""
    rng = np.random.default_rng(8)
    exps = [
        (
            int(rng.integers(40)),
            int(rng.integers(3)),
            float(rng.normal()),
            int(rng.integers(40)),
            bool(rng.random() < 0.05),
        )
        for _ in range(1200)
    ]
    whole = planner(build(40, 3, exps), 0.95, 1e-6)
    total = whole.plan()
    pieces = planner(build(40, 3, exps), 0.95, 1e-6)
    calls = 0
    while pieces.plan(max_updates=1) == 1:
        calls += 1
    assert calls == total > 2000
    np.testing.assert_array_equal(pieces.q, whole.q)
    assert pieces.updates == whole.updates == total
