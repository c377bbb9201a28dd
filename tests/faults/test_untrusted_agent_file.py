"""An agent file as untrusted input: only a regular file is opened, its members,
shapes, dtypes and uncompressed sizes are checked before anything is inflated, sizes
are capped by what the header claims, and stored values are bounded as the live path
bounds rewards. Each refusal is a one-line ValueError naming the file, at once."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import qorl
from qorl.agents.persistence import load_agent


def _saved(tmp_path: Path) -> Path:
    agent = qorl.ModelBasedAgent(12, 3, planner="ps", seed=0)
    for k in range(40):
        agent.observe(k % 12, k % 3, -1.0 if k % 5 else 1.0, (k + 1) % 12, k % 11 == 0)
    agent.plan(max_updates=100)
    path = tmp_path / "agent.npz"
    agent.save(path)
    return path


def _members(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _rewrite(path: Path, members: dict[str, np.ndarray]) -> None:
    with open(path, "wb") as f:
        np.savez(f, **members)


def _with_header(members: dict[str, np.ndarray], **fields: object) -> dict[str, np.ndarray]:
    header = json.loads(str(members["header"][()]))
    header.update(fields)
    return {**members, "header": np.array(json.dumps(header))}


def _load_in_child(path: Path | str) -> subprocess.CompletedProcess[str]:
    """``load_agent(path)`` in a child process bounded in time and memory (a FIFO would
    block a reader forever, a device feed it without end)."""
    code = (
        "import resource, sys\n"
        "resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"
        "from qorl.agents.persistence import load_agent\n"
        "try:\n"
        "    load_agent(sys.argv[1])\n"
        "except ValueError as exc:\n"
        "    print(exc); sys.exit(2)\n"
    )
    return subprocess.run(
        [sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize("kind", ["fifo", "device"])
def test_only_a_regular_file_is_read(tmp_path: Path, kind: str) -> None:
    if kind == "fifo":
        path: Path | str = tmp_path / "agent.npz"
        os.mkfifo(path)
    else:
        path = "/dev/zero"
    try:
        done = _load_in_child(path)
    except subprocess.TimeoutExpired:
        pytest.fail(f"load_agent on a {kind} did not return")
    assert done.returncode == 2, (done.returncode, done.stderr[-2000:])
    assert "not a regular file" in done.stdout, done.stdout


def test_a_zip_bomb_is_refused_before_it_is_inflated(tmp_path: Path) -> None:
    path = _saved(tmp_path)
    members = _members(path)
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.zeros((12, 3), dtype=np.float64))
    padded = buffer.getvalue() + bytes(300 << 20)  # inflates to 300 MB
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, array in members.items():
            if name != "planner.q":
                out = io.BytesIO()
                np.lib.format.write_array(out, array, allow_pickle=False)
                z.writestr(f"{name}.npy", out.getvalue())
        z.writestr("planner.q.npy", padded)
    assert path.stat().st_size < 2 << 20  # under 2 MB on disk
    done = _load_in_child(path)
    assert done.returncode == 2, (done.returncode, done.stderr[-2000:])
    assert "planner.q" in done.stdout and "uncompressed" in done.stdout, done.stdout


def test_a_header_claiming_too_many_pairs_is_refused(tmp_path: Path) -> None:
    path = _saved(tmp_path)
    _rewrite(path, _with_header(_members(path), n_states=20_000_000, n_actions=10))
    with pytest.raises(ValueError, match="200000000 state-action pairs"):
        load_agent(path)


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda m: {**m, "planner.q": m["planner.q"].astype(object)}, "pickled"),
        (lambda m: {**m, "planner.q": m["planner.q"].astype("complex128")}, "dtype"),
        (lambda m: {**m, "planner.q": np.zeros((12, 3, 1, 1, 1))}, "dimensions"),
        (lambda m: {**m, "header": np.array(["x" * 64] * 40_000)}, "header"),
    ],
    ids=["object", "complex", "ndim", "huge header"],
)
def test_members_are_checked_before_they_are_read(
    tmp_path: Path, change: object, needle: str
) -> None:
    path = _saved(tmp_path)
    members = change(_members(path))  # type: ignore[operator]
    if needle == "pickled":
        with open(path, "wb") as f:
            np.savez(f, **members)  # savez pickles object arrays
    else:
        _rewrite(path, members)
    with pytest.raises(ValueError, match=needle):
        load_agent(path)


@pytest.mark.parametrize("value", [1e308, np.inf, np.nan, -1e250])
def test_stored_values_are_bounded_as_rewards_are(tmp_path: Path, value: float) -> None:
    path = _saved(tmp_path)
    members = _members(path)
    q = members["planner.q"].copy()
    q[3, 1] = value
    _rewrite(path, {**members, "planner.q": q})
    with pytest.raises(ValueError, match=r"planner\.q"):
        load_agent(path)


def test_a_sound_file_still_loads_and_plans_to_finite_values(tmp_path: Path) -> None:
    agent = load_agent(_saved(tmp_path))
    agent.plan(max_updates=200)
    assert np.isfinite(agent.q).all()
