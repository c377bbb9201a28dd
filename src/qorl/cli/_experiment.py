"""What the experiment commands (`qorl reproduce`, `qorl sweep`, `qorl variants`)
share: their common options, the experiment configuration they describe, the backend,
the output folder and running the jobs behind a progress bar."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from qorl.cli._common import CliError, non_negative_int, positive_float, positive_int

#: Help text of ``--backend`` (shared by `qorl reproduce` and `qorl sweep`).
_BACKEND_HELP = "where runs execute: local worker processes (default) or Ray tasks"


def parse_methods(text: str | None) -> list[str] | None:
    """``q,dyna`` -> ``["q", "dyna"]`` (None = all); unknown names -> CliError."""
    from qorl.experiments.config import KNOWN_METHODS

    if text is None:
        return None
    names = [n.strip().lower() for n in text.split(",") if n.strip()]
    if not names:
        raise CliError("--methods must name at least one method")
    for name in names:
        if name not in KNOWN_METHODS:
            raise CliError(f"unknown method {name!r} (known: {', '.join(KNOWN_METHODS)})")
    if len(set(names)) != len(names):
        raise CliError(f"--methods lists a method twice: {text!r}")
    return names


def add_common_options(parser: argparse.ArgumentParser, *, runs: int, out: str) -> None:
    """Options shared by `reproduce` and `sweep` (numbers are validated in ``run``)."""
    from qorl.experiments.config import DEFAULT_INTERACTIONS

    parser.add_argument("--runs", default=str(runs), help=f"runs per method (default {runs})")
    parser.add_argument(
        "--interactions",
        default=None,
        help=f"real interactions per run (default {DEFAULT_INTERACTIONS})",
    )
    parser.add_argument(
        "--methods",
        default=None,
        help="comma-separated subset of q,dyna,ps,ps+de,ps+de+tr, or ac-lambda (default: the five)",
    )
    parser.add_argument(
        "--workers",
        default=None,
        help="parallel runs: worker processes, or Ray CPUs for a local Ray (default: CPU count)",
    )
    parser.add_argument("--backend", default="local", help=_BACKEND_HELP + " (local|ray)")
    parser.add_argument(
        "--address",
        default=None,
        help="with --backend ray: address of an existing Ray cluster (host:port or 'auto')",
    )
    parser.add_argument("--out", default=out, help=f"output folder (default {out!r})")
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace the runs in --out if they were made with other settings "
        "(without it such a folder is refused)",
    )
    parser.add_argument(
        "--tau",
        default=None,
        help=f"Boltzmann temperature for all methods (default {_default_tau():g})",
    )
    parser.add_argument("--seed", default="0", help="master seed (default 0)")
    parser.add_argument(
        "--eval-every",
        default="1000",
        help="held-out greedy evaluation every N interactions; 0 = only at the end (default 1000)",
    )
    parser.add_argument(
        "--eval-layouts", default="50", help="held-out layouts per evaluation (default 50)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _default_tau() -> float:
    from qorl.experiments.config import ExperimentConfig

    return float(ExperimentConfig().tau)


def out_folder(text: str) -> Path:
    """``--out`` as a path; an empty name (which would mean the current folder) is refused."""
    if not str(text).strip():
        raise CliError(f"--out must name a folder, got {text!r}")
    return Path(text)


#: Files an experiment writes into its folder besides ``runs/`` (removed by --force).
_OUTPUTS: tuple[str, ...] = (
    "config.json",
    "scripted.json",
    "summary.json",
    "table.md",
    "episodes.csv",
    "evaluations.csv",
    "fig2b.png",
    "fig2c.png",
    "heldout.png",
)


def _differences(old: dict[str, Any], new: dict[str, Any]) -> str:
    keys = [k for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]
    parts = []
    for key in keys[:3]:
        if key == "methods":
            names = [m.get("name") for m in old.get(key) or []]
            wanted = [m.get("name") for m in new.get(key) or []]
            parts.append(
                f"methods {','.join(map(str, wanted))} (folder: {','.join(map(str, names))})"
                if names != wanted
                else "method settings"
            )
        else:
            parts.append(f"{key} {new.get(key)!r} (folder: {old.get(key)!r})")
    return ", ".join(parts) + (", ..." if len(keys) > 3 else "")


def claim_folder(config: Any, out: Path, *, force: bool) -> None:
    """Make sure ``out`` holds no runs of other settings than ``config``'s.

    Same settings (its ``config.json``): nothing to do, the runs there are resumed.
    Other settings: :class:`CliError` naming them, unless ``force``, which removes the
    folder's runs and outputs so that the new ones never mix with them."""
    stored_path = out / "config.json"
    runs = out / "runs"
    if not stored_path.exists() and not runs.exists():
        return
    new = json.loads(json.dumps(config.to_dict()))
    try:
        old = json.loads(stored_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        old = None
    if old == new:
        return
    if not force:
        what = (
            "runs of unknown settings"
            if old is None
            else (f"runs made with other settings: {_differences(old, new)}")
        )
        raise CliError(
            f"{str(out)!r} holds {what}; pass --force to replace them, or choose another --out"
        )
    try:
        if runs.exists():
            shutil.rmtree(runs)
        for name in _OUTPUTS:
            (out / name).unlink(missing_ok=True)
    except OSError as exc:
        raise CliError(f"--force: cannot clear {str(out)!r} ({exc.strerror or exc})") from None


def base_config(args: argparse.Namespace) -> Any:
    """The :class:`ExperimentConfig` described by the common options."""
    from qorl.experiments.config import DEFAULT_INTERACTIONS, ExperimentConfig, select_methods

    runs = positive_int(args.runs, "--runs")
    interactions = (
        DEFAULT_INTERACTIONS
        if args.interactions is None
        else positive_int(args.interactions, "--interactions")
    )
    methods = select_methods(parse_methods(args.methods))
    seed = non_negative_int(args.seed, "--seed")
    eval_every = non_negative_int(args.eval_every, "--eval-every")
    eval_layouts = positive_int(args.eval_layouts, "--eval-layouts")
    kwargs: dict[str, Any] = {
        "methods": methods,
        "runs": runs,
        "interactions": interactions,
        "master_seed": seed,
        "eval_every": eval_every,
        "eval_layouts": eval_layouts,
    }
    if args.tau is not None:
        kwargs["tau"] = positive_float(args.tau, "--tau")
    return ExperimentConfig(**kwargs)


def backend_options(args: argparse.Namespace, jobs: int) -> dict[str, Any]:
    """``backend``, ``workers``, ``address`` for :func:`run_jobs`, validated."""
    from qorl.experiments.backends import BACKENDS, check_ray_address

    backend = str(args.backend).lower()
    if backend not in BACKENDS:
        raise CliError(f"unknown backend {args.backend!r} (known: {', '.join(BACKENDS)})")
    if backend == "ray":
        try:
            import ray  # noqa: F401  (checked before anything is drawn or written)
        except ImportError:
            raise CliError(
                "--backend ray needs Ray, which is not installed: pip install 'qorl[ray]' "
                "(in a checkout: pip install -e '.[ray]')"
            ) from None
    if args.address is not None and backend != "ray":
        raise CliError("--address needs --backend ray")
    if args.workers is None:
        workers = max(1, min(os.cpu_count() or 1, jobs))
    else:
        workers = positive_int(args.workers, "--workers")
    if backend == "ray" and args.address is not None:
        try:
            check_ray_address(args.address)
        except (ConnectionError, ValueError) as exc:
            raise CliError(str(exc)) from None
    return {
        "backend": backend,
        "workers": workers,
        "address": args.address,
        "check_address": False,  # done above, before anything is written
    }


def run_with_progress(
    jobs: list[Any], options: dict[str, Any], show: bool, label: Callable[[Any], str]
) -> tuple[list[Any], int]:
    """Run ``jobs`` on the chosen backend behind a tqdm bar on stderr (none if not
    ``show``); return (results in job order, number resumed from disk). An
    unreachable backend becomes a :class:`~qorl.cli.CliError`."""
    from tqdm import tqdm

    from qorl.experiments.backends import run_jobs

    bar = tqdm(total=len(jobs), desc="runs", unit="run", disable=not show, file=sys.stderr)
    resumed = [0]

    def on_result(job: Any, result: Any, loaded: bool) -> None:
        resumed[0] += int(loaded)
        bar.set_postfix_str(label(job) + (" (resumed)" if loaded else ""))
        bar.update(1)

    try:
        results = run_jobs(jobs, on_result=on_result, **options)
    except ConnectionError as exc:
        raise CliError(str(exc)) from None
    finally:
        bar.close()
    return results, resumed[0]
