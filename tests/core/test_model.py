"""TabularModel: ML estimates, terminal records, predecessors, batches, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from qorl.model.tabular import TabularModel


def test_probabilities_and_mean_rewards_by_hand() -> None:
    m = TabularModel(3, 2)
    m.update(0, 1, 1.0, 2, False)
    m.update(0, 1, 3.0, 2, False)
    m.update(0, 1, -2.0, 1, False)
    m.update(0, 1, 5.0, 2, True)  # same s' but terminal: a distinct record
    nexts, probs, rewards, terms = m.transitions(0, 1)
    assert nexts.tolist() == [1, 2, 2]
    assert terms.tolist() == [False, False, True]
    np.testing.assert_allclose(probs, [0.25, 0.5, 0.25])
    np.testing.assert_allclose(rewards, [-2.0, 2.0, 5.0])
    assert m.visits(0, 1) == 4
    assert m.visits(0, 0) == 0
    assert m.n_transitions == 3
    assert m.n_observed == 1
    assert m.version == 4
    # predecessors of 2: only the non-terminal record counts
    s, a, p = m.predecessors(2)
    assert s.tolist() == [0] and a.tolist() == [1]
    np.testing.assert_allclose(p, [0.5])
    empty = m.transitions(1, 0)
    assert all(x.size == 0 for x in empty)


def test_batch_equals_sequential_and_grows() -> None:
    rng = np.random.default_rng(5)
    n = 500  # more than the initial capacity: exercises regrowth
    s = rng.integers(0, 40, n)
    a = rng.integers(0, 3, n)
    r = rng.normal(size=n)
    s2 = rng.integers(0, 40, n)
    t = rng.random(n) < 0.2
    one = TabularModel(40, 3)
    for i in range(n):
        one.update(int(s[i]), int(a[i]), float(r[i]), int(s2[i]), bool(t[i]))
    batch = TabularModel(40, 3)
    batch.update_batch(s, a, r, s2, t)
    d1, d2 = one.state_dict(), batch.state_dict()
    for key in d1:
        np.testing.assert_array_equal(d1[key], d2[key], err_msg=key)
    distinct = {(int(s[i]), int(a[i]), int(s2[i]), bool(t[i])) for i in range(n)}
    assert batch.n_transitions == len(distinct)


def test_memory_grows_with_transitions_not_states_squared() -> None:
    m = TabularModel(1_000_000, 1)  # dense p(s'|s,a) would need 10^12 entries
    m.update(0, 0, 0.0, 999_999, False)
    assert m.nbytes < 40_000_000  # per-pair arrays (~28 bytes each) + a few edge rows


@pytest.mark.parametrize(
    ("args", "word"),
    [
        ((3, 0, 0.0, 0, False), "state"),
        ((-1, 0, 0.0, 0, False), "state"),
        ((0, 2, 0.0, 0, False), "action"),
        ((0, 0, 0.0, 3, False), "next_state"),
        ((0, 0, float("nan"), 0, False), "reward"),
        ((0, 0, float("inf"), 0, False), "reward"),
        ((0, 0, 0.0, 0, "yes"), "terminal"),
        ((0.5, 0, 0.0, 0, False), "state"),
    ],
)
def test_bad_update_raises_and_changes_nothing(args: tuple, word: str) -> None:
    m = TabularModel(3, 2)
    m.update(1, 1, 1.0, 2, False)
    before = m.state_dict()
    with pytest.raises(ValueError, match=word):
        m.update(*args)
    after = m.state_dict()
    for key in before:
        np.testing.assert_array_equal(before[key], after[key])


def test_bad_batch_raises_and_changes_nothing() -> None:
    m = TabularModel(3, 2)
    with pytest.raises(ValueError, match=r"reward\[1\]"):
        m.update_batch([0, 1, 2], [0, 0, 0], [0.0, np.nan, 1.0], [1, 1, 1], [False, False, False])
    with pytest.raises(ValueError, match=r"next_state\[2\] = 3"):
        m.update_batch([0, 1, 2], [0, 0, 0], [0.0, 0.0, 1.0], [1, 1, 3], [False, False, False])
    with pytest.raises(ValueError, match="length"):
        m.update_batch([0, 1], [0, 0, 0], [0.0, 0.0, 1.0], [1, 1, 1], [False, False, False])
    assert m.n_transitions == 0 and m.version == 0 and m.n_experiences == 0


def test_bad_sizes() -> None:
    with pytest.raises(ValueError, match="n_states"):
        TabularModel(0, 2)
    with pytest.raises(ValueError, match="n_actions"):
        TabularModel(2, -1)


def test_state_dict_round_trip_and_corruption() -> None:
    m = TabularModel(4, 2)
    m.update_batch([0, 1, 2], [1, 0, 1], [0.5, 1.0, -1.0], [1, 2, 3], [False, False, True])
    again = TabularModel.from_state_dict(4, 2, m.state_dict())
    assert again.transitions(0, 1)[0].tolist() == [1]
    assert again.version == 3 and again.n_transitions == 3
    bad = m.state_dict()
    bad["edges"] = bad["edges"].copy()
    bad["edges"][0, 0] = 99  # next state out of range
    with pytest.raises(ValueError, match="inconsistent"):
        TabularModel.from_state_dict(4, 2, bad)


def test_predecessor_index_across_snapshot_rebuilds() -> None:
    """Predecessors (snapshot + recent records) match a naive count at every stage."""
    rng = np.random.default_rng(9)
    m = TabularModel(25, 2)
    counts = np.zeros((25, 2, 25))  # non-terminal counts
    n = np.zeros((25, 2))
    rebuilt = False
    for i in range(1500):
        s, a, s2 = int(rng.integers(25)), int(rng.integers(2)), int(rng.integers(25))
        t = bool(rng.random() < 0.1)
        m.update(s, a, float(rng.normal()), s2, t)
        n[s, a] += 1
        counts[s, a, s2] += 0 if t else 1
        rebuilt = rebuilt or int(m._sizes[2]) > 0
        if i % 97 == 0 or i == 1499:
            for target in range(25):
                ss, aa, p = m.predecessors(target)
                expect = [(x, y) for x in range(25) for y in range(2) if counts[x, y, target] > 0]
                assert list(zip(ss.tolist(), aa.tolist(), strict=True)) == expect
                np.testing.assert_allclose(p, [counts[x, y, target] / n[x, y] for x, y in expect])
    assert rebuilt  # the snapshot was built at least once
    assert 0 < int(m._sizes[3]) < m.n_transitions  # and some records are recent again


@pytest.mark.parametrize(
    ("column", "bad", "message"),
    [
        (0, 7, r"state must be in \[0, 5\), got state\[2\] = 7"),
        (1, -1, r"action must be in \[0, 2\), got action\[2\] = -1"),
        (2, np.inf, r"reward must be finite, got reward\[2\] = inf"),
        (2, np.nan, r"reward must be finite, got reward\[2\] = nan"),
        (3, 5, r"next_state must be in \[0, 5\), got next_state\[2\] = 5"),
    ],
)
def test_batch_with_one_bad_element_in_the_middle_leaves_the_model_unchanged(
    column: int, bad: float, message: str
) -> None:
    m = TabularModel(5, 2)
    m.update_batch(
        [0, 1, 2, 3], [0, 1, 0, 1], [0.5, -1.0, 2.0, 0.0], [1, 2, 3, 4], [False, False, True, False]
    )
    before = m.state_dict()
    columns: list[list] = [
        [0, 1, 2, 3, 4],
        [1, 1, 0, 0, 1],
        [1.0, 1.0, 1.0, 1.0, 1.0],
        [4, 3, 2, 1, 0],
        [False, False, False, True, False],
    ]
    columns[column][2] = bad  # the middle element of five; the others are valid
    arrays = [np.array(c) for c in columns]
    with pytest.raises(ValueError, match=message):
        m.update_batch(*arrays)
    after = m.state_dict()
    assert before.keys() == after.keys()
    for key in before:
        np.testing.assert_array_equal(before[key], after[key], err_msg=key)
    assert m.version == 4 and m.n_experiences == 4
    # the same batch with the bad element fixed goes in whole
    arrays[column][2] = columns[column][1] if column != 2 else 1.0
    m.update_batch(*arrays)
    assert m.version == 9 and m.n_experiences == 9


def test_batch_rejects_non_bool_terminal_and_non_integer_indices_unchanged() -> None:
    m = TabularModel(3, 2)
    m.update(0, 0, 1.0, 1, False)
    before = m.state_dict()
    with pytest.raises(ValueError, match="terminal must be a bool array, got dtype int64"):
        m.update_batch([0, 1, 2], [0, 0, 0], [0.0, 0.0, 0.0], [1, 1, 1], np.array([0, 1, 0]))
    with pytest.raises(ValueError, match="state must be an integer array, got dtype float64"):
        m.update_batch([0, 1.5, 2], [0, 0, 0], [0.0, 0.0, 0.0], [1, 1, 1], [False] * 3)
    with pytest.raises(ValueError, match=r"reward must be an array of real numbers, got dtype <U1"):
        m.update_batch([0, 1, 2], [0, 0, 0], ["a", "b", "c"], [1, 1, 1], [False] * 3)
    for key, value in m.state_dict().items():
        np.testing.assert_array_equal(before[key], value, err_msg=key)


def test_memory_grows_with_distinct_transitions_only() -> None:
    """Repeating known transitions costs no memory; each new one costs one record
    (48 bytes of capacity, doubled when full), independent of n_states."""
    rng = np.random.default_rng(2)
    for n_states in (100, 10_000):
        m = TabularModel(n_states, 4)
        base = m.nbytes
        assert (
            base == 64 * 48 + n_states * 4 * 24 + n_states * 12 + 8 + 32
        )  # 64 records + per-pair + per-state
        s = rng.integers(0, n_states, 1000)
        a = rng.integers(0, 4, 1000)
        s2 = rng.integers(0, n_states, 1000)
        m.update_batch(s, a, np.zeros(1000), s2, np.zeros(1000, dtype=bool))
        grown = m.nbytes
        n_records = m.n_transitions
        capacity = m.view().edges.shape[0]
        assert n_records >= 990 and capacity < 2 * n_records  # doubling: < 2x the records
        assert grown - base == (capacity - 64) * 48
        for _ in range(3):  # the same 1000 experiences again: new counts, no new records
            m.update_batch(s, a, np.ones(1000), s2, np.zeros(1000, dtype=bool))
        assert m.nbytes == grown and m.n_transitions == n_records
