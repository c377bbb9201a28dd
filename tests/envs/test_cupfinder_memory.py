"""The opt-in memory of the last sighting: encoding, env, potential, compiled path."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import qorl  # noqa: F401  (registers the env)
from qorl.envs.cupfinder import CupFinderEnv, potential_table
from qorl.envs.cupfinder.codec import (
    N_MEMORY_STATES,
    NOT_SEEN,
    SIDE_CENTRE,
    SIDE_LEFT,
    SIDE_NONE,
    SIDE_RIGHT,
    SightingMemory,
    decode,
    decode_memory,
    encode_memory,
    n_states,
    side_of,
)
from qorl.envs.cupfinder.codec import potential_table as memory_potential_table


def test_encoding_round_trips_and_is_dense() -> None:
    seen = set()
    for front in range(3):
        for back in range(3):
            for cell in range(21):
                sides = range(4) if cell == NOT_SEEN else [SIDE_NONE]
                for side in sides:
                    obs = encode_memory(front, back, cell, side)
                    assert decode_memory(obs) == (front, back, cell, side)
                    seen.add(obs)
    assert seen == set(range(N_MEMORY_STATES)) and N_MEMORY_STATES == 216
    assert n_states(0) == 189 and n_states(4) == 216
    with pytest.raises(ValueError, match="side"):
        encode_memory(0, 0, NOT_SEEN, 4)
    with pytest.raises(ValueError, match="obs"):
        decode_memory(216)


def test_sides_of_the_image_columns() -> None:
    assert [side_of(c) for c in range(5)] == [1, 1, 2, 3, 3]
    assert side_of(17) == SIDE_CENTRE and side_of(15) == SIDE_LEFT and side_of(19) == SIDE_RIGHT


def test_sighting_memory_remembers_the_side_for_k_actions() -> None:
    mem = SightingMemory(3)
    assert mem.reset(NOT_SEEN) == NOT_SEEN  # nothing seen yet
    assert mem.update(5) == 5  # row 1, column 0: left
    assert [mem.update(NOT_SEEN) for _ in range(4)] == [21, 21, 21, NOT_SEEN]
    assert mem.update(9) == 9 and mem.update(NOT_SEEN) == NOT_SEEN + SIDE_RIGHT
    with pytest.raises(ValueError, match="steps"):
        SightingMemory(0)


def test_potential_is_zero_for_remembered_sides() -> None:
    table = memory_potential_table(4)
    assert table.shape == (216,)
    for s in range(216):
        front, back, cell, side = decode_memory(s)
        memoryless = potential_table()[(3 * front + back) * 21 + cell]
        assert table[s] == memoryless
    assert np.array_equal(memory_potential_table(0), potential_table())


def test_memory_changes_only_the_observation() -> None:
    plain = gym.make("qorl/CupFinder-v0")
    memo = gym.make("qorl/CupFinder-v0", memory=4)
    assert memo.observation_space == gym.spaces.Discrete(216)
    actions = np.random.default_rng(5).integers(6, size=400)
    o1, i1 = plain.reset(seed=21)
    o2, i2 = memo.reset(seed=21)
    tracker = SightingMemory(4)
    assert o2 == encode_memory(*decode(o1), side=i2["memory"])
    assert tracker.reset(i1["cell"]) == decode_memory(o2)[2] + decode_memory(o2)[3]
    remembered = 0
    for a in actions:
        o1, r1, t1, u1, i1 = plain.step(int(a))
        o2, r2, t2, u2, i2 = memo.step(int(a))
        assert (r1, t1, u1, i1["pose"]) == (r2, t2, u2, i2["pose"])
        front, back, cell, side = decode_memory(o2)
        assert (front, back, cell) == decode(o1) and side == i2["memory"]
        assert tracker.update(i1["cell"]) == (cell if side == 0 else NOT_SEEN + side)
        remembered += side > 0
        if t1 or u1:
            o1, i1 = plain.reset()
            o2, i2 = memo.reset()
            tracker.reset(i1["cell"])
    assert remembered > 0  # the memory was used on this trajectory


def test_memory_argument_is_checked() -> None:
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="memory"):
            CupFinderEnv(memory=bad)  # type: ignore[arg-type]


def test_robot_template_memory_matches_the_simulator() -> None:
    import importlib.util
    from pathlib import Path

    from qorl.envs.cupfinder.codec import encode

    path = Path(__file__).resolve().parents[2] / "examples" / "robot_template.py"
    spec = importlib.util.spec_from_file_location("robot_template_memory", path)
    assert spec is not None and spec.loader is not None
    template = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(template)
    cells = [NOT_SEEN, 12, NOT_SEEN, NOT_SEEN, 3, NOT_SEEN, NOT_SEEN, NOT_SEEN, NOT_SEEN]

    class Scripted(gym.Env):  # type: ignore[type-arg]
        observation_space = gym.spaces.Discrete(189)
        action_space = gym.spaces.Discrete(6)

        def reset(self, *, seed: Any = None, options: Any = None) -> Any:
            self.k = 0
            return encode(1, 0, cells[0]), {}

        def step(self, action: Any) -> Any:
            self.k += 1
            return encode(1, 0, cells[self.k]), 0.0, False, False, {}

    env = template.MemoryRobotEnv(Scripted(), 2)
    assert env.observation_space == gym.spaces.Discrete(216)
    observed = [env.reset()[0]] + [env.step(0)[0] for _ in cells[1:]]
    sides = [0, 0, SIDE_CENTRE, SIDE_CENTRE, 0, SIDE_RIGHT, SIDE_RIGHT, 0, 0]
    assert observed == [encode_memory(1, 0, c, s) for c, s in zip(cells, sides, strict=True)]
