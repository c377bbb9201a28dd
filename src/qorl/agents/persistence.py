"""Loading agents: :func:`load_agent` rebuilds what :meth:`Agent.save` wrote.

The file (:mod:`qorl.agents.agent_file`) holds the header (format, format version,
the qorl version that wrote it, agent class, sizes, ``get_config()``, the
Generator's bit-generator state) and ``state_dict()``: model counts, Q, the PS queue,
VI's sweep position, exploration counters, step and update counters, the tabulated
potential. Loading uses only the persistence contract declared on
:class:`~qorl.agents.base.Agent`: ``cls(n_states, n_actions, **config)``, then
``load_state_dict``, then the rng; a loaded agent continues bit-identically to the
original.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from qorl._validation import check_discrete_env
from qorl.agents.actor_critic import ActorCriticAgent
from qorl.agents.agent_file import AgentFile, read_agent_file
from qorl.agents.base import Agent
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent
from qorl.agents.scale_free import is_auto

_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")

#: The factor qorl 0.2.0 and 0.3.0 used for every agent's ``epsilon="auto"`` (files and
#: logs of those versions record no factor and are read with this one).
EPSILON_PER_SCALE_0_3_0: float = 0.05

#: The agent classes an agent file may name.
AGENT_CLASSES: dict[str, type[QLearningAgent] | type[ModelBasedAgent] | type[ActorCriticAgent]] = {
    "QLearningAgent": QLearningAgent,
    "ModelBasedAgent": ModelBasedAgent,
    "ActorCriticAgent": ActorCriticAgent,
}


def agent_file_info(path: str | Path) -> AgentFile:
    """What an agent file holds (header and arrays), checked as a container.

    ``info.qorl_version`` is the qorl version that wrote it (``"unknown"`` for files
    written before versions were recorded). ValueError naming the file if it is not a
    readable qorl agent file.
    """
    return read_agent_file(path)


def _check_env(file: AgentFile, env: gym.Env[Any, Any]) -> None:
    """ValueError unless ``env``'s spaces are the saved agent's (SB3's check_for_correct_spaces)."""
    name = f"agent file {str(file.path)!r}"
    try:
        n_states, n_actions = check_discrete_env(env)
    except ValueError as exc:
        raise ValueError(f"{name} cannot be used with this env: {exc}") from None
    if (n_states, n_actions) != (file.n_states, file.n_actions):
        raise ValueError(
            f"{name} holds an agent for Discrete({file.n_states}) observations and "
            f"Discrete({file.n_actions}) actions, but the env has observation_space "
            f"{env.observation_space} and action_space {env.action_space}"
        )


def _generator(rng_state: dict[str, Any]) -> np.random.Generator:
    name = str(rng_state["bit_generator"])
    if name not in _BIT_GENERATORS:
        raise ValueError(f"unknown bit generator {name!r}")
    bit_gen = getattr(np.random, name)()
    bit_gen.state = rng_state
    return np.random.Generator(bit_gen)


def with_recorded_epsilon_factor(config: Mapping[str, Any]) -> dict[str, Any]:
    """An agent config with the bonus factor its ``"auto"`` epsilon ran with.

    Configs written before the factor was recorded (qorl 0.2.0, 0.3.0: saved agent
    files and ``qorl learn`` logs) had one factor for every agent,
    :data:`EPSILON_PER_SCALE_0_3_0`; a config that records its
    factor, or has a numeric epsilon, is returned unchanged (as a new dict).
    """
    upgraded = dict(config)
    if is_auto(upgraded.get("epsilon")) and "epsilon_per_scale" not in upgraded:
        upgraded["epsilon_per_scale"] = EPSILON_PER_SCALE_0_3_0
    return upgraded


def _upgraded(file: AgentFile) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The saved config and arrays, with what older files left out set to what they ran
    with: no ``q_init`` (qorl 0.1.0): every value was a number, Q started at 0; a
    Q-learning agent without ``alpha_schedule`` (qorl 0.1.0, 0.2.0): a constant step,
    its ``q_init="auto"`` meant 0, and its reward scale held no optimistic value; an
    ``"auto"`` epsilon without its factor (0.2.0, 0.3.0): 0.05 S."""
    defaults = {} if file.agent_class == "ActorCriticAgent" else {"q_init": 0.0}
    config = with_recorded_epsilon_factor({**defaults, **file.config})
    arrays = dict(file.arrays)
    if file.agent_class == "QLearningAgent" and "alpha_schedule" not in config:
        config["alpha_schedule"] = "constant"
        if config["q_init"] == "auto":
            config["q_init"] = 0.0
        scale = arrays.get("reward_scale")
        if scale is not None and np.shape(scale) == (4,):
            arrays["reward_scale"] = np.append(scale, 0.0)
    return config, arrays


def load_agent(path: str | Path, env: gym.Env[Any, Any] | None = None) -> Agent:
    """Load an agent saved by ``agent.save(path)``.

    With ``env``, its spaces must be the saved agent's (``Discrete(n_states)``
    observations and ``Discrete(n_actions)`` actions, starting at 0), as
    Stable-Baselines3's ``check_for_correct_spaces`` checks.

    Raises a one-line ValueError naming the file if it is missing, not an ``.npz``
    archive, damaged, not a qorl agent file, of an unknown format version, incomplete
    (the message names what is missing) or inconsistent, or does not fit ``env``.
    """
    file = read_agent_file(path)
    name = f"agent file {str(file.path)!r}"
    cls = AGENT_CLASSES.get(file.agent_class)
    if cls is None:
        raise ValueError(f"{name} holds an unknown agent class {file.agent_class!r}")
    if env is not None:
        _check_env(file, env)
    try:
        potential = file.arrays.get("potential")
        config, arrays = _upgraded(file)
        agent = cls(file.n_states, file.n_actions, potential=potential, seed=0, **config)
        agent.load_state_dict(arrays)
        agent.rng = _generator(file.rng_state)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        detail = " ".join(str(exc).split())
        raise ValueError(f"{name} is corrupt: {detail}") from exc
    return agent
