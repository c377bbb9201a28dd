"""Any task, not just CupFinder: ``make_agent`` defaults on six Gymnasium tasks.

Usage::

    .venv/bin/python bench/tasks.py [--out bench/results/tasks] [--tasks taxi,cliff,...]
        [--methods q,dyna,ps,ps+de] [--seeds 5] [--workers 1] [--settings library|paper]
        [--quick] [--no-progress]

For every task x method x seed: ``qorl.make_agent(method, env=env)`` with its defaults
(no per-task settings; the discount follows the env's time limit), or with
``--settings paper`` the paper's CupFinder values (``paper_agent_kwargs``), trained with
``qorl.training.train`` (its default planning budget, 2000 value updates per
interaction) in ten chunks of a tenth of the budget; after each
chunk the greedy policy is evaluated with ``qorl.evaluate`` on a separate env: 100
episodes (Monte-Carlo) and, on the toy-text tasks, its exact expected return from the
env's true model ``env.unwrapped.P`` over the task's time limit. Each run's record
(the evaluation curve, interactions, value updates, episodes) is written as JSON under
``OUT/runs/<task>/<method>/seed_<s>.json`` when the run finishes; a rerun skips the
runs whose file holds the same settings and the same qorl code
(``qorl.experiments.config.code_fingerprint``: a change to the agents, model,
planners, exploration, shaping, envs or training loop reruns every run). At the end
``OUT/table.md`` and ``OUT/summary.json`` give "reached the target in k/5 seeds",
judged on the policy at the end of the budget.

Tasks and targets
-----------------
=============  ===============================  =============  ===========================
task           env                              interactions   target
=============  ===============================  =============  ===========================
taxi           Taxi-v4 (limit 200)              20,000         exact >= optimal - 5%
cliff          CliffWalking-v1, limit 500       5,000          exact >= optimal - 5%
lake4          FrozenLake-v1 slippery (100)     20,000         exact >= optimal - 5%
lake8          FrozenLake8x8-v1 slippery (200)  100,000        exact >= optimal - 5%
mountaincar    MountainCar-v0, 20 x 20 bins     50,000         all 100 reach the goal, mean >= -150
cartpole       CartPole-v1, 162 boxes           50,000         mean return >= 475
mountaincar40  MountainCar-v0, 40 x 40 bins     50,000         as mountaincar
cartpole432    CartPole-v1, 432 boxes           50,000         as cartpole
cartpole2304   CartPole-v1, 2304 boxes          50,000         as cartpole
=============  ===============================  =============  ===========================

"Optimal" on the toy-text tasks, from ``P`` (``qorl.evaluation.best_stationary_return``):
the best exact return over the time limit H among the gamma-optimal deterministic
stationary policies (policy iteration, ties to the lowest action) for gamma on the grid
``qorl.evaluation.GAMMA_GRID`` (1 - 10^-k, k = 1, 1.25, ..., 5, and 0.95). The best
non-stationary H-step return (``finite_horizon_optimum``) is reported beside it as an
upper bound. "Within 5%" is ``return >= optimal - 0.05 * |optimal|`` (for negative
returns too).

Discretizations. The first two were chosen once, before any run, the same for every
method: MountainCar, Gymnasium's ``DiscretizeObservation`` with 20 equal bins per
dimension (400 states; a velocity cell of 0.007 against at most 0.0035 of change per
step, a position cell of 0.09 against a top speed of 0.07, so an action crosses a cell
boundary within a few steps, and 50,000 interactions give about 40 per state-action
pair); CartPole, the 162 boxes of Michie & Chambers (1968),
``qorl.envs.discretize.CARTPOLE_BOXES``. Every method missed both targets on them
(docs/benchmarks.md), so the last three tasks were added afterwards with the finer cuts
that the defaults' investigation (docs/investigations/defaults) had measured: 40 x 40
equal bins, :data:`CARTPOLE_432` (the 162 boxes with the pole angle also cut at +-3
degrees and its velocity at 0 and +-15 degrees/s) and :data:`CARTPOLE_2304` (finer
again). They are a second attempt, made after the first results and after a 5-seed check
of PS+DE on each: every row is reported.

Seeds: the agent gets seed ``s``, the training env is reset with seed ``s``, evaluation
episode k after every chunk with seed ``10_000 * (s + 1) + k`` (the same start states
for every method and checkpoint). ``--quick`` is a smoke test (tiny budgets, 2 seeds,
5 evaluation episodes, a 3-value gamma grid): its numbers mean nothing.

This is a benchmark, not a test: it asserts nothing. Learning results (returns,
interactions, value updates) do not depend on the machine's load; wall times do.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # small dense solves; threads only contend

import argparse  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from concurrent.futures import ProcessPoolExecutor, as_completed  # noqa: E402
from dataclasses import asdict, dataclass, field  # noqa: E402
from datetime import UTC, datetime  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import qorl  # noqa: E402
from qorl.agents.registry import canonical_method  # noqa: E402
from qorl.envs.discretize import CARTPOLE_BOXES, discretize  # noqa: E402
from qorl.evaluation import (  # noqa: E402
    GAMMA_GRID,
    best_stationary_return,
    finite_horizon_optimum,
    has_model,
)
from qorl.experiments.config import code_fingerprint, paper_agent_kwargs  # noqa: E402
from qorl.training import check_discrete_env, train  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _stats import rate_with_interval  # noqa: E402

METHODS: tuple[str, ...] = ("q", "dyna", "ps", "ps+de")

_DEG = np.pi / 180.0
#: CartPole's 3 x 3 x 8 x 6 = 432 boxes: Michie & Chambers' cuts (x +-0.8 m, x_dot
#: +-0.5 m/s), the pole angle at 0, +-1, +-3 and +-6 degrees, its angular velocity at 0,
#: +-15 and +-50 degrees/s (the investigation's "mid" layout).
CARTPOLE_432: tuple[tuple[float, ...], ...] = (
    (-0.8, 0.8),
    (-0.5, 0.5),
    tuple(d * _DEG for d in (-6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0)),
    tuple(d * _DEG for d in (-50.0, -15.0, 0.0, 15.0, 50.0)),
)
#: CartPole's 6 x 6 x 8 x 8 = 2304 boxes: the cart also cut at 0 and +-1.6 m, its
#: velocity at 0 and +-1 m/s, the pole as in :data:`CARTPOLE_432` and its angular
#: velocity also at +-100 degrees/s (the investigation's "fine" layout).
CARTPOLE_2304: tuple[tuple[float, ...], ...] = (
    (-1.6, -0.8, 0.0, 0.8, 1.6),
    (-1.0, -0.5, 0.0, 0.5, 1.0),
    CARTPOLE_432[2],
    tuple(d * _DEG for d in (-100.0, -50.0, -15.0, 0.0, 15.0, 50.0, 100.0)),
)


@dataclass(frozen=True)
class Task:
    """One benchmark task (data: the harness reads nothing else)."""

    name: str
    env_id: str
    kwargs: dict[str, Any]
    interactions: int
    target: str
    """"optimal" (toy text: exact return within 5% of optimal), "mountaincar" or "cartpole"."""
    bins: Any = None
    """``qorl.envs.discretize.discretize`` spec for Box observations."""
    label: str = ""


TASKS: tuple[Task, ...] = (
    Task("taxi", "Taxi-v4", {}, 20_000, "optimal", label="Taxi-v4 (20k)"),
    Task(
        "cliff",
        "CliffWalking-v1",
        {"max_episode_steps": 500},
        5_000,
        "optimal",
        label="CliffWalking-v1 (5k, 500-step limit)",
    ),
    Task(
        "lake4",
        "FrozenLake-v1",
        {"is_slippery": True},
        20_000,
        "optimal",
        label="FrozenLake 4x4 slippery (20k)",
    ),
    Task(
        "lake8", "FrozenLake8x8-v1", {}, 100_000, "optimal", label="FrozenLake 8x8 slippery (100k)"
    ),
    Task(
        "mountaincar",
        "MountainCar-v0",
        {},
        50_000,
        "mountaincar",
        bins=20,
        label="MountainCar-v0, 20x20 bins (50k)",
    ),
    Task(
        "cartpole",
        "CartPole-v1",
        {},
        50_000,
        "cartpole",
        bins=[list(e) for e in CARTPOLE_BOXES],
        label="CartPole-v1, 162 boxes (50k)",
    ),
    Task(
        "mountaincar40",
        "MountainCar-v0",
        {},
        50_000,
        "mountaincar",
        bins=40,
        label="MountainCar-v0, 40x40 bins (50k)",
    ),
    Task(
        "cartpole432",
        "CartPole-v1",
        {},
        50_000,
        "cartpole",
        bins=[list(e) for e in CARTPOLE_432],
        label="CartPole-v1, 432 boxes (50k)",
    ),
    Task(
        "cartpole2304",
        "CartPole-v1",
        {},
        50_000,
        "cartpole",
        bins=[list(e) for e in CARTPOLE_2304],
        label="CartPole-v1, 2304 boxes (50k)",
    ),
)


@dataclass(frozen=True)
class Settings:
    """What a run's result depends on besides task, method and seed."""

    interactions: dict[str, int]
    chunks: int = 10
    eval_episodes: int = 100
    max_updates_per_step: int = 2000
    gammas: tuple[float, ...] = GAMMA_GRID
    quick: bool = False
    agent_settings: str = "library"
    """``"library"``: make_agent's defaults; ``"paper"``: the paper experiment's values."""


def agent_kwargs(method: str, settings: Settings) -> dict[str, Any]:
    """The keywords the bench passes to ``make_agent`` besides env and seed: none, or
    with ``--settings paper`` the paper experiment's values, passed as numbers
    (``qorl.experiments.config.paper_agent_kwargs``)."""
    return paper_agent_kwargs(method) if settings.agent_settings == "paper" else {}


def make_env(task: Task) -> gym.Env[Any, Any]:
    return discretize(gym.make(task.env_id, **task.kwargs), task.bins)


def horizon_of(env: gym.Env[Any, Any]) -> int:
    spec = env.spec
    limit = None if spec is None else spec.max_episode_steps
    if limit is None:
        raise ValueError(f"{env} has no time limit")
    return int(limit)


# ------------------------------------------------------------------- optimum
def optimum(task: Task, settings: Settings, out: Path) -> dict[str, Any] | None:
    """The toy-text task's optimum from P (cached in OUT/optima/<task>.json)."""
    if task.target != "optimal":
        return None
    path = out / "optima" / f"{task.name}.json"
    key = {"gammas": list(settings.gammas)}
    if path.exists():
        cached = json.loads(path.read_text())
        if cached.get("key") == key:
            return dict(cached)
    env = make_env(task)
    h = horizon_of(env)
    best = best_stationary_return(env, horizon=h, gammas=settings.gammas)
    record = {
        "key": key,
        "horizon": h,
        "optimal": best.value,
        "gamma": best.gamma,
        "per_gamma": {str(g): v for g, v in best.per_gamma.items()},
        "finite_horizon_optimum": finite_horizon_optimum(env, horizon=h),
        "threshold": best.value - 0.05 * abs(best.value),
    }
    _write_json(path, record)
    return record


# -------------------------------------------------------------------- a run
@dataclass
class Job:
    task: Task
    method: str
    seed: int
    settings: Settings
    out: str
    fingerprint: dict[str, Any] = field(default_factory=dict)

    @property
    def path(self) -> Path:
        return Path(self.out) / "runs" / self.task.name / self.method / f"seed_{self.seed}.json"


@functools.cache
def _qorl_code() -> str:
    """qorl's simulation code's hash (read once: it cannot change during a run)."""
    return code_fingerprint()


def fingerprint(task: Task, method: str, seed: int, settings: Settings) -> dict[str, Any]:
    env = make_env(task)
    # the settings this code gives the agent
    config = qorl.make_agent(method, env=env, **agent_kwargs(method, settings)).get_config()
    env.close()
    return {
        "task": asdict(task) | {"interactions": settings.interactions[task.name]},
        "method": method,
        "agent_config": config,
        "seed": seed,
        "chunks": settings.chunks,
        "eval_episodes": settings.eval_episodes,
        "max_updates_per_step": settings.max_updates_per_step,
        "qorl_code": _qorl_code(),
    }


def _write_json(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def run_job(job: Job) -> dict[str, Any]:
    """Train one agent in chunks, evaluating after each; write and return the record."""
    task, settings = job.task, job.settings
    env, eval_env = make_env(task), make_env(task)
    n_states, n_actions = check_discrete_env(env)
    agent = qorl.make_agent(
        job.method, env=env, seed=job.seed, **agent_kwargs(job.method, settings)
    )
    total = settings.interactions[task.name]
    curve = []
    episodes = 0
    done = 0
    train_seconds = 0.0
    for chunk in range(settings.chunks):
        size = total * (chunk + 1) // settings.chunks - done
        start = time.perf_counter()
        records = train(
            agent,
            env,
            interactions=size,
            seed=job.seed,
            max_updates_per_step=settings.max_updates_per_step,
        )
        train_seconds += time.perf_counter() - start
        done += size
        episodes += len(records)
        summary = qorl.evaluate(
            agent, eval_env, episodes=settings.eval_episodes, seed=10_000 * (job.seed + 1)
        )
        curve.append(
            {
                "interactions": done,
                "value_updates": int(agent.updates),
                "episodes": episodes,
                "mean_return": summary.mean_return,
                "std_return": summary.std_return,
                "mean_length": summary.mean_length,
                "terminated": sum(e.terminated for e in summary.episodes),
                "eval_episodes": len(summary.episodes),
                "exact_return": summary.exact_return,
            }
        )
    env.close()
    eval_env.close()
    record = {
        "fingerprint": job.fingerprint,
        "curve": curve,
        "final": curve[-1],
        "train_seconds": train_seconds,
        "has_model": has_model(eval_env),
    }
    _write_json(job.path, record)
    return record


def load_done(job: Job) -> dict[str, Any] | None:
    try:
        record = json.loads(job.path.read_text())
    except (OSError, ValueError):
        return None
    return record if record.get("fingerprint") == job.fingerprint else None


# ----------------------------------------------------------------- analysis
def reached(task: Task, point: dict[str, Any], best: dict[str, Any] | None, by: str) -> bool:
    """Did the policy evaluated at ``point`` meet the task's target?"""
    if task.target == "optimal":
        assert best is not None
        value = point["exact_return"] if by == "exact" else point["mean_return"]
        return value is not None and value >= best["threshold"] - 1e-9
    if task.target == "mountaincar":
        return point["terminated"] == point["eval_episodes"] and point["mean_return"] >= -150.0
    return bool(point["mean_return"] >= 475.0)


def summarize(
    tasks: list[Task],
    methods: list[str],
    seeds: list[int],
    settings: Settings,
    results: dict[tuple[str, str, int], dict[str, Any]],
    optima: dict[str, dict[str, Any] | None],
) -> tuple[str, dict[str, Any]]:
    """The markdown tables and the JSON summary of finished runs."""
    n = len(seeds)
    summary: dict[str, Any] = {"tasks": {}}
    head = "| task | " + " | ".join(methods) + " |\n|---|" + "---|" * len(methods)
    lines = [head]
    detail = [
        "| task | method | final return (mean over seeds) | min..max | first reached (mean, "
        "reaching seeds) | value updates (mean) |",
        "|---|---|---|---|---|---|",
    ]
    for task in tasks:
        best = optima.get(task.name)
        cells = []
        summary["tasks"][task.name] = {"label": task.label, "optimum": best, "methods": {}}
        for method in methods:
            runs = [results[(task.name, method, s)] for s in seeds]
            by = "exact" if task.target == "optimal" else "mc"
            final_ok = [reached(task, r["final"], best, by) for r in runs]
            mc_ok = [reached(task, r["final"], best, "mc") for r in runs]
            firsts = []
            for r in runs:
                hits = [p["interactions"] for p in r["curve"] if reached(task, p, best, by)]
                if hits:
                    firsts.append(hits[0])
            key = "exact_return" if by == "exact" else "mean_return"
            finals = [float(r["final"][key]) for r in runs]
            updates = float(np.mean([r["final"]["value_updates"] for r in runs]))
            if task.target == "optimal":
                cells.append(f"{rate_with_interval(sum(final_ok), n)} (MC {sum(mc_ok)}/{n})")
            else:
                cells.append(rate_with_interval(sum(final_ok), n))
            first = f"{np.mean(firsts):,.0f} ({len(firsts)}/{n})" if firsts else f"- (0/{n})"
            detail.append(
                f"| {task.name} | {method} | {np.mean(finals):.3f} | {min(finals):.3f}.."
                f"{max(finals):.3f} | {first} | {updates:,.0f} |"
            )
            summary["tasks"][task.name]["methods"][method] = {
                "reached": sum(final_ok),
                "reached_mc": sum(mc_ok),
                "seeds": n,
                "final_returns": finals,
                "first_reached": firsts,
                "mean_value_updates": updates,
                "interactions": settings.interactions[task.name],
            }
        lines.append(f"| {task.label} | " + " | ".join(cells) + " |")
    notes = []
    for task in tasks:
        best = optima.get(task.name)
        if best is not None:
            notes.append(
                f"- {task.name}: optimal {best['optimal']:.4f} (gamma {best['gamma']:g}, horizon "
                f"{best['horizon']}; non-stationary upper bound "
                f"{best['finite_horizon_optimum']:.4f}); target >= {best['threshold']:.4f}"
            )
    notes.append(
        "- mountaincar: every one of the evaluation episodes reaches the goal and mean >= -150"
    )
    notes.append("- cartpole: mean return >= 475")
    table = (
        "Reached the target with the final greedy policy, in k of the seeds, with the 95% "
        "Wilson interval of the rate (toy-text tasks: by exact return; MC = by the mean of "
        "the evaluation episodes)\n\n"
        + "\n".join(lines)
        + "\n\nTargets\n\n"
        + "\n".join(notes)
        + "\n\nFinal greedy return (exact where available, else the evaluation mean), first "
        "checkpoint at which the target was met, value updates\n\n" + "\n".join(detail) + "\n"
    )
    return table, summary


# --------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench/results/tasks", help="results folder")
    parser.add_argument("--tasks", default=",".join(t.name for t in TASKS))
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--quick", action="store_true", help="tiny budgets: a smoke test")
    parser.add_argument(
        "--settings",
        choices=("library", "paper"),
        default="library",
        help="the agents' settings: make_agent's defaults, or the paper's CupFinder values",
    )
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    by_name = {t.name: t for t in TASKS}
    tasks = []
    for name in [n.strip() for n in args.tasks.split(",") if n.strip()]:
        if name not in by_name:
            parser.error(f"unknown task {name!r} (known: {', '.join(by_name)})")
        tasks.append(by_name[name])
    methods = [canonical_method(m) for m in args.methods.split(",")]
    if args.seeds < 1 or args.workers < 1:
        parser.error("--seeds and --workers must be >= 1")
    if args.quick:
        settings = Settings(
            interactions={t.name: 200 for t in TASKS},
            chunks=2,
            eval_episodes=5,
            max_updates_per_step=50,
            gammas=(0.9, 0.99, 0.999),
            quick=True,
            agent_settings=args.settings,
        )
        seeds = list(range(min(args.seeds, 2)))
    else:
        settings = Settings(
            interactions={t.name: t.interactions for t in TASKS}, agent_settings=args.settings
        )
        seeds = list(range(args.seeds))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    optima = {t.name: optimum(t, settings, out) for t in tasks}
    jobs = [
        Job(t, m, s, settings, str(out), fingerprint(t, m, s, settings))
        for t in tasks
        for m in methods
        for s in seeds
    ]
    results: dict[tuple[str, str, int], dict[str, Any]] = {}
    todo = []
    for job in jobs:
        loaded = load_done(job)
        if loaded is None:
            todo.append(job)
        else:
            results[(job.task.name, job.method, job.seed)] = loaded
    bar = tqdm(
        total=len(jobs), initial=len(results), unit="run", disable=args.no_progress, file=sys.stderr
    )
    start = time.perf_counter()
    if args.workers == 1:
        for job in todo:
            bar.set_postfix_str(f"{job.task.name} {job.method} seed {job.seed}")
            results[(job.task.name, job.method, job.seed)] = run_job(job)
            bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = {pool.submit(run_job, job): job for job in todo}
            for future in as_completed(futures):
                job = futures[future]
                results[(job.task.name, job.method, job.seed)] = future.result()
                bar.set_postfix_str(f"{job.task.name} {job.method} seed {job.seed}")
                bar.update(1)
    bar.close()
    table, summary = summarize(tasks, methods, seeds, settings, results, optima)
    summary["run"] = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}",
        "runs": len(jobs),
        "resumed": len(jobs) - len(todo),
        "seconds": time.perf_counter() - start,
        "quick": settings.quick,
    }
    _write_json(out / "summary.json", summary)
    (out / "table.md").write_text(table)
    print(table)
    print(
        f"{len(jobs)} runs ({len(jobs) - len(todo)} resumed from disk) in "
        f"{summary['run']['seconds']:.0f} s; results in {out}/"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
