"""qorl side by side with Stable-Baselines3 DQN and PPO on six tasks (resumable).

Set-up (once; SB3 and torch live in their own venv, never in ``.venv``)::

    python3 -m venv .venv-peers
    .venv-peers/bin/pip install torch==2.13.0 -e '.[peers]'

(on this project's machines ``torch==2.13.0`` is the CPU build on disk; an unpinned
torch pulls a CUDA build of several GB). Then::

    nice -n 10 .venv-peers/bin/python bench/peers.py               # everything, resumable
    .venv-peers/bin/python bench/peers.py --methods qorl           # only the qorl rows
    .venv-peers/bin/python bench/peers.py --report                 # table + figure only
    nice -n 10 .venv-peers/bin/python bench/peers.py --timing --cpu 1   # speed only

Each run (task x method x seed) runs in its own process, one at a time, and is stored
as one JSON file under ``OUT/runs/<task>/<method>/seed_<k>.json`` (written atomically
when the run ends). A later call skips every run whose file exists with the current
fingerprint (task and method settings, and for qorl methods qorl's simulation code):
so after a change to qorl's agents, the same command reruns the qorl runs only.
``--force`` reruns the selected runs anyway. The qorl and textbook rows need no SB3:
``.venv/bin/python bench/peers.py --methods qorl,textbook-q`` works in the project's
own venv.

Outputs in ``OUT`` (default ``results/peers``): ``runs.csv`` (one row per run),
``evaluations.csv`` (one row per evaluation), ``summary.json``, ``table.md`` and
``curves.png``. ``--timing`` makes a timing-only pass into ``OUT/timing``: one seed per
task x method, ``--timing-interactions`` interactions, no evaluations, reporting wall
and CPU seconds per 10k interactions (``OUT/timing/timing.md``). The tasks, thresholds,
budgets and methods are described in ``bench/_peers/`` and docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import NoReturn

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _peers.methods import FAMILIES, Method, methods_for  # noqa: E402
from _peers.tasks import TASKS, Task  # noqa: E402

DEFAULT_OUT = Path("results/peers")
INSTALL = (
    "stable-baselines3 and torch are not installed in this Python; create the peers venv: "
    "python3 -m venv .venv-peers && .venv-peers/bin/pip install torch==2.13.0 -e '.[peers]'"
)


class UsageError(Exception):
    """A bad command-line value (one line, exit code 2)."""


def run_path(out: Path, task: str, method: str, seed: int) -> Path:
    return out / "runs" / task / method.replace(":", "-") / f"seed_{seed}.json"


def _select_tasks(text: str | None) -> list[Task]:
    if text is None:
        return list(TASKS.values())
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in TASKS]
    if bad or not names:
        raise UsageError(f"unknown task(s) {bad or text!r}; known: {', '.join(TASKS)}")
    return [TASKS[n] for n in names]


def _select_methods(task: Task, text: str | None) -> list[Method]:
    available = methods_for(task)
    if text is None:
        return available
    wanted = [w.strip() for w in text.split(",") if w.strip()]
    known = {m.name for t in TASKS.values() for m in methods_for(t)} | set(FAMILIES) | {"paper"}
    bad = [w for w in wanted if w not in known]
    if bad or not wanted:
        raise UsageError(
            f"unknown method(s) {bad or text!r}; known: families {', '.join(FAMILIES)}, "
            f"'paper', or names {', '.join(sorted(known - set(FAMILIES) - {'paper'}))}"
        )
    return [
        m
        for m in available
        if m.name in wanted
        or m.family in wanted
        or ("paper" in wanted and m.name.startswith("paper:"))
    ]


def _seeds(method: Method, args: argparse.Namespace) -> range:
    if args.seeds is not None:
        return range(args.seeds)
    return range(args.sb3_seeds if method.family == "sb3" else args.qorl_seeds)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        """Usage errors in one line, exit code 2."""
        self.exit(2, f"bench/peers.py: error: {message} (see --help)\n")


def parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="bench/peers.py",
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--tasks", help=f"comma-separated, default all: {', '.join(TASKS)}")
    p.add_argument(
        "--methods",
        help="comma-separated method names or families (qorl, textbook, sb3, paper); default all",
    )
    p.add_argument("--qorl-seeds", type=_positive, default=5, help="seeds of qorl and textbook-q")
    p.add_argument("--sb3-seeds", type=_positive, default=3, help="seeds of DQN and PPO")
    p.add_argument("--seeds", type=_positive, help="seeds of every method (overrides both)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder")
    p.add_argument("--force", action="store_true", help="rerun selected runs even if stored")
    p.add_argument(
        "--max-interactions",
        type=_positive,
        help="cap every selected run's budget (recorded; runs of other caps are rerun)",
    )
    p.add_argument(
        "--jobs", type=_positive, default=1, help="runs at a time (default 1: one core each)"
    )
    p.add_argument("--report", action="store_true", help="only write table, CSV and figure")
    p.add_argument("--list", action="store_true", help="list the runs and their state, no work")
    p.add_argument(
        "--stale",
        action="store_true",
        help="report also runs of other code or settings (marked with a dagger)",
    )
    p.add_argument("--timing", action="store_true", help="timing-only pass (see below)")
    p.add_argument("--timing-interactions", type=_positive, default=20_000)
    p.add_argument("--cpu", type=int, help="pin each run's process to this CPU")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    return p


# ------------------------------------------------------------------- a worker
def worker(args: argparse.Namespace) -> int:
    """Run one (task, method, seed) in this process and write its JSON atomically."""
    from _peers.methods import find_method
    from _peers.run import run

    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    task = TASKS[args.worker[0]]
    method = find_method(task, args.worker[1])
    seed = int(args.worker[2])
    if args.timing:
        record = run(
            task,
            method,
            seed,
            interactions=args.timing_interactions,
            evaluate_grid=False,
            progress=not args.no_progress,
        )
        path = args.out / "timing" / task.name / f"{method.name.replace(':', '-')}.json"
    else:
        record = run(task, method, seed, cap=args.max_interactions, progress=not args.no_progress)
        path = run_path(args.out, task.name, method.name, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record), encoding="utf-8")
    os.replace(tmp, path)
    return 0


def _stored(path: Path, task: Task, method: Method, cap: int | None) -> bool:
    """True if ``path`` holds a finished run with the current fingerprint."""
    from _peers.run import fingerprint

    try:
        record = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError):
        return False
    return record.get("fingerprint") == fingerprint(task, method, cap, record.get("versions"))


def _running_elsewhere(args: argparse.Namespace, task: Task, method: Method, seed: int) -> bool:
    """True if another process on this machine runs this job into the same folder (two
    passes started side by side share the work)."""
    want = ["--worker", task.name, method.name, str(seed), "--out", str(args.out)]
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            argv = (proc / "cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        for i in range(len(argv) - len(want) + 1):
            if argv[i : i + len(want)] == want:
                return True
    return False


def _spawn(args: argparse.Namespace, task: Task, method: Method, seed: int) -> int:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", task.name, method.name]
    cmd += [str(seed), "--out", str(args.out)]
    if args.timing:
        cmd += ["--timing", "--timing-interactions", str(args.timing_interactions)]
    if args.cpu is not None:
        cmd += ["--cpu", str(args.cpu)]
    if args.max_interactions is not None:
        cmd += ["--max-interactions", str(args.max_interactions)]
    if args.no_progress:
        cmd.append("--no-progress")
    env = dict(os.environ)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        env[var] = "1"
    return subprocess.call(cmd, env=env)


def main(argv: list[str] | None = None) -> int:
    try:
        args = parser().parse_args(argv)
        if args.worker:
            return worker(args)
        if args.cpu is not None and args.cpu not in os.sched_getaffinity(0):
            raise UsageError(f"--cpu {args.cpu} is not a CPU this process may use")
        tasks = _select_tasks(args.tasks)
        jobs: list[tuple[Task, Method, int]] = []
        for task in tasks:
            for method in _select_methods(task, args.methods):
                seeds = range(1) if args.timing else _seeds(method, args)
                jobs += [(task, method, s) for s in seeds]
        if not jobs:
            raise UsageError("the selection has no runs (check --tasks and --methods)")
    except UsageError as exc:
        print(f"bench/peers.py: error: {exc}", file=sys.stderr)
        return 2
    # seed-major order: an interrupted pass has every task and method at low seeds
    jobs.sort(key=lambda j: (j[2], list(TASKS).index(j[0].name)))
    if args.report:
        return _report(args)
    todo = []
    for task, method, seed in jobs:
        path = (
            args.out / "timing" / task.name / f"{method.name.replace(':', '-')}.json"
            if args.timing
            else run_path(args.out, task.name, method.name, seed)
        )
        cap = None if args.timing else args.max_interactions
        fresh = not args.force and _stored(path, task, method, cap)
        if args.list:
            print(f"{'stored ' if fresh else 'to run '} {task.name:14s} {method.name:14s} {seed}")
        if not fresh:
            todo.append((task, method, seed))
    if args.list:
        print(f"{len(jobs) - len(todo)} stored, {len(todo)} to run")
        return 0
    if any(m.family == "sb3" for _, m, _ in todo) and not all(
        importlib.util.find_spec(name) is not None for name in ("stable_baselines3", "torch")
    ):
        print(f"bench/peers.py: error: {INSTALL}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    failed = []
    print(f"{len(jobs) - len(todo)} runs stored, {len(todo)} to run", flush=True)

    def one(job: tuple[int, tuple[Task, Method, int]]) -> None:
        i, (task, method, seed) = job
        path = run_path(args.out, task.name, method.name, seed)
        cap = None if args.timing else args.max_interactions
        if not args.timing and (
            _running_elsewhere(args, task, method, seed)
            or (not args.force and _stored(path, task, method, cap))
        ):
            print(
                f"[{i}/{len(todo)}] {task.name} {method.name} seed {seed}: done or running "
                "in another process, skipped",
                flush=True,
            )
            return
        t0 = time.perf_counter()
        rc = _spawn(args, task, method, seed)
        status = "ok" if rc == 0 else f"FAILED (exit {rc})"
        print(
            f"[{i}/{len(todo)}] {task.name} {method.name} seed {seed}: {status} in "
            f"{time.perf_counter() - t0:.0f} s (total {time.perf_counter() - start:.0f} s)",
            flush=True,
        )
        if rc != 0:
            failed.append((task.name, method.name, seed))

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        list(pool.map(one, enumerate(todo, 1)))
    _report(args)
    if failed:
        print(f"bench/peers.py: {len(failed)} run(s) failed: {failed}", file=sys.stderr)
        return 1
    return 0


def _report(args: argparse.Namespace) -> int:
    from _peers.report import report, timing_report

    if args.timing:
        print(timing_report(args.out))
    else:
        if args.seeds is not None:
            seeds = dict.fromkeys(("qorl", "textbook", "sb3"), args.seeds)
        else:
            seeds = {"qorl": args.qorl_seeds, "textbook": args.qorl_seeds, "sb3": args.sb3_seeds}
        print(report(args.out, include_stale=args.stale, seeds=seeds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
