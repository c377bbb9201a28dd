"""Discretizing continuous observations: edges, clipping, infinite bounds, index round trip."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qorl.envs.discretize import CARTPOLE_BOXES, BoxEncoder, BoxesObservation, discretize


def test_edges_by_hand() -> None:
    enc = BoxEncoder([[0.0, 1.0], [-1.0]])  # 3 x 2 boxes
    assert enc.bins == (3, 2) and enc.n_states == 6
    # first dimension: (-inf, 0) [0, 1) [1, inf); second: (-inf, -1) [-1, inf)
    assert enc.encode([-0.5, -2.0]) == 0
    assert enc.encode([-0.5, 5.0]) == 1
    assert enc.encode([0.0, -2.0]) == 2  # an edge belongs to the box above it
    assert enc.encode([0.999, -1.0]) == 3
    assert enc.encode([1.0, -1.5]) == 4
    assert enc.encode((7.0, 0.0)) == 5


def test_clipping_outside_the_edges() -> None:
    enc = BoxEncoder([[-0.8, 0.8]])
    assert enc.encode([-1e30]) == enc.encode([-0.81]) == 0
    assert enc.encode([1e30]) == enc.encode([0.8]) == 2
    assert enc.encode([math.inf]) == 2 and enc.encode([-math.inf]) == 0


def test_an_empty_edge_list_is_one_box_and_ignores_the_dimension() -> None:
    enc = BoxEncoder([[], [0.0]])
    assert enc.n_states == 2
    assert enc.encode([123.0, -1.0]) == enc.encode([-9.0, -1.0]) == 0


def _naive(edges: list[list[float]], x: list[float]) -> int:
    boxes = [
        int(np.searchsorted(np.array(e), v, side="right")) for e, v in zip(edges, x, strict=True)
    ]
    return int(np.ravel_multi_index(boxes, [len(e) + 1 for e in edges]))


_edge_lists = st.lists(
    st.lists(st.floats(-100, 100), min_size=0, max_size=5, unique=True).map(sorted),
    min_size=1,
    max_size=4,
)


@settings(max_examples=200, deadline=None)
@given(edges=_edge_lists, data=st.data())
def test_encode_matches_a_naive_reference_and_round_trips(edges: list[list[float]], data) -> None:  # type: ignore[no-untyped-def]
    enc = BoxEncoder(edges)
    x = data.draw(st.lists(st.floats(-200, 200), min_size=len(edges), max_size=len(edges)))
    index = enc.encode(x)
    assert index == _naive(edges, x)
    lows, highs = enc.bounds(index)
    assert all(
        lo <= v < hi for lo, v, hi in zip(lows, x, highs, strict=True)
    )  # the point is in its box
    assert enc.encode(list(enc.center(index))) == index
    assert enc.boxes(index) == tuple(
        int(np.searchsorted(np.array(e), v, side="right")) for e, v in zip(edges, x, strict=True)
    )


def test_every_index_round_trips() -> None:
    enc = BoxEncoder(CARTPOLE_BOXES)
    assert enc.bins == (3, 3, 6, 3) and enc.n_states == 162
    centers = [enc.center(i) for i in range(enc.n_states)]
    assert [enc.encode(c) for c in centers] == list(range(162))
    assert enc.boxes(161) == (2, 2, 5, 2)
    assert enc.bounds(0) == ((-math.inf,) * 4, (-0.8, -0.5, math.radians(-6), math.radians(-50)))


@settings(max_examples=100, deadline=None)
@given(bins=st.lists(st.integers(1, 7), min_size=2, max_size=2), data=st.data())
def test_uniform_bins_give_gymnasiums_indices(bins: list[int], data) -> None:  # type: ignore[no-untyped-def]
    env = gym.make("MountainCar-v0")
    ours = BoxEncoder.uniform(env.observation_space.low, env.observation_space.high, bins)
    theirs = gym.wrappers.DiscretizeObservation(env, bins=tuple(bins))
    point = np.array(
        [data.draw(st.floats(-1.5, 0.9)), data.draw(st.floats(-0.1, 0.1))], dtype=np.float32
    )
    assert ours.encode(point) == theirs.observation(point)
    assert ours.n_states == theirs.observation_space.n


def test_infinite_bounds_need_edges() -> None:
    env = gym.make("CartPole-v1")  # velocities are unbounded
    with pytest.raises(ValueError, match=r"dimension 1 needs finite bounds .*\[-inf, inf\]"):
        discretize(env, 6)
    with pytest.raises(ValueError, match="dimension 3 needs finite bounds"):
        discretize(env, [3, [-0.5, 0.5], 6, 4])
    wrapped = discretize(env, CARTPOLE_BOXES)
    assert isinstance(wrapped, BoxesObservation)
    assert wrapped.observation_space == gym.spaces.Discrete(162)
    obs, _ = wrapped.reset(seed=0)
    assert 0 <= obs < 162
    for _ in range(40):
        obs, _, terminated, truncated, _ = wrapped.step(0)
        assert isinstance(obs, int) and 0 <= obs < 162
        if terminated or truncated:
            obs, _ = wrapped.reset()
    # a finite dimension may take a number of equal bins next to edges elsewhere
    mixed = discretize(env, [3, [-0.5, 0.5], 6, [-0.87, 0.87]])
    assert mixed.observation_space == gym.spaces.Discrete(162)
    assert mixed.encoder.edges[0] == pytest.approx((-1.6, 1.6))  # type: ignore[attr-defined]


def test_finite_uniform_bins_use_gymnasiums_wrapper() -> None:
    env = discretize(gym.make("MountainCar-v0"), 20)
    assert isinstance(env, gym.wrappers.DiscretizeObservation)
    assert env.observation_space == gym.spaces.Discrete(400)
    assert discretize(gym.make("MountainCar-v0"), [20, 10]).observation_space.n == 200  # type: ignore[attr-defined]


def test_discrete_envs_pass_through() -> None:
    env = gym.make("FrozenLake-v1")
    assert discretize(env) is env
    with pytest.raises(ValueError, match="already discrete"):
        discretize(env, 4)


@pytest.mark.parametrize(
    ("env_id", "name"),
    [("Blackjack-v1", "Tuple"), ("FrozenLake-v1", "MultiDiscrete")],
)
def test_other_spaces_get_a_value_error_naming_them(env_id: str, name: str) -> None:
    env = gym.make(env_id)
    if name == "MultiDiscrete":
        env.observation_space = gym.spaces.MultiDiscrete([4, 4])  # type: ignore[misc]
    with pytest.raises(ValueError, match=rf"cannot discretize observation space {name}\("):
        discretize(env, 4)
    with pytest.raises(ValueError, match=rf"must be gymnasium.spaces.Box, got {name}\("):
        BoxesObservation(env, [[0.0]])


@pytest.mark.parametrize(
    ("edges", "match"),
    [
        ([], "non-empty sequence"),
        ([[1.0, 0.0]], "strictly increasing"),
        ([[0.0, 0.0]], "strictly increasing"),
        ([[0.0, math.nan]], "finite"),
        ([[0.0, math.inf]], "finite"),
        ([["a"]], r"edges\[0\] must be a sequence of numbers"),
        ([3.0], r"edges\[0\] must be a sequence of numbers"),
    ],
)
def test_bad_edges(edges: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BoxEncoder(edges)


def test_bad_observations_and_specs() -> None:
    enc = BoxEncoder([[0.0], [0.0]])
    with pytest.raises(ValueError, match="must have 2 values, got 3"):
        enc.encode([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="NaN"):
        enc.encode([0.0, math.nan])
    with pytest.raises(ValueError, match=r"index must lie in \[0, 4\), got 4"):
        enc.boxes(4)
    env = gym.make("CartPole-v1")
    with pytest.raises(ValueError, match="give bins or edges"):
        discretize(env)
    with pytest.raises(ValueError, match=r"one entry per dimension .* \(4\), got 2"):
        discretize(env, [3, 3])
    with pytest.raises(ValueError, match=r"spec\[1\] must be a number of bins"):
        discretize(env, [3, "x", 3, 3])
    with pytest.raises(ValueError, match="has 4"):
        BoxesObservation(env, [[0.0]])
    with pytest.raises(ValueError, match=r"bins\[0\] must be a positive integer"):
        BoxEncoder.uniform([0.0], [1.0], 0)
