"""``bench/tasks.py`` loaded as the module ``bench_tasks``: its tasks, budgets, seeds,
environments and targets, for the follow-up scripts of this folder."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[3]


def _load() -> Any:
    spec = importlib.util.spec_from_file_location("bench_tasks", ROOT / "bench" / "tasks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_tasks"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


B: Any = _load()
