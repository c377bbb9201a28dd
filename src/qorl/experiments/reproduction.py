"""One experiment end to end: config -> runs (any backend) -> files, figures, table.

:func:`run_experiment` is what ``qorl reproduce`` (and each point of ``qorl sweep``)
calls. It writes into the output folder:

* ``config.json``: the resolved :class:`~qorl.experiments.config.ExperimentConfig`;
* ``scripted.json``: the scripted controller on the held-out layouts (the yardstick);
* ``runs/<method>/run_<i>.{episodes,evaluations}.csv`` and ``.done.json`` per run,
  written as the run goes (resume skips runs with a matching done marker);
* ``episodes.csv`` / ``evaluations.csv``: every row of every run, with method and run;
* ``summary.json`` (:func:`~qorl.experiments.analysis.summarize`, plus the criterion's
  sensitivity to K and F, :func:`~qorl.experiments.analysis.criterion_grid`) and
  ``table.md``;
* ``fig2b.png``, ``fig2c.png``, ``heldout.png`` (greedy and behaviour policies; skipped
  with ``figures=False``).

The summary also holds the *ceiling* when one is stored for the experiment's env
options (``qorl/experiments/data/ceiling*.npz``, found by
:mod:`qorl.experiments.ceiling`): the best memoryless table known, evaluated here on
the same held-out layouts as the learners, as a behaviour (stochastic) and a greedy
policy.
"""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qorl.experiments.analysis import (
    criterion_grid,
    format_criterion_grid,
    format_table,
    summarize,
)
from qorl.experiments.backends import RunJob, run_jobs
from qorl.experiments.config import ExperimentConfig
from qorl.experiments.runner import (
    RunResult,
    all_jobs,
    check_methods_buildable,
    scripted_reference,
    write_combined,
)


def ensure_writable(out_dir: str | Path) -> Path:
    """Create ``out_dir`` if needed and check that files can be written in it
    (``ValueError`` naming the folder and the reason otherwise)."""
    path = Path(out_dir)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".qorl-write-test-{uuid.uuid4().hex}"
        probe.write_text("ok", encoding="utf-8")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ValueError(f"cannot write to output folder {str(path)!r} ({reason})") from None
    return path


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def load_reference(config: ExperimentConfig, out_dir: Path) -> dict[str, Any]:
    """The scripted controller's reference, cached in ``scripted.json``."""
    path = out_dir / "scripted.json"
    key = [config.eval_seed_base, config.eval_layouts]
    try:
        cached = json.loads(path.read_text(encoding="utf-8"))
        if (
            cached.get("eval_seeds") == key
            and cached.get("env_kwargs") == config.env_options
            and cached.get("eval_max_steps") == config.eval_max_steps
        ):
            return dict(cached)
    except (OSError, ValueError):
        pass
    reference = scripted_reference(config)
    reference["env_kwargs"] = config.env_options
    reference["eval_max_steps"] = config.eval_max_steps
    _write_json(path, reference)
    return reference


#: Where stored ceiling tables live (written by :mod:`qorl.experiments.ceiling`).
CEILING_DIR = Path(__file__).resolve().parent / "data"


def ceiling_reference(config: ExperimentConfig) -> dict[str, Any] | None:
    """The stored ceiling table for the config's env options, evaluated on the held-out
    layouts (as the learners' policies), or None if none is stored for them."""
    from qorl.evaluation import TablePolicy, evaluate
    from qorl.experiments.ceiling import load_ceiling
    from qorl.experiments.runner import make_eval_env

    for path in sorted(CEILING_DIR.glob("ceiling*.npz")):
        table, meta = load_ceiling(path)
        if dict(meta.get("env_kwargs", {})) != config.env_options:
            continue
        env = make_eval_env(config)
        seeds, cap = config.eval_seeds(), config.eval_max_steps
        greedy = evaluate(TablePolicy(np.argmax(table, axis=1), 6), env, seed=seeds, max_steps=cap)
        behaviour = evaluate(TablePolicy(table), env, seed=seeds, max_steps=cap)
        env.close()
        return {
            "label": "policy search",
            "file": path.name,
            "greedy": {
                "mean_actions": greedy.mean_length,
                "success_rate": greedy.success_rate,
            },
            "behaviour": {
                "mean_actions": behaviour.mean_length,
                "success_rate": behaviour.success_rate,
            },
            "search": meta,
        }
    return None


@dataclass(frozen=True)
class ExperimentOutput:
    """What :func:`run_experiment` produced."""

    out_dir: Path
    results: tuple[RunResult, ...]
    reference: dict[str, Any]
    summary: dict[str, Any]
    table: str
    resumed: int
    """How many runs were loaded from disk instead of being run."""


def prepare(config: ExperimentConfig, out_dir: str | Path) -> tuple[Path, list[RunJob]]:
    """Validate the settings and the folder, write ``config.json``; return the jobs."""
    out = ensure_writable(out_dir)
    check_methods_buildable(config)
    _write_json(out / "config.json", config.to_dict())
    jobs = [RunJob(config, m, i, str(out)) for m, i in all_jobs(config)]
    return out, jobs


def finish(
    config: ExperimentConfig,
    out: Path,
    results: Sequence[RunResult],
    *,
    figures: bool = True,
    resumed: int = 0,
) -> ExperimentOutput:
    """Write the combined CSVs, summary, table and figures of a finished experiment."""
    reference = load_reference(config, out)
    write_combined(out, results)
    summary = summarize(config, results, reference)
    sensitivity = criterion_grid(config, results, reference)
    summary["criterion_sensitivity"] = sensitivity
    ceiling = ceiling_reference(config)
    if ceiling is not None:
        summary["ceiling"] = ceiling
    _write_json(out / "summary.json", summary)
    table = format_table(summary)
    (out / "table.md").write_text(
        table
        + "\n\nTraining criterion for other K (window) and F (factor): mean interactions, "
        + "unreached runs counted as the budget (reached/runs)\n\n"
        + format_criterion_grid(sensitivity)
        + "\n",
        encoding="utf-8",
    )
    if figures:
        from qorl.experiments.figures import plot_fig2b, plot_fig2c, plot_heldout

        plot_fig2b(config, results, reference, out / "fig2b.png")
        plot_fig2c(config, results, out / "fig2c.png")
        plot_heldout(config, results, reference, out / "heldout.png", ceiling)
    return ExperimentOutput(out, tuple(results), reference, summary, table, resumed)


def run_experiment(
    config: ExperimentConfig,
    out_dir: str | Path,
    *,
    backend: str = "local",
    workers: int = 1,
    address: str | None = None,
    on_result: Callable[[RunJob, RunResult, bool], None] | None = None,
    figures: bool = True,
) -> ExperimentOutput:
    """Run (or resume) the whole experiment and write every output file."""
    out, jobs = prepare(config, out_dir)
    resumed = [0]

    def callback(job: RunJob, result: RunResult, loaded: bool) -> None:
        resumed[0] += int(loaded)
        if on_result is not None:
            on_result(job, result, loaded)

    results = run_jobs(jobs, backend=backend, workers=workers, address=address, on_result=callback)
    return finish(config, out, results, figures=figures, resumed=resumed[0])


def load_experiment(
    out_dir: str | Path,
) -> tuple[ExperimentConfig, list[RunResult], dict[str, Any]]:
    """(config, finished runs, scripted reference) of an output folder, for
    re-analysis without rerunning (``ValueError`` if a run is missing)."""
    from qorl.experiments.runner import load_run

    out = Path(out_dir)
    try:
        config = ExperimentConfig.from_dict(json.loads((out / "config.json").read_text("utf-8")))
        reference = json.loads((out / "scripted.json").read_text("utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{str(out)!r} holds no finished experiment ({exc})") from None
    results = []
    for method, run_index in all_jobs(config):
        result = load_run(out, method, run_index, config.run_fingerprint(method))
        if result is None:
            raise ValueError(
                f"{str(out)!r}: run {run_index} of {method!r} is missing or unfinished"
            )
        results.append(result)
    return config, results, reference
