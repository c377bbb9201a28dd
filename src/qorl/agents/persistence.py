"""Saving and loading agents: one ``.npz`` file with a JSON header.

The file holds a header (format name ``qorl-agent``, format version, agent class,
all hyperparameters, the Generator's bit-generator state) and every array needed to
continue: model counts, Q, the PS queue, VI sweep position, exploration counters,
step and update counters, the tabulated potential. A loaded agent continues
bit-identically to the original.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from qorl.agents.base import Agent
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent

#: The ``format`` field of the header.
FORMAT = "qorl-agent"
#: The format version written by this code.
FORMAT_VERSION = 1

_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")

_CLASSES: dict[str, type[QLearningAgent] | type[ModelBasedAgent]] = {
    "QLearningAgent": QLearningAgent,
    "ModelBasedAgent": ModelBasedAgent,
}


def save_agent(agent: Agent, path: str | Path) -> None:
    """Write ``agent`` to ``path`` (exactly that name; replaced atomically)."""
    if not isinstance(agent, (QLearningAgent, ModelBasedAgent)):
        raise ValueError(
            f"agent must be a QLearningAgent or ModelBasedAgent, got {type(agent).__name__}"
        )
    path = Path(path)
    header: dict[str, Any] = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "class": type(agent).__name__,
        "n_states": agent.n_states,
        "n_actions": agent.n_actions,
        "config": agent._config(),
        "rng": agent.rng.bit_generator.state,
        "potential": agent.shaping is not None,
    }
    arrays = agent._arrays()
    arrays["header"] = np.array(json.dumps(header))
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)  # type: ignore[arg-type]
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_agent(path: str | Path) -> Agent:
    """Load an agent saved by ``agent.save(path)``.

    Raises ValueError naming the file if it is missing, corrupt, not a qorl agent
    file, or of an unknown format version.
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError as exc:
        raise ValueError(f"agent file {str(path)!r} does not exist") from exc
    except Exception as exc:  # zipfile / numpy raise many kinds for corrupt data
        raise ValueError(
            f"agent file {str(path)!r} is not a readable qorl agent file: {exc}"
        ) from exc
    if not isinstance(arrays, dict) or "header" not in arrays:
        raise ValueError(f"agent file {str(path)!r} is not a qorl agent file (no header)")
    try:
        header = json.loads(str(arrays.pop("header")[()]))
    except (ValueError, TypeError) as exc:
        raise ValueError(f"agent file {str(path)!r} has a corrupt header: {exc}") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(
            f"agent file {str(path)!r} is not a qorl agent file "
            f"(format {header.get('format') if isinstance(header, dict) else None!r})"
        )
    if header.get("version") != FORMAT_VERSION:
        raise ValueError(
            f"agent file {str(path)!r} has format version {header.get('version')!r}, "
            f"this qorl reads version {FORMAT_VERSION}"
        )
    cls = _CLASSES.get(str(header.get("class")))
    if cls is None:
        raise ValueError(
            f"agent file {str(path)!r} holds an unknown agent class {header.get('class')!r}"
        )
    try:
        config = dict(header["config"])
        potential = arrays.get("potential")
        shaped = header.get("potential", potential is not None)  # absent from early files
        if shaped != (potential is not None):
            raise ValueError(
                f"the header says potential={shaped!r} but the file "
                f"{'lacks' if shaped else 'holds'} the potential array"
            )
        agent = cls(
            int(header["n_states"]), int(header["n_actions"]), potential=potential, seed=0, **config
        )
        agent._restore(arrays)
        rng_state = header["rng"]
        name = str(rng_state["bit_generator"])
        if name not in _BIT_GENERATORS:
            raise ValueError(f"unknown bit generator {name!r}")
        bit_gen = getattr(np.random, name)()
        bit_gen.state = rng_state
        agent.rng = np.random.Generator(bit_gen)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        raise ValueError(f"agent file {str(path)!r} is corrupt: {exc}") from exc
    return agent
