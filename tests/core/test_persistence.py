"""The persistence contract: declared on Agent, the only thing save/load use; the file
records the qorl version; files of format version 1 written before that (committed
fixtures, made by ``data/write_old_agent_files.py`` with qorl 0.1.0), and Q-learning
files of qorl 0.2.0 (before its optimism and unbiased step), load and continue
exactly; damaged, foreign and incomplete files give one line naming the file."""

from __future__ import annotations

import json
import shutil
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import qorl
from qorl._version import __version__
from qorl.agents.agent_file import UNKNOWN_VERSION, read_agent_file
from qorl.agents.base import Agent
from qorl.agents.persistence import agent_file_info, load_agent
from qorl.agents.q_learning import QLearningAgent
from qorl.agents.registry import METHODS, make_agent

DATA = Path(__file__).resolve().parent / "data"
V1_FILES = sorted(DATA.glob("agent_v1_*.qorl"))


def _continue(agent: Agent, expected: dict[str, Any]) -> list[int]:
    """The 40 steps of data/write_old_agent_files.py after the save, on ``agent``."""
    rng = np.random.default_rng(2)
    state, actions = int(expected["start_state"]), []
    for _ in range(40):
        reward, nxt, terminated = float(rng.normal()), int(rng.integers(12)), rng.random() < 0.1
        action = agent.act(state)
        actions.append(action)
        agent.observe(state, action, reward, nxt, bool(terminated))
        agent.plan(max_updates=3)
        state = 0 if terminated else nxt
    return actions


def test_there_are_v1_fixtures() -> None:
    assert {p.stem for p in V1_FILES} == {"agent_v1_q", "agent_v1_dyna", "agent_v1_ps_de_tr"}


def _assert_continues_as_recorded(agent: Agent, path: Path) -> None:
    """The loaded ``agent`` does what the old code recorded beside ``path`` (.json)."""
    expected = json.loads(path.with_suffix(".json").read_text())
    assert _continue(agent, expected) == expected["actions"]
    np.testing.assert_array_equal(agent.q, np.array(expected["q"]))
    assert (agent.steps, agent.updates) == (expected["steps"], expected["updates"])


@pytest.mark.parametrize("path", V1_FILES, ids=[p.stem for p in V1_FILES])
def test_a_version_1_file_of_qorl_0_1_0_loads_and_continues_exactly(path: Path) -> None:
    with zipfile.ZipFile(path) as z:
        header = json.loads(np.load(z.open("header.npy"), allow_pickle=False)[()])
    assert header["version"] == 1 and "qorl_version" not in header  # written by old code
    info = agent_file_info(path)
    assert info.format_version == 1 and info.qorl_version == UNKNOWN_VERSION == "unknown"
    agent = load_agent(path)
    # an old file held every setting as a number; the initial Q was always explicit;
    # its Q-learning had a constant step
    constant = {"alpha_schedule": "constant"} if info.agent_class == "QLearningAgent" else {}
    assert agent.get_config() == {**header["config"], "q_init": 0.0, **constant}
    _assert_continues_as_recorded(agent, path)


def test_a_q_learning_file_of_qorl_0_2_0_keeps_its_constant_step_and_no_optimism() -> None:
    path = DATA / "agent_0.2.0_q.qorl"
    info = agent_file_info(path)
    assert info.qorl_version == "0.2.0" and "alpha_schedule" not in info.config
    agent = load_agent(path)
    assert isinstance(agent, QLearningAgent)
    assert agent.get_config() == {**info.config, "alpha_schedule": "constant"}
    assert agent.get_config()["tau"] == "auto" and not agent.auto["q_init"]
    _assert_continues_as_recorded(agent, path)


@pytest.mark.parametrize("method", ["q", "ps_de"])
def test_a_file_of_qorl_0_3_0_keeps_the_bonus_factor_it_ran_with(method: str) -> None:
    path = DATA / f"agent_0.3.0_{method}.qorl"
    info = agent_file_info(path)
    assert info.qorl_version == "0.3.0" and info.config["epsilon"] == "auto"
    assert "epsilon_per_scale" not in info.config
    agent = load_agent(path)
    assert agent.get_config() == {**info.config, "epsilon_per_scale": 0.05}
    _assert_continues_as_recorded(agent, path)


def test_the_0_3_0_model_based_file_would_continue_otherwise_with_todays_factor(
    tmp_path: Path,
) -> None:
    """The check above can fail: read with today's default factor, the file's agent
    acts differently in the 40 recorded steps."""
    path = DATA / "agent_0.3.0_ps_de.qorl"
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(str(arrays["header"][()]))
    header["config"]["epsilon_per_scale"] = qorl.exploration.EPSILON_PER_SCALE
    arrays["header"] = np.array(json.dumps(header))
    target = tmp_path / "todays_factor.qorl"
    with open(target, "wb") as f:
        np.savez(f, **arrays)
    agent = load_agent(target)
    assert agent.get_config()["epsilon_per_scale"] == 0.04
    expected = json.loads(path.with_suffix(".json").read_text())
    assert _continue(agent, expected) != expected["actions"]


def _rewrite(source: Path, target: Path, drop: str | None = None, header_drop: str = "") -> Path:
    """A copy of ``source`` without the array ``drop`` or the header field ``header_drop``."""
    with np.load(source, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    if drop is not None:
        del arrays[drop]
    if header_drop:
        header = json.loads(str(arrays["header"][()]))
        del header[header_drop]
        arrays["header"] = np.array(json.dumps(header))
    with open(target, "wb") as f:
        np.savez(f, **arrays)
    return target


@pytest.mark.parametrize(
    ("drop", "header_drop", "missing"),
    [
        ("planner.q", "", "'planner.q'"),
        ("model.edges", "", "'model.edges'"),
        ("explorer.counts", "", "'explorer.counts'"),
        (None, "rng", "'rng'"),
        (None, "config", "'config'"),
    ],
)
def test_an_incomplete_version_1_file_fails_naming_the_file_and_what_is_missing(
    tmp_path: Path, drop: str | None, header_drop: str, missing: str
) -> None:
    bad = _rewrite(DATA / "agent_v1_ps_de_tr.qorl", tmp_path / "incomplete.qorl", drop, header_drop)
    with pytest.raises(ValueError) as info:
        load_agent(bad)
    message = str(info.value)
    assert "\n" not in message and "incomplete.qorl" in message and missing in message, message


def test_a_new_file_records_the_qorl_version(tmp_path: Path) -> None:
    path = tmp_path / "agent.qorl"
    make_agent("ps", 4, 2, seed=0).save(path)
    assert qorl.__version__ == __version__
    assert agent_file_info(path).qorl_version == __version__
    assert read_agent_file(path).format_version == 1


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        (b"\x00garbage" * 10, "not an .npz archive"),
        (b"", "not an .npz archive"),
        (b"PK\x03\x04" + b"\x00" * 50, "not an .npz archive"),  # a zip signature, no archive
    ],
)
def test_garbage_gets_one_line_naming_the_file(
    tmp_path: Path, content: bytes, expected: str
) -> None:
    path = tmp_path / "junk.npz"
    path.write_bytes(content)
    with pytest.raises(ValueError) as info:
        qorl.load_agent(path)
    message = str(info.value)
    assert "junk.npz" in message and expected in message and "\n" not in message, message
    assert "allow_pickle" not in message


def test_damaged_and_foreign_archives_get_one_line(tmp_path: Path) -> None:
    good = tmp_path / "good.qorl"
    make_agent("ps+de", 6, 2, seed=0).save(good)
    truncated = tmp_path / "truncated.qorl"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, header=np.array([{"format": "qorl-agent"}], dtype=object))
    text_zip = tmp_path / "text.zip"
    with zipfile.ZipFile(text_zip, "w") as z:
        z.writestr("readme.txt", "hello")
    for path, expected in [
        (truncated, "truncated.qorl"),
        (pickled, "pickled Python objects"),
        (text_zip, "no header"),
    ]:
        with pytest.raises(ValueError) as info:
            qorl.load_agent(path)
        message = str(info.value)
        assert path.name in message and expected in message and "\n" not in message, message
        assert "allow_pickle" not in message


def test_load_agent_checks_the_env_spaces(tmp_path: Path) -> None:
    path = tmp_path / "lake.qorl"
    make_agent("ps", 16, 4, seed=0).save(path)
    agent = load_agent(path, env=gym.make("FrozenLake-v1"))
    assert (agent.n_states, agent.n_actions) == (16, 4)
    with pytest.raises(ValueError, match=r"lake\.qorl.*Discrete\(16\).*Discrete\(48\)"):
        load_agent(path, env=gym.make("CliffWalking-v1"))
    with pytest.raises(ValueError, match=r"lake\.qorl.*observation_space .*Box\("):
        load_agent(path, env=gym.make("CartPole-v1"))


def test_the_contract_is_declared_on_the_base_class() -> None:
    assert {"get_config", "state_dict", "load_state_dict"} <= Agent.__abstractmethods__
    assert "save" not in Agent.__abstractmethods__  # save is built on the contract

    class Incomplete(Agent):  # everything but the persistence contract
        pass

    with pytest.raises(TypeError, match="get_config"):
        Incomplete()  # type: ignore[abstract]


@pytest.mark.parametrize("method", METHODS)
def test_save_uses_only_the_contract(method: str, tmp_path: Path) -> None:
    agent = make_agent(method, 5, 2, seed=1, potential=np.ones(5) if "tr" in method else None)
    for s in range(5):
        agent.observe(s, agent.act(s), 1.0, (s + 1) % 5, s == 4)
    agent.plan(max_updates=7)
    path = tmp_path / "a.qorl"
    agent.save(path)
    file = read_agent_file(path)
    assert file.config == agent.get_config()
    assert file.rng_state == agent.rng.bit_generator.state
    state = agent.state_dict()
    assert file.arrays.keys() == state.keys()
    for key, value in state.items():
        np.testing.assert_array_equal(file.arrays[key], value, err_msg=key)


def _same(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("method", METHODS)
def test_load_state_dict_checks_everything_first(method: str) -> None:
    """A state that does not fit leaves the agent as it was; missing and unexpected
    arrays are named."""
    agent = make_agent(method, 6, 2, seed=3, potential=np.arange(6.0) if "tr" in method else None)
    for s in range(6):
        agent.observe(s, agent.act(s), 0.5, (s + 2) % 6, False)
        agent.plan(max_updates=2)
    before = agent.state_dict()
    last_key = sorted(before)[-1]
    broken = dict(before)
    broken[last_key] = np.full((99, 99), -7)  # the last array checked is wrong
    with pytest.raises(ValueError):
        agent.load_state_dict(broken)
    assert _same(agent.state_dict(), before)
    with pytest.raises(ValueError, match="unexpected array.*'extra'"):
        agent.load_state_dict({**before, "extra": np.zeros(1)})
    with pytest.raises(ValueError, match="lacks the array.*'counters'"):
        agent.load_state_dict({k: v for k, v in before.items() if k != "counters"})
    assert _same(agent.state_dict(), before)
    fresh = make_agent(method, 6, 2, seed=3, potential=np.arange(6.0) if "tr" in method else None)
    fresh.load_state_dict(before)
    assert _same(fresh.state_dict(), before)


def test_a_copy_of_a_fixture_is_not_changed_by_loading(tmp_path: Path) -> None:
    copy = shutil.copy(DATA / "agent_v1_q.qorl", tmp_path / "q.qorl")
    before = Path(copy).read_bytes()
    load_agent(copy)
    assert Path(copy).read_bytes() == before
