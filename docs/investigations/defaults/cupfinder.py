"""CupFinder-v0 with a candidate design vs the paper's values, as `qorl reproduce` reports it.

Usage: python cupfinder.py DESIGN [DESIGN ...] [--runs 5] [--interactions 30000]

Each run is ``qorl.experiments.runner.run_one`` (same seeding, training loop, held-out
greedy evaluation every 1000 interactions on the 50 held-out layouts) with the agent
built by ``designs.build`` instead of ``make_agent``; the table is
``qorl.experiments.analysis.format_table`` of ``summarize``. Summaries are written
to results/cupfinder_<design>.json.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from designs import build, parse
from qorl.envs.cupfinder import potential_table
from qorl.experiments import analysis, runner
from qorl.experiments.config import METHOD_ORDER, ExperimentConfig
from tasks import HERE


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("designs", nargs="+")
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--interactions", type=int, default=30_000)
    p.add_argument("--methods", default=",".join(METHOD_ORDER))
    a = p.parse_args()
    methods = a.methods.split(",")
    for dname in a.designs:
        d = parse(dname)

        def make(config: ExperimentConfig, spec: Any, n_s: int, n_a: int, seed: Any,
                 d: dict[str, Any] = d) -> Any:
            pot = potential_table() if spec.transformed_reward else None
            return build(spec.name, d, n_s, n_a, 500, seed, potential=pot)

        runner.make_run_agent = make  # the runner looks it up at call time
        config = ExperimentConfig(runs=a.runs, interactions=a.interactions)
        config = config.replace(methods=tuple(config.method(m) for m in methods))
        results = []
        for m in methods:
            for i in range(a.runs):
                r = runner.run_one(config, m, i)
                results.append(r)
                fe = r.final_evaluation
                print(f"{dname} {m} run {i}: updates {r.total_value_updates} "
                      f"final held-out {fe.mean_actions:.1f} / {fe.success_rate:.2f}", flush=True)
        reference = runner.scripted_reference(config)
        summary = analysis.summarize(config, results, reference)
        summary["design"] = {k: v for k, v in d.items()}
        (HERE / "results" / f"cupfinder_{dname}.json").write_text(json.dumps(summary, indent=1))
        print(f"design {dname}: {d}")
        print(analysis.format_table(summary), flush=True)


if __name__ == "__main__":
    main()
