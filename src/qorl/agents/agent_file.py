"""The agent file: one ``.npz`` archive with a JSON header (reading and writing).

This module knows the container and nothing of the agent classes: what goes in is
what :class:`qorl.agents.base.Agent` declares for persistence (``get_config()``,
``state_dict()`` and the Generator's state), so :meth:`Agent.save` writes through
:func:`write_agent_file` and :func:`qorl.agents.persistence.load_agent` reads
through :func:`read_agent_file`.

Header (a JSON string stored as the array ``header``)
-----------------------------------------------------
``format``        ``"qorl-agent"``
``version``       format version, :data:`FORMAT_VERSION`
``qorl_version``  the ``qorl.__version__`` that wrote the file (absent from files of
                  qorl 0.1.0, which read back as ``"unknown"``)
``class``         the agent's class name (``QLearningAgent``, ``ModelBasedAgent``)
``n_states``, ``n_actions``  the sizes of its spaces
``config``        ``agent.get_config()``: constructor keyword arguments
``rng``           the bit-generator state of ``agent.rng``
``potential``     whether the arrays hold a tabulated potential

Every other array of the archive is one entry of ``agent.state_dict()``.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qorl._version import __version__

#: The ``format`` field of the header.
FORMAT = "qorl-agent"
#: The format version written by this code. Version 1 gained the optional
#: ``qorl_version`` field; files without it read back as "unknown".
FORMAT_VERSION = 1
#: What ``qorl_version`` reads as for files that do not record it.
UNKNOWN_VERSION = "unknown"

_REQUIRED = ("class", "n_states", "n_actions", "config", "rng")


@dataclass(frozen=True)
class AgentFile:
    """The contents of an agent file, checked as a container (not as an agent)."""

    path: Path
    format_version: int
    qorl_version: str
    """The qorl version that wrote the file, or ``"unknown"``."""
    agent_class: str
    n_states: int
    n_actions: int
    config: dict[str, Any]
    rng_state: dict[str, Any]
    arrays: dict[str, np.ndarray]
    """``state_dict()`` of the saved agent."""


def _name(path: Path) -> str:
    return f"agent file {str(path)!r}"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    if "allow_pickle" in text:  # numpy's advice would be wrong here: qorl never pickles
        return "it holds pickled Python objects, which no qorl agent file does"
    return text


def write_agent_file(
    path: str | Path,
    *,
    agent_class: str,
    n_states: int,
    n_actions: int,
    config: Mapping[str, Any],
    rng_state: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
) -> None:
    """Write an agent file at exactly ``path``, atomically (a temporary file renamed)."""
    path = Path(path)
    if "header" in arrays:
        raise ValueError("an agent's state_dict must not hold an array named 'header'")
    header: dict[str, Any] = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "qorl_version": __version__,
        "class": agent_class,
        "n_states": int(n_states),
        "n_actions": int(n_actions),
        "config": dict(config),
        "rng": dict(rng_state),
        "potential": "potential" in arrays,
    }
    contents: dict[str, Any] = dict(arrays)
    contents["header"] = np.array(json.dumps(header))
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **contents)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_agent_file(path: str | Path) -> AgentFile:
    """Read and check an agent file; a one-line ValueError naming the file otherwise.

    Refused: a missing file, anything that is not a zip archive, a damaged archive,
    a foreign ``.npz`` (no qorl header), a corrupt header, an unknown format version,
    and a header that lacks one of its fields (the message names it).
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{_name(path)} does not exist")
    if path.is_dir():
        raise ValueError(f"{_name(path)} is a directory")
    try:
        is_zip = zipfile.is_zipfile(path)
    except OSError as exc:
        raise ValueError(f"{_name(path)} cannot be read: {_one_line(exc)}") from exc
    if not is_zip:
        raise ValueError(f"{_name(path)} is not a qorl agent file (not an .npz archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # zipfile / numpy raise many kinds for damaged data
        raise ValueError(f"{_name(path)} is damaged: {_one_line(exc)}") from exc
    if "header" not in arrays:
        raise ValueError(f"{_name(path)} is not a qorl agent file (no header)")
    try:
        header = json.loads(str(arrays.pop("header")[()]))
    except (ValueError, TypeError, IndexError) as exc:
        raise ValueError(f"{_name(path)} has a corrupt header: {_one_line(exc)}") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        found = header.get("format") if isinstance(header, dict) else None
        raise ValueError(f"{_name(path)} is not a qorl agent file (format {found!r})")
    if header.get("version") != FORMAT_VERSION:
        raise ValueError(
            f"{_name(path)} has format version {header.get('version')!r}, "
            f"this qorl reads version {FORMAT_VERSION}"
        )
    missing = [key for key in _REQUIRED if key not in header]
    if missing:
        raise ValueError(
            f"{_name(path)} is incomplete: its header lacks {', '.join(map(repr, missing))}"
        )
    shaped = header.get("potential", "potential" in arrays)  # absent from early files
    if shaped != ("potential" in arrays):
        raise ValueError(
            f"{_name(path)} is corrupt: the header says potential={shaped!r} but the file "
            f"{'lacks' if shaped else 'holds'} the potential array"
        )
    try:
        return AgentFile(
            path=path,
            format_version=int(header["version"]),
            qorl_version=str(header.get("qorl_version", UNKNOWN_VERSION)),
            agent_class=str(header["class"]),
            n_states=int(header["n_states"]),
            n_actions=int(header["n_actions"]),
            config=dict(header["config"]),
            rng_state=dict(header["rng"]),
            arrays=arrays,
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{_name(path)} has a corrupt header: {_one_line(exc)}") from exc
