"""bench/tasks.py --quick: the acceptance benchmark's harness runs, resumes and tabulates."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(out: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, str(ROOT / "bench" / "tasks.py"), "--quick", "--out", str(out)]
    cmd += ["--tasks", "cliff,lake4,cartpole", "--methods", "q,ps+de", "--no-progress"]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)


def test_quick_run_writes_results_and_resumes(tmp_path: Path) -> None:
    first = _run(tmp_path)
    assert first.returncode == 0, first.stderr
    runs = sorted(
        str(p.relative_to(tmp_path / "runs")) for p in (tmp_path / "runs").rglob("*.json")
    )
    assert len(runs) == 3 * 2 * 2 and "cliff/ps+de/seed_1.json" in runs
    record = json.loads((tmp_path / "runs" / "lake4" / "q" / "seed_0.json").read_text())
    assert [p["interactions"] for p in record["curve"]] == [100, 200]
    assert record["final"]["exact_return"] is not None and record["final"]["eval_episodes"] == 5
    cart = json.loads((tmp_path / "runs" / "cartpole" / "q" / "seed_0.json").read_text())
    assert cart["final"]["exact_return"] is None  # no model behind CartPole
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["tasks"]["cliff"]["optimum"]["optimal"] == -13.0
    assert summary["tasks"]["cliff"]["optimum"]["threshold"] == -13.65
    table = (tmp_path / "table.md").read_text()
    assert "| task | q | ps+de |" in table and "| CliffWalking-v1 (5k, 500-step limit) |" in table
    assert "12 runs (0 resumed from disk)" in first.stdout
    second = _run(tmp_path)  # everything is on disk: nothing runs again
    assert second.returncode == 0, second.stderr
    assert "12 runs (12 resumed from disk)" in second.stdout
    assert json.loads((tmp_path / "summary.json").read_text())["tasks"] == summary["tasks"]
