"""Scale-freeness: compare runs on TASK@x100 / TASK@x0.01 with the same seeds on TASK.

Usage: python scale.py DESIGN [DESIGN ...] [--file results/runs.jsonl]

Per (task, factor, method): seeds whose final greedy policy has the same exact return
as the unscaled run's (to 1e-9 |J*|), seeds whose greedy array is identical (it can
differ where actions tie exactly in one run and to rounding in the other), seeds reaching the target (scaled J*), and the exact returns divided
by the factor (equal to the unscaled ones when the behaviour is the same).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from tasks import HERE, split_name

p = argparse.ArgumentParser()
p.add_argument("designs", nargs="+")
p.add_argument("--file", default=str(HERE / "results" / "runs.jsonl"))
a = p.parse_args()
rows = [json.loads(x) for x in Path(a.file).read_text().splitlines()]
by = {(r["task"], r["method"], r["design"], r["seed"]): r for r in rows if "greedy" in r}
groups: dict[tuple[str, str, str, float], list[tuple[dict, dict]]] = defaultdict(list)
for (task, method, design, seed), r in by.items():
    base, factor = split_name(task)
    if factor == 1.0 or design not in a.designs:
        continue
    ref = by.get((base, method, design, seed))
    if ref is not None:
        groups[(design, base, method, factor)].append((ref, r))
print("| design | task | method | reward factor | same exact return as x1 | identical greedy "
      "array | reached (x1) | reached (scaled) | exact return / factor (x1) |")
print("|---|---|---|---|---|---|---|---|---|")
for key in sorted(groups):
    design, base, method, factor = key
    pairs = groups[key]
    same = sum(ref["greedy"] == r["greedy"] for ref, r in pairs)
    same_j = sum(abs(r["exact"] / factor - ref["exact"]) <= 1e-9 * max(1.0, abs(ref["j_star"]))
                 for ref, r in pairs)
    ok1 = sum(ref["ok"] for ref, _ in pairs)
    ok2 = sum(r["ok"] for _, r in pairs)
    ex = ", ".join(f"{r['exact'] / factor:.3f}" for _, r in pairs)
    ex1 = ", ".join(f"{ref['exact']:.3f}" for ref, _ in pairs)
    n = len(pairs)
    print(f"| {design} | {base} | {method} | {factor:g} | {same_j}/{n} | {same}/{n} | {ok1}/{n} | "
          f"{ok2}/{n} | "
          f"{ex} ({ex1}) |")
