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

Reading treats the file as untrusted input and checks, before anything is inflated:
that it is a regular file (a FIFO would block the reader, a device feed it without
end); that the archive holds only ``.npy`` members (at most :data:`MAX_MEMBERS`), a
header of at most :data:`MAX_HEADER_BYTES`; that the header's sizes claim at most
:data:`MAX_PAIRS` state-action pairs; that each member's uncompressed size (the
archive's ``ZipInfo.file_size``) and their sum fit what a file of that many pairs can
hold (:data:`BYTES_PER_PAIR` a pair plus :data:`FIXED_BYTES`), so a small file that
would inflate to gigabytes is refused unread; and that each member's own header
(dtype, shape) is a plain numeric array of at most two dimensions whose size is what
the archive says. After reading, every float value must be finite and within
:data:`MAX_ABS_VALUE` (the square of the rewards' bound
:data:`qorl._validation.MAX_ABS_REWARD`: far above any sum, mean or value of such
rewards, and far enough below the float range that planning cannot overflow); only
the keys of a priority queue may also be ``+inf`` (a pair promoted to its top).
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from qorl._validation import MAX_ABS_REWARD
from qorl._version import __version__

#: The ``format`` field of the header.
FORMAT = "qorl-agent"
#: The format version written by this code. Version 1 gained the optional
#: ``qorl_version`` field; files without it read back as "unknown".
FORMAT_VERSION = 1
#: What ``qorl_version`` reads as for files that do not record it.
UNKNOWN_VERSION = "unknown"

_REQUIRED = ("class", "n_states", "n_actions", "config", "rng")

#: Most state-action pairs a file may claim (the robot protocol's limit too: a tabular
#: agent this size takes about 0.4 GB).
MAX_PAIRS = 10_000_000
#: Uncompressed bytes a file may hold per state-action pair it claims (a model-based
#: agent keeps about 60 bytes per pair and 36 per observed transition) ...
BYTES_PER_PAIR = 1024
#: ... plus this allowance for what does not grow with the spaces.
FIXED_BYTES = 16 << 20
#: Largest uncompressed JSON header.
MAX_HEADER_BYTES = 1 << 20
#: Most members of the archive.
MAX_MEMBERS = 256
#: Largest ``|x|`` of a stored float (see the module docstring).
MAX_ABS_VALUE = MAX_ABS_REWARD**2
#: Most dimensions of a stored array (tables are 1-D or 2-D).
_MAX_NDIM = 2
#: Members holding priority-queue keys, where ``+inf`` is a value (promoted to the top
#: of the queue); everywhere else a float must be finite.
_PRIORITY_KEYS = "heap_key"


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


def _open_regular(path: Path) -> IO[bytes]:
    """Open ``path`` for reading if it is a regular file (never blocking on a FIFO)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise ValueError(f"{_name(path)} does not exist") from None
    except OSError as exc:
        raise ValueError(f"{_name(path)} cannot be read: {_one_line(exc)}") from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        if stat.S_ISDIR(mode):
            raise ValueError(f"{_name(path)} is a directory")
        raise ValueError(
            f"{_name(path)} is not a regular file (a FIFO, socket or device); an agent file "
            "is a file written by agent.save"
        )
    os.set_blocking(fd, True)
    return os.fdopen(fd, "rb")


def _member_header(fp: IO[bytes]) -> tuple[tuple[int, ...], np.dtype[Any]]:
    version = np.lib.format.read_magic(fp)  # type: ignore[no-untyped-call]
    read = {
        (1, 0): np.lib.format.read_array_header_1_0,
        (2, 0): np.lib.format.read_array_header_2_0,
    }.get(version)
    if read is None:
        raise ValueError(f"unknown .npy format version {version}")
    shape, _fortran, dtype = read(fp, max_header_size=10_000)  # type: ignore[operator]
    return tuple(int(n) for n in shape), np.dtype(dtype)


def _read_member(
    path: Path, archive: zipfile.ZipFile, info: zipfile.ZipInfo, *, header: bool
) -> np.ndarray:
    """One member, its dtype, shape and size checked before its data is inflated."""
    key = info.filename[: -len(".npy")]
    try:
        with archive.open(info) as fp:
            shape, dtype = _member_header(fp)
            start = fp.tell()
    except Exception as exc:  # zipfile / numpy raise many kinds for damaged data
        raise ValueError(f"{_name(path)} is damaged: member {key!r}: {_one_line(exc)}") from exc
    if dtype.hasobject:
        raise ValueError(
            f"{_name(path)}: member {key!r} holds pickled Python objects, which no qorl "
            "agent file does"
        )
    plain = dtype.fields is None and dtype.subdtype is None
    numeric = dtype.kind in "biuf" and dtype.itemsize <= 8
    if not plain or (dtype.kind != "U" if header else not numeric):
        raise ValueError(f"{_name(path)}: member {key!r} has the dtype {dtype}, not a qorl one")
    if len(shape) > (0 if header else _MAX_NDIM):
        raise ValueError(
            f"{_name(path)}: member {key!r} has {len(shape)} dimensions {shape}; qorl stores "
            f"tables of at most {_MAX_NDIM}"
        )
    size = math.prod(shape) * dtype.itemsize
    if start + size != info.file_size:
        raise ValueError(
            f"{_name(path)} is corrupt: member {key!r} of shape {shape} and dtype {dtype} "
            f"takes {start + size} bytes, the archive says {info.file_size} uncompressed"
        )
    try:
        with archive.open(info) as fp:
            array: np.ndarray = np.lib.format.read_array(fp, allow_pickle=False)
    except Exception as exc:
        raise ValueError(f"{_name(path)} is damaged: member {key!r}: {_one_line(exc)}") from exc
    if array.dtype.kind == "f" and array.size:
        bounded = np.abs(array) <= MAX_ABS_VALUE
        if key.endswith(_PRIORITY_KEYS):  # +inf: promoted to the top of the queue
            bounded |= array == np.inf
        if not bounded.all():
            bad = array[~bounded].flat[0]
            raise ValueError(
                f"{_name(path)}: member {key!r} holds the value {bad!r}, not finite or outside "
                f"+-{MAX_ABS_VALUE:g} (no value of rewards within +-{MAX_ABS_REWARD:g} is)"
            )
    return array


def _budget(path: Path, header: dict[str, Any]) -> tuple[int, int]:
    """``(pairs, uncompressed bytes allowed)`` for the sizes the header claims."""
    if "n_states" not in header or "n_actions" not in header:
        return 0, FIXED_BYTES  # an incomplete header: refused once its fields are checked
    try:
        n_states, n_actions = int(header["n_states"]), int(header["n_actions"])
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{_name(path)} has a corrupt header: {_one_line(exc)}") from exc
    if n_states < 1 or n_actions < 1:
        raise ValueError(f"{_name(path)} claims {n_states} states and {n_actions} actions")
    pairs = n_states * n_actions
    if pairs > MAX_PAIRS:
        raise ValueError(
            f"{_name(path)} claims {n_states} x {n_actions} = {pairs} state-action pairs, "
            f"more than the limit of {MAX_PAIRS}"
        )
    return pairs, FIXED_BYTES + BYTES_PER_PAIR * pairs


def _read_arrays(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The header and the arrays of ``path``, every check of the module docstring made."""
    with _open_regular(path) as fh:
        try:
            archive = zipfile.ZipFile(fh)
        except zipfile.BadZipFile:
            raise ValueError(
                f"{_name(path)} is not a qorl agent file (not an .npz archive)"
            ) from None
        except (OSError, EOFError, ValueError) as exc:
            raise ValueError(f"{_name(path)} is damaged: {_one_line(exc)}") from exc
        with archive:
            infos = archive.infolist()
            names = [info.filename for info in infos]
            if len(infos) > MAX_MEMBERS or len(set(names)) != len(names):
                raise ValueError(
                    f"{_name(path)} is not a qorl agent file ({len(infos)} members, "
                    f"{len(names) - len(set(names))} of them repeated)"
                )
            if "header.npy" not in names:
                raise ValueError(f"{_name(path)} is not a qorl agent file (no header)")
            stray = [n for n in names if not n.endswith(".npy") or "/" in n]
            if stray:
                raise ValueError(f"{_name(path)} is not a qorl agent file (it holds {stray[0]!r})")
            by_key = {info.filename[: -len(".npy")]: info for info in infos}
            head = by_key.pop("header")
            if head.file_size > MAX_HEADER_BYTES:
                raise ValueError(
                    f"{_name(path)}: its header takes {head.file_size} bytes uncompressed, "
                    f"more than the limit of {MAX_HEADER_BYTES}"
                )
            raw = _read_member(path, archive, head, header=True)
            try:
                header = json.loads(str(raw[()]))
            except (ValueError, TypeError, IndexError) as exc:
                raise ValueError(f"{_name(path)} has a corrupt header: {_one_line(exc)}") from exc
            if not isinstance(header, dict) or header.get("format") != FORMAT:
                found = header.get("format") if isinstance(header, dict) else None
                raise ValueError(f"{_name(path)} is not a qorl agent file (format {found!r})")
            pairs, budget = _budget(path, header)
            total = 0
            for key, info in by_key.items():
                total += info.file_size
                if info.file_size > budget or total > budget:
                    what = f"member {key!r}" if info.file_size > budget else "its members"
                    raise ValueError(
                        f"{_name(path)}: {what} would take {max(info.file_size, total)} bytes "
                        f"uncompressed, more than an agent of {pairs} state-action pairs "
                        f"holds (at most {budget}); refused before inflating"
                    )
            arrays = {
                key: _read_member(path, archive, info, header=False) for key, info in by_key.items()
            }
    return header, arrays


def read_agent_file(path: str | Path) -> AgentFile:
    """Read and check an agent file; a one-line ValueError naming the file otherwise.

    Refused: a missing file, anything that is not a regular file or not a zip archive,
    a damaged archive, a foreign ``.npz`` (no qorl header), a corrupt header, an
    unknown format version, a header that lacks one of its fields (the message names
    it), and anything the module docstring's checks refuse (sizes, members, values).
    """
    path = Path(path)
    header, arrays = _read_arrays(path)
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
