"""The PPO-target table (docs/experiments.md, "Beat PPO") of finished experiment folders.

    python docs/investigations/learned-robot/target_table.py results /tmp/memory_suite ...

Per method: the mean of the last 50 training episodes, how many runs' trailing
50-episode mean stays <= 85 actions (PPO's final level) and how many get there within
10,000 interactions, and the final greedy / behaviour policies on the held-out layouts.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from qorl.experiments.analysis import summarize
from qorl.experiments.config import ExperimentConfig
from qorl.experiments.runner import all_jobs, load_run
from qorl.experiments.variants import format_target, target_rows


def load_any(folder: str) -> tuple[ExperimentConfig, list[Any], dict[str, Any]]:
    """Like ``load_experiment``, but each run is read with the fingerprint of its own
    done marker (so folders made by an earlier commit of the code can be re-analysed)."""
    out = Path(folder)
    config = ExperimentConfig.from_dict(json.loads((out / "config.json").read_text("utf-8")))
    reference = json.loads((out / "scripted.json").read_text("utf-8"))
    results = []
    for method, index in all_jobs(config):
        marker = out / "runs" / method / f"run_{index:03d}.done.json"
        fingerprint = json.loads(marker.read_text("utf-8"))["fingerprint"]
        result = load_run(out, method, index, fingerprint)
        if result is None:
            raise ValueError(f"{folder}: run {index} of {method!r} is unreadable")
        results.append(result)
    return config, results, reference


def main() -> int:
    for folder in sys.argv[1:]:
        config, results, reference = load_any(folder)
        summary = summarize(config, results, reference)
        print(f"{folder} ({dict(config.env_kwargs)}, {config.interactions} interactions)")
        print(format_target(target_rows(config, results, summary)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
