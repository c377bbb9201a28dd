"""`qorl sweep`: run a grid of settings x seeds (e.g. tau, epsilon, planning budget).

Each --grid KEY=V1,V2,... adds one axis; the sweep runs every combination (a "point")
for the selected methods and --runs seeds, on the same runner and backends as qorl
reproduce; writes one experiment folder per point plus sweep.csv, sweep.json and
sweep.md, and prints the summary table. Example: qorl sweep --grid tau=0.02,0.05,0.1
--runs 3 --interactions 4000

Keys:

* ``tau``, ``gamma``: experiment-wide (the same for all methods);
* ``planning_budget``: value updates per real step, for the model-based methods;
* any other key (``alpha``, ``theta``, ``epsilon``, ``nu``, ...): an agent keyword of
  :func:`qorl.make_agent`, applied to the selected methods whose paper spec sets it.

Every point is a complete experiment in ``--out/<point>/`` (config.json,
summary.json, runs/...; resumable), all runs of all points share one worker pool, and
the sweep writes ``sweep.csv``, ``sweep.json`` and ``sweep.md`` and prints the table.
Runs at different points use the same seeds (common random numbers), so a method that
ignores a swept parameter (the same run fingerprint at several points) is run once per
seed and its runs are copied into every point that shares them.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import sys
from pathlib import Path
from typing import Any

from qorl.cli import _experiment as experiment_cli
from qorl.cli._common import CliError, Subparsers, add_command

_EXPERIMENT_KEYS: tuple[str, ...] = ("tau", "gamma")


def parse_grid(items: list[str]) -> list[tuple[str, list[float | int]]]:
    """``["tau=0.02,0.05"]`` -> ``[("tau", [0.02, 0.05])]`` (CliError if malformed)."""
    axes: list[tuple[str, list[float | int]]] = []
    for item in items:
        key, sep, values_text = item.partition("=")
        key = key.strip()
        if not sep or not key or not values_text.strip():
            raise CliError(f"--grid expects KEY=V1,V2,..., got {item!r}")
        if key in (k for k, _ in axes):
            raise CliError(f"--grid key {key!r} given twice")
        values: list[float | int] = []
        for text in values_text.split(","):
            text = text.strip()
            try:
                values.append(int(text))
            except ValueError:
                try:
                    values.append(float(text))
                except ValueError:
                    raise CliError(f"--grid {key}: {text!r} is not a number") from None
        repeated = sorted({point_name({key: v}) for v in values if values.count(v) > 1})
        if repeated:
            raise CliError(f"--grid {key}: a value is given twice ({', '.join(repeated)})")
        axes.append((key, values))
    if not axes:
        raise CliError("give at least one --grid KEY=V1,V2,...")
    return axes


def point_name(params: dict[str, float | int]) -> str:
    """Folder name of a grid point, e.g. ``tau=0.05_epsilon=0.02``."""
    return "_".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items())


def point_config(base: Any, params: dict[str, float | int]) -> Any:
    """``base`` with the grid point's values applied (ValueError if a key fits no method)."""
    config = base
    experiment = {k: v for k, v in params.items() if k in _EXPERIMENT_KEYS}
    if experiment:
        config = config.replace(**{k: float(v) for k, v in experiment.items()})
    methods = list(config.methods)
    for key, value in params.items():
        if key in _EXPERIMENT_KEYS:
            continue
        if key == "planning_budget" and not isinstance(value, int):
            raise ValueError(f"--grid planning_budget: {value!r} is not an integer")
        touched = False
        for i, spec in enumerate(methods):
            applies = spec.planning_budget > 0 if key == "planning_budget" else key in spec.kwargs
            if applies:
                methods[i] = spec.with_overrides(**{key: value})
                touched = True
        if not touched:
            names = ", ".join(m.name for m in methods)
            raise ValueError(f"--grid key {key!r} applies to none of the methods ({names})")
    return config.replace(methods=tuple(methods))


def shared_runs(jobs: list[Any]) -> tuple[list[Any], list[int]]:
    """Jobs with the same run fingerprint and run index give identical runs: return one
    job per such group (preferring one already finished on disk) and, for every job,
    the index of its group's job in that list."""
    from qorl.experiments.runner import load_run

    groups: dict[tuple[str, int], list[int]] = {}
    for k, job in enumerate(jobs):
        groups.setdefault((job.config.run_fingerprint(job.method), job.run_index), []).append(k)
    unique: list[Any] = []
    index = [0] * len(jobs)
    for (fingerprint, run_index), members in groups.items():
        chosen = members[0]
        for k in members:
            job = jobs[k]
            if load_run(job.out_dir, job.method, run_index, fingerprint) is not None:
                chosen = k
                break
        for k in members:
            index[k] = len(unique)
        unique.append(jobs[chosen])
    return unique, index


def describe_sharing(jobs: list[Any], index: list[int], points: int) -> str:
    """One line: which methods run once for several points (they ignore a parameter)."""
    per_method: dict[str, set[int]] = {}
    for job, k in zip(jobs, index, strict=True):
        per_method.setdefault(job.method, set()).add(k)
    runs = {m: sum(1 for j in jobs if j.method == m) // points for m in per_method}
    parts = [
        f"{m} {len(keys) // max(runs[m], 1)} setting(s) for {points} points"
        for m, keys in per_method.items()
        if len(keys) < runs[m] * points
    ]
    return (
        f"sweep: runs that ignore the swept parameters are made once and shared: "
        f"{'; '.join(parts)} ({len(set(index))} runs instead of {len(jobs)})"
    )


def copy_shared_runs(
    jobs: list[Any], unique: list[Any], index: list[int], results: list[Any]
) -> None:
    """Store each shared run in every point folder that uses it (so each point is a
    complete, resumable experiment)."""
    from qorl.experiments.runner import load_run, write_run

    for job, k, result in zip(jobs, index, results, strict=True):
        if job is unique[k] or job.out_dir is None:
            continue
        if load_run(job.out_dir, job.method, job.run_index, result.fingerprint) is None:
            write_run(Path(job.out_dir), result)


def register(sub: Subparsers) -> None:
    """Add `qorl sweep` to ``sub``."""
    parser = add_command(sub, run)
    parser.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="one axis of the grid (repeatable): tau, gamma, planning_budget or an agent keyword",
    )
    parser.add_argument("--figures", action="store_true", help="also draw figures per point")
    experiment_cli.add_common_options(parser, runs=3, out="sweep")


def sweep_rows(points: list[tuple[dict[str, Any], Any]]) -> list[dict[str, Any]]:
    """One row per (point, method) from each point's summary."""
    rows = []
    for params, output in points:
        for name, m in output.summary["methods"].items():
            tc, hc = m["interactions_to_criterion"], m["heldout_interactions_to_criterion"]
            rows.append(
                {
                    **params,
                    "method": name,
                    "runs": m["runs"],
                    "train_reached": tc["reached"],
                    "train_to_criterion_mean": tc["mean"],
                    "train_to_criterion_censored": tc["mean_censored"],
                    "heldout_reached": hc["reached"],
                    "heldout_to_criterion_mean": hc["mean"],
                    "heldout_to_criterion_censored": hc["mean_censored"],
                    "episodes_mean": m["episodes"]["mean"],
                    "final_training_actions_mean": m["final_training_actions"]["mean"],
                    "final_actions_mean": m["final_actions_to_target"]["mean"],
                    "final_success_mean": m["final_success_rate"]["mean"],
                    "value_updates_mean": m["total_value_updates"]["mean"],
                }
            )
    return rows


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 100 else f"{value:,.0f}"
    return str(value)


def format_sweep(rows: list[dict[str, Any]]) -> str:
    """Rows as a Markdown table."""
    if not rows:
        return "(no rows)"
    columns = list(rows[0])
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Execute `qorl sweep`."""
    from qorl.experiments.reproduction import ensure_writable, finish, prepare

    folder = experiment_cli.out_folder(args.out)
    axes = parse_grid(args.grid)
    base = experiment_cli.base_config(args)
    keys = [k for k, _ in axes]
    grid = [
        dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in axes))
    ]
    configs = [point_config(base, params) for params in grid]
    options = experiment_cli.backend_options(args, sum(c.runs * len(c.methods) for c in configs))
    out = ensure_writable(folder)
    for config, params in zip(configs, grid, strict=True):
        experiment_cli.claim_folder(config, out / point_name(params), force=args.force)
    prepared = [prepare(c, out / point_name(p)) for c, p in zip(configs, grid, strict=True)]
    jobs = [job for _, point_jobs in prepared for job in point_jobs]
    unique, index = shared_runs(jobs)
    if len(unique) < len(jobs):
        print(describe_sharing(jobs, index, len(grid)), file=sys.stderr, flush=True)
    unique_results, resumed = experiment_cli.run_with_progress(
        unique,
        options,
        not args.no_progress,
        lambda job: f"{Path(job.out_dir).name} {job.method} run {job.run_index}",
    )
    results = [unique_results[k] for k in index]
    copy_shared_runs(jobs, unique, index, results)
    outputs = []
    start = 0
    for config, (point_out, point_jobs), params in zip(configs, prepared, grid, strict=True):
        point_results = results[start : start + len(point_jobs)]
        start += len(point_jobs)
        outputs.append((params, finish(config, point_out, point_results, figures=args.figures)))
    rows = sweep_rows(outputs)
    with (out / "sweep.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    (out / "sweep.json").write_text(
        json.dumps({"grid": dict(axes), "rows": rows}, indent=2) + "\n", encoding="utf-8"
    )
    table = format_sweep(rows)
    (out / "sweep.md").write_text(table + "\n", encoding="utf-8")
    print(table)
    shared = len(jobs) - len(unique)
    print(
        f"\n{len(grid)} points x {len(jobs) // max(len(grid), 1)} runs "
        f"({resumed} resumed from disk{f', {shared} shared between points' if shared else ''}); "
        f"results in {out}/"
    )
    return 0
