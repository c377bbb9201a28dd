"""Observation encoding and the potential Phi, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from qorl.envs.cupfinder import (
    N_ACTIONS,
    N_STATES,
    NOT_SEEN,
    decode,
    encode,
    potential,
    potential_table,
)
from qorl.envs.cupfinder.codec import cell_coordinates


def test_sizes() -> None:
    assert N_STATES == 189 == 3 * 3 * 21
    assert N_ACTIONS == 6
    assert NOT_SEEN == 20


def test_encode_by_hand() -> None:
    assert encode(0, 0, 0) == 0
    assert encode(0, 0, 20) == 20
    assert encode(0, 1, 0) == 21
    assert encode(1, 0, 0) == 63
    assert encode(2, 2, 20) == 188
    assert encode(1, 2, 7) == (3 * 1 + 2) * 21 + 7 == 112


def test_round_trip_all_189() -> None:
    seen = set()
    for front in range(3):
        for back in range(3):
            for cell in range(21):
                obs = encode(front, back, cell)
                assert decode(obs) == (front, back, cell)
                seen.add(obs)
    assert seen == set(range(189))


def test_cell_coordinates() -> None:
    assert cell_coordinates(20) is None
    assert cell_coordinates(0) == (-2, 3)  # top-left: far left
    assert cell_coordinates(2) == (0, 3)  # top centre
    assert cell_coordinates(17) == (0, 0)  # bottom centre: straight ahead, close
    assert cell_coordinates(19) == (2, 0)  # bottom right


def test_potential_by_hand() -> None:
    # Phi = 6 - |x| - y when seen, 0 when not seen (paper, Eq. 4)
    assert potential(encode(0, 0, 17)) == 6.0
    assert potential(encode(2, 1, 2)) == 3.0
    assert potential(encode(0, 0, 0)) == 1.0
    assert potential(encode(1, 1, 15)) == 4.0
    assert potential(encode(0, 0, 11)) == 6.0 - 1 - 1
    assert potential(encode(2, 2, 20)) == 0.0


def test_potential_table() -> None:
    table = potential_table()
    assert table.shape == (189,) and table.dtype == np.float64
    assert all(table[s] == potential(s) for s in range(189))
    assert table.min() == 0.0 and table.max() == 6.0
    # 20 seen cells per sonar pair; Phi > 0 exactly when seen
    assert int((table > 0).sum()) == 9 * 20
    # sum over the 20 cells of one sonar pair: 6*20 - sum|x| * 4 - sum y * 5 = 120 - 24 - 30
    assert table[:21].sum() == 66.0


@pytest.mark.parametrize("args", [(3, 0, 0), (0, -1, 0), (0, 0, 21), (0.5, 0, 0), (True, 0, 0)])
def test_encode_rejects(args: tuple) -> None:
    with pytest.raises(ValueError):
        encode(*args)


@pytest.mark.parametrize("obs", [-1, 189, 1.0, "3"])
def test_decode_rejects(obs: object) -> None:
    with pytest.raises(ValueError, match="obs"):
        decode(obs)  # type: ignore[arg-type]


def test_task_spec_is_the_codec_and_the_env() -> None:
    import gymnasium as gym

    import qorl  # noqa: F401  (registers the env)
    from qorl.envs.cupfinder import CupFinderEnv, TaskSpec, task_spec
    from qorl.envs.cupfinder.codec import HORIZON, N_ACTIONS, N_MEMORY_STATES, N_STATES

    plain, memory = task_spec(), task_spec(memory=4)
    assert isinstance(plain, TaskSpec)
    assert (plain.n_observations, plain.n_actions, plain.horizon) == (189, 6, 500)
    assert (memory.n_observations, memory.n_actions) == (216, 6)
    assert (N_STATES, N_MEMORY_STATES, N_ACTIONS, HORIZON) == (189, 216, 6, 500)
    assert np.array_equal(plain.potential, potential_table())
    assert np.array_equal(memory.potential, potential_table(4))
    assert not plain.potential.flags.writeable
    assert gym.spec("qorl/CupFinder-v0").max_episode_steps == plain.horizon
    env = CupFinderEnv(memory=4)
    assert env.task.n_observations == env.observation_space.n == 216
    assert env.task.n_actions == env.action_space.n == 6
    plain.check_sizes(189, 6)
    with pytest.raises(ValueError, match="robot has 216 observations and 6 actions"):
        plain.check_sizes(216, 6, what="robot")


def test_compiled_observe_is_encode() -> None:
    from qorl.envs.cupfinder.codec import (
        N_MEMORY_CELLS,
        SightingMemory,
        encode_memory,
        memory_update,
        observe,
        pack,
    )

    mem = np.zeros(2, dtype=np.int64)
    for front in range(3):
        for back in range(3):
            for cell in range(21):
                out = np.array([front, back, cell], dtype=np.int64)
                assert observe(out, mem, 0) == encode(front, back, cell)
                assert pack(front, back, cell, N_MEMORY_CELLS) == encode_memory(front, back, cell)
    # the compiled memory and SightingMemory follow one rule, step by step
    cells = np.random.default_rng(3).choice([20, 20, 20, 0, 7, 14, 19], size=300)
    tracker = SightingMemory(3)
    mem[:] = 0
    for k, cell in enumerate(cells):
        memory_update(int(cell), mem)
        want = observe(np.array([1, 2, cell], dtype=np.int64), mem, 3)
        assert tracker.observe(1, 2, int(cell), first=k == 0) == want
        assert (tracker.side, tracker.age) == (int(mem[0]), int(mem[1]))
