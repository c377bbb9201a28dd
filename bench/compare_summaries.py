"""Compare two ``summary.json`` files of ``qorl reproduce`` (or ``qorl sweep`` points).

Every number, string and list must be identical (exact float equality), except the
wall-clock timings (keys ending in ``seconds``), which differ from run to run. Used to
check that a change of the code changed no learning result:

    .venv/bin/python bench/compare_summaries.py OLD/summary.json NEW/summary.json

Prints how many values were compared and every difference; exit status 1 if any.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def is_timing(key: str) -> bool:
    """Wall-clock measurements: they differ between any two runs."""
    return key.endswith("seconds")


def differences(old: Any, new: Any, path: str = "") -> tuple[int, list[str]]:
    """(number of values compared, the differences) between two JSON values."""
    if isinstance(old, dict) and isinstance(new, dict):
        compared, diffs = 0, []
        for key in sorted(set(old) | set(new)):
            if is_timing(key):
                continue
            if key not in old or key not in new:
                diffs.append(f"{path}/{key}: only in {'new' if key in new else 'old'}")
                continue
            n, d = differences(old[key], new[key], f"{path}/{key}")
            compared, diffs = compared + n, diffs + d
        return compared, diffs
    if isinstance(old, list) and isinstance(new, list):
        if len(old) != len(new):
            return 1, [f"{path}: {len(old)} items vs {len(new)}"]
        compared, diffs = 0, []
        for i, (a, b) in enumerate(zip(old, new, strict=True)):
            n, d = differences(a, b, f"{path}[{i}]")
            compared, diffs = compared + n, diffs + d
        return compared, diffs
    if type(old) is not type(new) or old != new:
        return 1, [f"{path}: {old!r} vs {new!r}"]
    return 1, []


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    args = parser.parse_args()
    old = json.loads(args.old.read_text(encoding="utf-8"))
    new = json.loads(args.new.read_text(encoding="utf-8"))
    compared, diffs = differences(old, new)
    for line in diffs:
        print(line)
    print(
        f"{compared} values compared (timings ignored): "
        f"{'identical' if not diffs else f'{len(diffs)} differ'}"
    )
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
