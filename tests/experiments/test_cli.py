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

from qorl.experiments.config import METHOD_ORDER, PAPER_METHODS, ExperimentConfig
from qorl.experiments.reproduction import load_experiment
from qorl.experiments.runner import EPISODE_COLUMNS, EVALUATION_COLUMNS, run_paths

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
    # the default methods (all five), with the progress bar on
    out = tmp_path / "res"
    args = [a for a in SMALL if a not in ("--methods", "q,ps+de+tr", "--no-progress")]
    proc = _qorl("reproduce", *args, "--workers", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for name in METHOD_ORDER:
        assert f"| {name} |" in proc.stdout
    assert "runs: 100%" in proc.stderr and "10/10" in proc.stderr  # the tqdm bar over runs
    for name in METHOD_ORDER:
        for run_index in (0, 1):
            for path in run_paths(out, name, run_index).values():
                assert path.is_file(), path

    for name in ("fig2b.png", "fig2c.png", "heldout.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, name

    config = ExperimentConfig.from_dict(json.loads((out / "config.json").read_text()))
    assert config == ExperimentConfig(
        methods=PAPER_METHODS,
        runs=2,
        interactions=300,
        eval_every=150,
        eval_layouts=4,
        tau=0.1,
        master_seed=3,
    )

    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["methods"]) == ["q", "dyna", "ps", "ps+de", "ps+de+tr"]
    for m in summary["methods"].values():
        for key in (
            "interactions_to_criterion",
            "total_value_updates",
            "final_actions_to_target",
            "wall_seconds",
        ):
            assert "mean" in m[key] and len(m[key]["per_run"]) == 2, key
        assert all(w > 0 for w in m["wall_seconds"]["per_run"])
        criterion = m["interactions_to_criterion"]
        reached = [v for v in criterion["per_run"] if v is not None]
        assert criterion["reached"] == len(reached)
        assert criterion["mean"] == (sum(reached) / len(reached) if reached else None)
    # Q-learning makes exactly one value update per interaction; the planners more (PS
    # only once a reward has been seen, so not necessarily in every 300-step run)
    assert summary["methods"]["q"]["total_value_updates"]["per_run"] == [300, 300]
    for name in ("dyna", "ps", "ps+de", "ps+de+tr"):
        updates = summary["methods"][name]["total_value_updates"]["per_run"]
        assert min(updates) >= 300 and max(updates) > 300, name
    # the final actions-to-target are the last held-out evaluation of each run
    with (out / "runs" / "ps" / "run_001.evaluations.csv").open(newline="") as fh:
        last = list(csv.DictReader(fh))[-1]
    assert int(last["interactions"]) == 300
    assert summary["methods"]["ps"]["final_actions_to_target"]["per_run"][1] == float(
        last["mean_actions"]
    )

    with (out / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["method", "run", *EPISODE_COLUMNS]
    assert {(r["method"], r["run"]) for r in rows} <= {
        (m, run) for m in METHOD_ORDER for run in ("0", "1")
    }
    assert rows, "no training episode finished in any run"
    for method in METHOD_ORDER:
        for run in ("0", "1"):
            inter = [
                int(r["interactions"]) for r in rows if (r["method"], r["run"]) == (method, run)
            ]
            assert inter == sorted(inter) and all(0 < i <= 300 for i in inter)
    with (out / "evaluations.csv").open(newline="") as fh:
        evals = list(csv.DictReader(fh))
    assert list(evals[0]) == ["method", "run", *EVALUATION_COLUMNS]
    # evaluations at 150 and 300 interactions for each of the 10 runs
    assert sorted(int(r["interactions"]) for r in evals) == [150] * 10 + [300] * 10

    # the folder can be re-analysed without rerunning
    loaded_config, results, reference = load_experiment(out)
    assert loaded_config == config and len(results) == 10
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
    assert _deterministic_summary(interrupted) == _deterministic_summary(fresh)


def _deterministic_summary(out: Path) -> dict[str, object]:
    summary = json.loads((out / "summary.json").read_text())
    for m in summary["methods"].values():
        del m["wall_seconds"], m["eval_seconds"]
    return summary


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
    extra = [e.replace("PORT", str(_free_port())).replace("FILE", str(blocker)) for e in extra]
    args = ["--out", str(tmp_path / "out"), *extra]  # progress bar on: still one line
    for command in ("reproduce", "sweep"):
        grid = ["--grid", "tau=0.1"] if command == "sweep" else []
        proc = _qorl(command, *grid, *args, timeout=60)
        assert proc.returncode == 2, (command, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1, (command, proc.stderr)
        assert needle in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "out" / "runs").exists()


def test_sweep_grid_seeds_resume_and_bad_grid(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    args = [
        "sweep",
        "--grid", "tau=0.05,0.2",
        "--grid", "alpha=0.3,0.5",
        "--methods", "q",
        "--runs", "2",
        "--interactions", "600",
        "--eval-every", "0",
        "--eval-layouts", "3",
        "--workers", "2",
        "--out", str(out),
    ]  # fmt: skip
    proc = _qorl(*args)
    assert proc.returncode == 0, proc.stderr
    assert "8/8" in proc.stderr  # the progress bar: 4 points x 2 seeds
    assert "4 points x 2 runs (0 resumed from disk)" in proc.stdout
    with (out / "sweep.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["tau"], r["alpha"], r["method"]) for r in rows] == [
        ("0.05", "0.3", "q"), ("0.05", "0.5", "q"), ("0.2", "0.3", "q"), ("0.2", "0.5", "q")
    ]  # fmt: skip
    assert all(r["runs"] == "2" and r["value_updates_mean"] == "600.0" for r in rows)
    assert "| tau | alpha | method |" in proc.stdout  # the summary table is printed
    episodes = {}
    for point in ("tau=0.05_alpha=0.3", "tau=0.05_alpha=0.5", "tau=0.2_alpha=0.3"):
        config = json.loads((out / point / "config.json").read_text())
        assert config["tau"] == float(point.split("_")[0].split("=")[1])
        assert config["methods"][0]["agent_kwargs"] == {
            "alpha": float(point.split("=")[-1]),
            "alpha_schedule": "constant",
            "exploration": "boltzmann",
            "q_init": 0.0,
        }
        summary = json.loads((out / point / "summary.json").read_text())
        assert len(summary["methods"]["q"]["interactions_to_criterion"]["per_run"]) == 2
        episodes[point] = _rows(out / point / "episodes.csv", "wall_seconds")
    assert len({json.dumps(e) for e in episodes.values()}) == 3  # the points differ

    # rerunning the sweep resumes every run and gives the same table
    done = {p: p.stat().st_mtime_ns for p in out.glob("*/runs/q/*.done.json")}
    assert len(done) == 8
    table = (out / "sweep.md").read_text()
    again = _qorl(*args, "--no-progress")
    assert again.returncode == 0, again.stderr
    assert "(8 resumed from disk)" in again.stdout
    assert {p: p.stat().st_mtime_ns for p in done} == done
    assert (out / "sweep.md").read_text() == table

    for bad_args, needle in (
        (["--grid", "epsilon=0.1", "--methods", "q"], "applies to none of the methods"),
        (["--grid", "tau"], "--grid expects KEY=V1,V2"),
        (["--grid", "tau=0.1,0.10"], "a value is given twice"),
        (["--grid", "tau=0.1,x"], "'x' is not a number"),
    ):
        bad = _qorl("sweep", *bad_args, "--out", str(tmp_path / "bad"))
        assert bad.returncode == 2 and needle in bad.stderr, bad.stderr
        assert len(bad.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "bad").exists()


def test_sweep_point_config_applies_each_key_to_the_right_methods() -> None:
    from qorl.cli.sweep import point_config, point_name

    base = ExperimentConfig(tau=0.1)
    config = point_config(base, {"planning_budget": 500, "epsilon": 0.05, "gamma": 0.9})
    assert {m.name: m.planning_budget for m in config.methods} == {
        "q": 0, "dyna": 500, "ps": 500, "ps+de": 500, "ps+de+tr": 500
    }  # fmt: skip
    assert config.method("ps+de").kwargs == {
        "epsilon": 0.05,
        "nu": 0.1,
        "q_init": 0.0,
        "theta": 1e-4,
    }
    assert config.method("ps+de+tr").kwargs["epsilon"] == 0.05
    assert "epsilon" not in config.method("ps").kwargs
    assert config.gamma == 0.9 and config.tau == 0.1
    assert point_name({"tau": 0.05, "planning_budget": 500}) == "tau=0.05_planning_budget=500"
    with pytest.raises(ValueError, match="planning_budget: 1.5 is not an integer"):
        point_config(base, {"planning_budget": 1.5})
    with pytest.raises(ValueError, match="tau must be a positive number"):
        point_config(base, {"tau": -1})


@pytest.mark.ray
def test_cli_ray_backend_equals_local(tmp_path: Path) -> None:
    # `--backend ray` without --address starts (and shuts down) a local Ray with
    # --workers CPUs inside the command; its records equal the local backend's.
    pytest.importorskip("ray")
    args = [*SMALL, "--workers", "2"]
    local = _qorl("reproduce", *args, "--out", str(tmp_path / "local"))
    assert local.returncode == 0, local.stderr
    remote = _qorl("reproduce", *args, "--backend", "ray", "--out", str(tmp_path / "ray"))
    assert remote.returncode == 0, remote.stderr
    for name, drop in (("episodes.csv", "wall_seconds"), ("evaluations.csv", "eval_seconds")):
        assert _rows(tmp_path / "ray" / name, drop) == _rows(tmp_path / "local" / name, drop)
    assert _deterministic_summary(tmp_path / "ray") == _deterministic_summary(tmp_path / "local")
