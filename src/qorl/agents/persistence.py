"""Loading agents: :func:`load_agent` rebuilds what :meth:`Agent.save` wrote.

The file (:mod:`qorl.agents.agent_file`) holds the header (format, format version,
the qorl version that wrote it, agent class, sizes, ``get_config()``, the
Generator's bit-generator state) and ``state_dict()``: model counts, Q, the PS queue,
VI's sweep position, exploration counters, step and update counters, the tabulated
potential. Loading uses only the persistence contract declared on
:class:`~qorl.agents.base.Agent`: ``cls(n_states, n_actions, **config)``, then
``load_state_dict``, then the rng; a loaded agent continues bit-identically to the
original. A file of an older qorl is read through :mod:`qorl.agents.compat` first.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from qorl._validation import check_discrete_env
from qorl.agents.actor_critic import ActorCriticAgent
from qorl.agents.agent_file import AgentFile, read_agent_file
from qorl.agents.base import Agent
from qorl.agents.compat import (
    EPSILON_PER_SCALE_0_3_0,
    upgrade_agent_file,
    with_recorded_epsilon_factor,
)
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent

__all__ = [
    "AGENT_CLASSES",
    "EPSILON_PER_SCALE_0_3_0",  # re-exported from qorl.agents.compat
    "agent_file_info",
    "load_agent",
    "with_recorded_epsilon_factor",  # re-exported from qorl.agents.compat
]

_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")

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
        config, arrays = upgrade_agent_file(file)  # what older versions left out
        agent = cls(file.n_states, file.n_actions, potential=potential, seed=0, **config)
        agent.load_state_dict(arrays)
        agent.rng = _generator(file.rng_state)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        detail = " ".join(str(exc).split())
        raise ValueError(f"{name} is corrupt: {detail}") from exc
    return agent
