"""PS+DE's bonus factor, 0.02 S against the default 0.05 S, on seeds bench/tasks.py does not use.

``bench/tasks.py`` judges seeds 0-4; this check trains PS+DE with ``make_agent``
defaults on seeds 5-9 of five of its tasks, once with
``epsilon_per_scale`` = 0.02 and once with 0.05 (qorl 0.3.0's default), and
prints how many seeds reach the bench's target with the final greedy policy::

    .venv/bin/python docs/investigations/defaults/epsilon_check.py 0.02
    .venv/bin/python docs/investigations/defaults/epsilon_check.py 0.05
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from _bench import B
from epsilon_sweep import run

TASKS = ("lake8", "mountaincar40", "cartpole2304", "lake4", "taxi")
BY_NAME = {t.name: t for t in B.TASKS}


def main() -> None:
    factor = float(sys.argv[1])
    settings = B.Settings(interactions={t.name: t.interactions for t in B.TASKS})
    optima = {n: B.optimum(BY_NAME[n], settings, Path(__file__).parent / "results") for n in TASKS}
    results: dict[str, list[tuple[bool, float]]] = {}
    jobs = [(n, s, factor) for n in TASKS for s in range(5, 10)]
    with ProcessPoolExecutor(2) as pool:
        for point in pool.map(run, jobs):
            name = point["task"]
            best = optima[name]
            ok = B.reached(BY_NAME[name], point, best, "exact" if best else "mc")
            score = point["exact_return"] if best else point["mean_return"]
            results.setdefault(name, []).append((ok, round(score, 3)))
    for name, rows in results.items():
        hits = sum(ok for ok, _ in rows)
        print(f"epsilon {factor} S, {name}: {hits}/5, final {[s for _, s in rows]}")


if __name__ == "__main__":
    main()
