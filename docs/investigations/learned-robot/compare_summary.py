"""Compare every field of a baseline summary.json with a new one (wall times aside).

    python compare_summary.py BASELINE/summary.json NEW/summary.json

Prints each differing path and exits 1 if any field of the baseline differs; fields
only in the new file are listed as added.
"""

from __future__ import annotations

import json
import sys
from typing import Any

TIMING = {"wall_seconds", "eval_seconds"}


def walk(old: Any, new: Any, path: str, diffs: list[str]) -> None:
    if isinstance(old, dict):
        if not isinstance(new, dict):
            diffs.append(f"{path}: type changed")
            return
        for key, value in old.items():
            if key in TIMING:
                continue
            if key not in new:
                diffs.append(f"{path}/{key}: missing")
            else:
                walk(value, new[key], f"{path}/{key}", diffs)
    elif isinstance(old, list):
        if not isinstance(new, list) or len(old) != len(new):
            diffs.append(f"{path}: list changed")
            return
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            walk(a, b, f"{path}[{i}]", diffs)
    elif old != new:
        diffs.append(f"{path}: {old!r} -> {new!r}")


def added(old: Any, new: Any, path: str, out: list[str]) -> None:
    if isinstance(old, dict) and isinstance(new, dict):
        for key, value in new.items():
            if key not in old:
                out.append(f"{path}/{key}")
            else:
                added(old[key], value, f"{path}/{key}", out)


def main() -> int:
    old = json.load(open(sys.argv[1], encoding="utf-8"))
    new = json.load(open(sys.argv[2], encoding="utf-8"))
    diffs: list[str] = []
    walk(old, new, "", diffs)
    extra: list[str] = []
    added(old, new, "", extra)
    keys = sorted({p.rsplit("/", 1)[-1] for p in extra})
    print(f"added fields: {', '.join(keys) if keys else 'none'}")
    for d in diffs:
        print("DIFF", d)
    print("identical (timings aside)" if not diffs else f"{len(diffs)} differences")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
