"""Summarise results/*.jsonl: per task x method x design, seeds reaching the target.

Usage: python table.py [FILE] [--designs a,b] [--tasks t1,t2] [--env-kwargs JSON]

Cells: "k/n" seeds whose greedy policy meets the target at the end of training;
exact return (mean over seeds, min-max), Monte-Carlo mean of 100 episodes; median
first checkpoint meeting the target; value updates per interaction (mean).
"""

from __future__ import annotations

import argparse
import gzip
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from tasks import HERE

p = argparse.ArgumentParser()
p.add_argument("file", nargs="?", default=str(HERE / "results" / "runs.jsonl"))
p.add_argument("--designs")
p.add_argument("--tasks")
p.add_argument("--methods")
p.add_argument("--env-kwargs")
a = p.parse_args()

path = Path(a.file)
text = gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()
rows = [json.loads(x) for x in text.splitlines()]
groups: dict[tuple[str, str, str, str], list[dict]] = defaultdict(list)
order: list[tuple[str, str, str, str]] = []
for r in rows:
    if a.designs and r["design"] not in a.designs.split(","):
        continue
    if a.tasks and r["task"] not in a.tasks.split(","):
        continue
    if a.methods and r["method"] not in a.methods.split(","):
        continue
    kw = json.dumps(r["env_kwargs"], sort_keys=True)
    if a.env_kwargs is not None and kw != a.env_kwargs:
        continue
    key = (r["task"], r["design"], r["method"], kw)
    if key not in groups:
        order.append(key)
    groups[key].append(r)

print("| task | design | method | reached | exact return (min-max) / J* | MC mean | "
      "first reached (median) | updates/interaction |")
print("|---|---|---|---|---|---|---|---|")
if a.designs:
    rank = {d: i for i, d in enumerate(a.designs.split(","))}
    order.sort(key=lambda k: (k[0], rank[k[1]], k[2]))
for key in order:
    rs = sorted(groups[key], key=lambda r: r["seed"])
    task, dname, method, kw = key
    ok = sum(r["ok"] for r in rs)
    if "exact" in rs[0]:
        ex = np.array([r["exact"] for r in rs])
        ex_s = f"{ex.mean():.3f} ({ex.min():.3f}-{ex.max():.3f}) / {rs[0]['j_star']:.3f}"
    else:
        term = np.mean([r["mc"]["terminated"] for r in rs])
        ex_s = f"(MC only; terminated {term:.2f})"
    mc = np.mean([r["mc"]["mean"] for r in rs])
    firsts = [r["first_reached"] for r in rs if r["first_reached"] is not None]
    first = f"{int(np.median(firsts)):,}" if firsts else "-"
    upi = np.mean([r["updates_per_interaction"] for r in rs])
    extra = "" if kw == "{}" else f" {kw}"
    print(f"| {task}{extra} | {dname} | {method} | {ok}/{len(rs)} | {ex_s} | {mc:.3f} | "
          f"{first} | {upi:.0f} |")
