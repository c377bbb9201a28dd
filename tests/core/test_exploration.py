"""Exploration: Boltzmann probabilities, directed-exploration bonus, epsilon-greedy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qorl.exploration.boltzmann import BoltzmannExploration, boltzmann_probabilities
from qorl.exploration.directed import DirectedExploration
from qorl.exploration.epsilon_greedy import EpsilonGreedy


def test_boltzmann_probabilities_by_hand() -> None:
    p = boltzmann_probabilities(np.array([0.0, math.log(2.0), math.log(3.0)]), 1.0)
    np.testing.assert_allclose(p, [1 / 6, 2 / 6, 3 / 6], rtol=1e-12)
    p = boltzmann_probabilities(np.array([1.0, 0.0]), 0.5)
    e = math.exp(2.0)
    np.testing.assert_allclose(p, [e / (e + 1), 1 / (e + 1)], rtol=1e-12)


def test_boltzmann_is_stable_for_any_scale_and_tau() -> None:
    p = boltzmann_probabilities(np.array([1e6, 1e6 - 1.0, -1e6]), 1.0)
    e = math.exp(-1.0)
    np.testing.assert_allclose(p, [1 / (1 + e), e / (1 + e), 0.0], atol=1e-15)
    p = boltzmann_probabilities(np.array([0.3, 0.3, 0.1]), 1e-300)  # ties share the mass
    np.testing.assert_allclose(p, [0.5, 0.5, 0.0])
    np.testing.assert_allclose(boltzmann_probabilities(np.array([5.0, -7.0]), np.inf), [0.5, 0.5])
    assert np.isfinite(boltzmann_probabilities(np.array([1e308, -1e308]), 1e-3)).all()
    # Q - max Q overflows to -inf here; the true gap over tau is still used
    extremes = np.array([1e308, -1e308])
    np.testing.assert_allclose(boltzmann_probabilities(extremes, 1e-3), [1.0, 0.0])
    np.testing.assert_allclose(
        boltzmann_probabilities(extremes, 1e308),
        [1 / (1 + math.exp(-2.0)), math.exp(-2.0) / (1 + math.exp(-2.0))],
    )
    np.testing.assert_allclose(boltzmann_probabilities(extremes, np.inf), [0.5, 0.5])
    rng = np.random.default_rng(0)
    picks = [BoltzmannExploration(np.inf).select(extremes, 0, rng) for _ in range(400)]
    assert 150 < sum(picks) < 250  # uniform, not stuck on one action


@pytest.mark.parametrize("tau", [0.0, -1.0, float("nan"), "1"])
def test_boltzmann_rejects_bad_tau(tau: object) -> None:
    with pytest.raises(ValueError, match="tau"):
        boltzmann_probabilities(np.zeros(3), tau)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="tau"):
        BoltzmannExploration(tau)  # type: ignore[arg-type]


def test_boltzmann_rejects_bad_q() -> None:
    with pytest.raises(ValueError, match="q_row"):
        boltzmann_probabilities(np.array([0.0, np.nan]), 1.0)


def test_boltzmann_sampling_matches_probabilities() -> None:
    q = np.array([0.0, 0.1, 0.2])
    expl = BoltzmannExploration(0.1)
    rng = np.random.default_rng(0)
    n = 20_000
    counts = np.bincount([expl.select(q, 0, rng) for _ in range(n)], minlength=3)
    p = boltzmann_probabilities(q, 0.1)
    # 5 standard deviations of a binomial count
    assert (np.abs(counts - n * p) <= 5 * np.sqrt(n * p * (1 - p))).all()


def test_directed_bonus_by_hand_including_never_tried() -> None:
    de = DirectedExploration(2, 3, epsilon=0.02, nu=0.1, tau=1.0)
    q = np.array([0.5, 0.0, -0.5])
    # step 0: nothing tried anywhere, m = 0 steps since start -> no bonus
    np.testing.assert_allclose(de.exploration_values(q, 0), q)
    de.record(0, 0)  # step 0: (0,0)
    de.record(1, 2)  # step 1: (1,2), another state
    de.record(0, 0)  # step 2: (0,0) again
    de.record(0, 1)  # step 3: (0,1)
    # now t = 4. In state 0: a=0 n=2, last at 2 -> m=2; a=1 n=1, last at 3 -> m=1;
    # a=2 never tried -> m = 4 (steps since the start), n -> nu = 0.1
    expected = q + 0.02 * np.sqrt([2 / 2, 1 / 1, 4 / 0.1])
    np.testing.assert_allclose(de.exploration_values(q, 0), expected, rtol=1e-12)
    # in state 1: only a=2 tried (at step 1): m = 3, n = 1; the others never: m = 4, n = nu
    expected1 = q + 0.02 * np.sqrt([4 / 0.1, 4 / 0.1, 3 / 1])
    np.testing.assert_allclose(de.exploration_values(q, 1), expected1, rtol=1e-12)
    assert de.counts[0].tolist() == [2, 1, 0] and de.step == 4


def test_directed_select_is_boltzmann_over_q_e() -> None:
    de = DirectedExploration(1, 2, epsilon=1.0, nu=0.5, tau=0.2)
    for _ in range(3):
        de.record(0, 0)
    q = np.array([0.4, 0.0])
    q_e = de.exploration_values(q, 0)  # [0.4 + sqrt(1/3), 0 + sqrt(3/0.5)]
    np.testing.assert_allclose(q_e, [0.4 + math.sqrt(1 / 3), math.sqrt(6.0)])
    p = boltzmann_probabilities(q_e, 0.2)
    rng = np.random.default_rng(3)
    n = 4000
    picks = sum(de.select(q, 0, rng) for _ in range(n))
    assert abs(picks - n * p[1]) <= 5 * math.sqrt(n * p[1] * p[0])


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"epsilon": -0.1}, "epsilon"),
        ({"nu": 0.0}, "nu"),
        ({"nu": 1.0}, "nu"),
        ({"tau": 0.0}, "tau"),
        ({"n_states": 0}, "n_states"),
    ],
)
def test_directed_bad_parameters(kwargs: dict, word: str) -> None:
    args = {"n_states": 2, "n_actions": 2, **kwargs}
    with pytest.raises(ValueError, match=word):
        DirectedExploration(**args)


def test_directed_record_out_of_range_changes_nothing() -> None:
    de = DirectedExploration(2, 2, tau=1.0)
    with pytest.raises(ValueError, match="action"):
        de.record(0, 2)
    assert de.step == 0 and de.counts.sum() == 0


def test_epsilon_greedy() -> None:
    q = np.array([0.0, 1.0, 1.0])
    rng = np.random.default_rng(0)
    assert all(EpsilonGreedy(0.0).select(q, 0, rng) == 1 for _ in range(20))  # ties -> lowest
    picks = np.bincount([EpsilonGreedy(1.0).select(q, 0, rng) for _ in range(3000)], minlength=3)
    assert (np.abs(picks - 1000) < 5 * math.sqrt(3000 * (1 / 3) * (2 / 3))).all()
    with pytest.raises(ValueError, match="epsilon"):
        EpsilonGreedy(1.5)
