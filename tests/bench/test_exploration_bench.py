"""bench/exploration.py: its statistics, its reference agents, and its quick mode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import qorl.envs  # noqa: F401

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))

import exploration as bench  # noqa: E402


def test_wilson_interval_hand_values() -> None:
    # 0/20: upper bound z^2 / (n + z^2) = 3.8415 / 23.8415
    assert bench.wilson_interval(0, 20) == pytest.approx((0.0, 0.16113), abs=1e-4)
    lo, hi = bench.wilson_interval(19, 20)
    assert (lo, hi) == pytest.approx((0.7639, 0.9911), abs=1e-3)
    with pytest.raises(ValueError, match="successes"):
        bench.wilson_interval(3, 2)


def test_t_interval_contains_the_mean_and_shrinks_with_more_data() -> None:
    mean, lo, hi = bench.t_interval([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5 and lo < 2.5 < hi
    # t_{0.975, 3} = 3.182: half-width 3.182 * 1.291 / 2
    assert hi - mean == pytest.approx(3.182 * 1.2910 / 2, rel=0.01)


def test_mbie_eb_reference_walks_a_reset_chain_that_undirected_q_learning_cannot() -> None:
    make = bench.CONTINUING["chain50"]
    mbie = bench.run_continuing("chain50", make(7), "ref-mbie-eb", 7, 5000, 1.0)
    eps = bench.run_continuing("chain50", make(7), "eps-q", 7, 5000, 1.0)
    assert mbie.score == 1.0 and mbie.extra["first_far_step"] > 49
    assert mbie.extra["cumulative_reward"] > 0.9 * (5000 - mbie.extra["first_far_step"])
    assert eps.score == 0.0


def test_optimum_is_gain_times_steps() -> None:
    assert bench.optimum_of("sixarms", 10) == pytest.approx(60_000.0)
    env = gym.make("qorl/RiverSwim-v0")
    assert env.unwrapped.reward_range == (0.0, 10_000.0)


def test_quick_mode_writes_a_table(tmp_path: Path) -> None:
    cmd = [sys.executable, str(ROOT / "bench" / "exploration.py"), "--quick"]
    cmd += ["--out", str(tmp_path)]
    cmd += ["--tasks", "sixarms,chain50", "--methods", "ps,ref-rmax,eps-q"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    runs = json.loads((tmp_path / "results.json").read_text())["runs"]
    assert len(runs) == 2 * 3 * 2 and {r["steps"] for r in runs} == {300}
    table = (tmp_path / "table.md").read_text()
    assert "| sixarms | optimum (gain x steps) | - | 1.80M |" in table
    assert "| chain50 | ref-rmax | 2 |" in table
    bad = subprocess.run([*cmd[:2], "--methods", "nope"], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown method" in bad.stderr
