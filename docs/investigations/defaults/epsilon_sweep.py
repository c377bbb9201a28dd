"""PS+DE's bonus factor swept on 20 seeds that ``bench/tasks.py`` does not use.

``epsilon_check.py`` compared two factors on 5 seeds. This sweep trains PS+DE with
``make_agent`` defaults and ``epsilon_per_scale`` set to each factor
on seeds 5-24 of the three tasks the factor trades between (FrozenLake 8x8,
MountainCar 40x40, CartPole 2304 boxes), judges each run's final greedy policy by the
bench's target, and appends one JSON line per run to ``results/epsilon_sweep.jsonl``
(runs already there are skipped), then prints the table::

    .venv/bin/python docs/investigations/defaults/epsilon_sweep.py 0.02 0.03 0.04 0.05

The 240 runs of 2026-12-21 (about 25 minutes on 2 cores) are in
``data/epsilon_sweep.jsonl.gz``; they were made with qorl 0.3.0, where the factor was
the module constant this script then set, and the keyword gives the same runs
(checked on two of them).
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from _bench import B

import qorl
from qorl.training import train

TASKS = ("lake8", "mountaincar40", "cartpole2304")
SEEDS = range(5, 25)
BY_NAME = {t.name: t for t in B.TASKS}
OUT = Path(__file__).parent / "results"
LOG = OUT / "epsilon_sweep.jsonl"


def run(job: tuple[str, int, float]) -> dict[str, Any]:
    name, seed, factor = job
    task = BY_NAME[name]
    env, eval_env = B.make_env(task), B.make_env(task)
    agent = qorl.make_agent("ps+de", env=env, seed=seed, epsilon_per_scale=factor)
    done = 0
    for chunk in range(10):
        size = task.interactions * (chunk + 1) // 10 - done
        train(agent, env, interactions=size, seed=seed)
        done += size
    summary = qorl.evaluate(agent, eval_env, episodes=100, seed=10_000 * (seed + 1))
    return {
        "task": name,
        "seed": seed,
        "factor": factor,
        "mean_return": summary.mean_return,
        "exact_return": summary.exact_return,
        "terminated": sum(e.terminated for e in summary.episodes),
        "eval_episodes": len(summary.episodes),
    }


def table(rows: list[dict[str, Any]]) -> None:
    settings = B.Settings(interactions={t.name: t.interactions for t in B.TASKS})
    optima = {n: B.optimum(BY_NAME[n], settings, OUT) for n in TASKS}
    cells: dict[tuple[float, str], list[bool]] = {}
    for r in rows:
        best = optima[r["task"]]
        ok = B.reached(BY_NAME[r["task"]], r, best, "exact" if best else "mc")
        cells.setdefault((r["factor"], r["task"]), []).append(ok)
    print("factor | " + " | ".join(TASKS))
    for factor in sorted({f for f, _ in cells}):
        hits = [cells.get((factor, t), []) for t in TASKS]
        print(f"{factor} S | " + " | ".join(f"{sum(h)}/{len(h)}" for h in hits))


def main() -> None:
    factors = [float(a) for a in sys.argv[1:]]
    OUT.mkdir(exist_ok=True)
    rows = [json.loads(line) for line in LOG.read_text().splitlines()] if LOG.exists() else []
    done = {(r["task"], r["seed"], r["factor"]) for r in rows}
    jobs = [(n, s, f) for f in factors for n in TASKS for s in SEEDS if (n, s, f) not in done]
    with ProcessPoolExecutor(2) as pool, LOG.open("a") as log:
        for row in pool.map(run, jobs):
            log.write(json.dumps(row) + "\n")
            log.flush()
            rows.append(row)
    table([r for r in rows if r["factor"] in factors])


if __name__ == "__main__":
    main()
