"""`qorl reproduce` / `qorl sweep` as subprocesses: every output file, resume, bad input."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from qorl.experiments.config import ExperimentConfig, select_methods
from qorl.experiments.reproduction import load_experiment
from qorl.experiments.runner import EPISODE_COLUMNS, EVALUATION_COLUMNS

SMALL = [
    "--methods", "q,ps+de+tr",
    "--runs", "2",
    "--interactions", "300",
    "--eval-every", "150",
    "--eval-layouts", "4",
    "--tau", "0.1",
    "--seed", "3",
    "--no-progress",
]  # fmt: skip


def _qorl(*args: str, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "qorl", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def _rows(path: Path, drop: str) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return [{k: v for k, v in row.items() if k != drop} for row in csv.DictReader(fh)]


def test_small_reproduction_writes_every_file(tmp_path: Path) -> None:
    out = tmp_path / "res"
    proc = _qorl("reproduce", *SMALL, "--workers", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "| q |" in proc.stdout and "| ps+de+tr |" in proc.stdout

    for name in ("fig2b.png", "fig2c.png", "heldout.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name

    config = ExperimentConfig.from_dict(json.loads((out / "config.json").read_text()))
    assert config == ExperimentConfig(
        methods=select_methods(["q", "ps+de+tr"]),
        runs=2,
        interactions=300,
        eval_every=150,
        eval_layouts=4,
        tau=0.1,
        master_seed=3,
    )

    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["methods"]) == ["q", "ps+de+tr"]
    for m in summary["methods"].values():
        for key in (
            "interactions_to_criterion",
            "total_value_updates",
            "final_actions_to_target",
            "wall_seconds",
        ):
            assert "mean" in m[key] and len(m[key]["per_run"]) == 2, key
    # Q-learning makes exactly one value update per interaction
    assert summary["methods"]["q"]["total_value_updates"]["per_run"] == [300, 300]
    assert all(u > 300 for u in summary["methods"]["ps+de+tr"]["total_value_updates"]["per_run"])

    with (out / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["method", "run", *EPISODE_COLUMNS]
    assert {(r["method"], r["run"]) for r in rows} <= {
        ("q", "0"), ("q", "1"), ("ps+de+tr", "0"), ("ps+de+tr", "1")
    }  # fmt: skip
    assert rows, "no training episode finished in any run"
    for method in ("q", "ps+de+tr"):
        for run in ("0", "1"):
            inter = [int(r["interactions"]) for r in rows if (r["method"], r["run"]) == (method, run)]
            assert inter == sorted(inter) and all(0 < i <= 300 for i in inter)
    with (out / "evaluations.csv").open(newline="") as fh:
        evals = list(csv.DictReader(fh))
    assert list(evals[0]) == ["method", "run", *EVALUATION_COLUMNS]
    # evaluations at 150 and 300 interactions for each of the 4 runs
    assert sorted(int(r["interactions"]) for r in evals) == [150] * 4 + [300] * 4

    # the folder can be re-analysed without rerunning
    loaded_config, results, reference = load_experiment(out)
    assert loaded_config == config and len(results) == 4
    assert sum(len(r.episodes) for r in results) == len(rows)
    assert reference["mean_actions"] == summary["scripted_controller"]["mean_actions"]
    assert summary["criterion_sensitivity"][0]["window"] == 20


def test_resume_after_interruption_skips_finished_runs(tmp_path: Path) -> None:
    args = [*SMALL, "--workers", "1", "--eval-every", "50"]
    interrupted = tmp_path / "interrupted"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "qorl", "reproduce", *args, "--out", str(interrupted)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    first_done = interrupted / "runs" / "q" / "run_000.done.json"
    try:
        deadline = time.monotonic() + 180
        while not first_done.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    done_before = {p: p.stat().st_mtime_ns for p in interrupted.glob("runs/*/*.done.json")}
    assert first_done in done_before
    assert len(done_before) < 4, "the run finished before it could be interrupted"

    resumed = _qorl("reproduce", *args, "--out", str(interrupted))
    assert resumed.returncode == 0, resumed.stderr
    assert f"({len(done_before)} resumed from disk)" in resumed.stdout
    for path, mtime in done_before.items():
        assert path.stat().st_mtime_ns == mtime  # finished runs were not redone
    assert len(list(interrupted.glob("runs/*/*.done.json"))) == 4

    fresh = tmp_path / "fresh"
    whole = _qorl("reproduce", *args, "--out", str(fresh))
    assert whole.returncode == 0, whole.stderr
    assert "(0 resumed from disk)" in whole.stdout
    assert _rows(interrupted / "episodes.csv", "wall_seconds") == _rows(
        fresh / "episodes.csv", "wall_seconds"
    )
    assert _rows(interrupted / "evaluations.csv", "eval_seconds") == _rows(
        fresh / "evaluations.csv", "eval_seconds"
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--methods", "q,sarsa"], "unknown method 'sarsa'"),
        (["--runs", "0"], "--runs must be a positive integer"),
        (["--runs", "-3"], "--runs must be a positive integer"),
        (["--interactions", "0"], "--interactions must be a positive integer"),
        (["--interactions", "lots"], "--interactions must be a positive integer"),
        (["--workers", "0"], "--workers must be a positive integer"),
        (["--tau", "-1"], "--tau must be a positive number"),
        (["--backend", "dask"], "unknown backend 'dask'"),
        (["--backend", "ray", "--address", "127.0.0.1:PORT"], "cannot reach the Ray cluster"),
        (["--out", "FILE/sub"], "cannot write to output folder"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path: Path, extra: list[str], needle: str) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    extra = [
        e.replace("PORT", str(_free_port())).replace("FILE", str(blocker)) for e in extra
    ]
    args = ["--out", str(tmp_path / "out"), "--no-progress", *extra]
    for command in ("reproduce", "sweep"):
        grid = ["--grid", "tau=0.1"] if command == "sweep" else []
        proc = _qorl(command, *grid, *args, timeout=60)
        assert proc.returncode == 2, (command, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1, (command, proc.stderr)
        assert needle in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "out" / "runs").exists()


def test_sweep_grid_and_bad_grid(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    proc = _qorl(
        "sweep",
        "--grid", "tau=0.05,0.2",
        "--methods", "q",
        "--runs", "1",
        "--interactions", "200",
        "--eval-every", "0",
        "--eval-layouts", "3",
        "--no-progress",
        "--workers", "1",
        "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with (out / "sweep.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["tau"], r["method"]) for r in rows] == [("0.05", "q"), ("0.2", "q")]
    assert all(r["value_updates_mean"] == "200.0" for r in rows)
    for point in ("tau=0.05", "tau=0.2"):
        config = json.loads((out / point / "config.json").read_text())
        assert config["tau"] == float(point.split("=")[1])
        assert (out / point / "summary.json").exists()

    bad = _qorl("sweep", "--grid", "epsilon=0.1", "--methods", "q", "--out", str(out / "x"))
    assert bad.returncode == 2 and "applies to none of the methods" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1
    bad = _qorl("sweep", "--grid", "tau", "--out", str(out / "y"))
    assert bad.returncode == 2 and "--grid expects KEY=V1,V2" in bad.stderr
