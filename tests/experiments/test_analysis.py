"""Pure analysis functions and the experiment config, on hand-made records."""

from __future__ import annotations

import json
import math
import zlib

import numpy as np
import pytest

from qorl.experiments.analysis import (
    across_runs,
    criterion_grid,
    cumulative_at,
    episode_curve,
    format_criterion_grid,
    format_table,
    heldout_criterion,
    moving_average,
    summarize,
    training_criterion,
)
from qorl.experiments.config import (
    PAPER_METHODS,
    ExperimentConfig,
    paper_method,
    run_seed_sequence,
    select_methods,
)
from qorl.experiments.runner import EpisodeRow, EvaluationRow, RunResult


def test_moving_average_hand_computed() -> None:
    out = moving_average([1.0, 2.0, 3.0, 4.0], 2)
    assert math.isnan(out[0])
    np.testing.assert_allclose(out[1:], [1.5, 2.5, 3.5])
    np.testing.assert_allclose(moving_average([4.0, 8.0], 1), [4.0, 8.0])
    assert np.isnan(moving_average([1.0], 3)).all()
    with pytest.raises(ValueError, match="window"):
        moving_average([1.0], 0)


def test_training_criterion_stays_within() -> None:
    inter = [10, 20, 30, 40, 50, 60]
    actions = [100, 80, 10, 50, 10, 10]
    # trailing means (K=2): nan, 90, 45, 30, 30, 10
    assert training_criterion(inter, actions, threshold=30.0, window=2) == 40
    assert training_criterion(inter, actions, threshold=29.0, window=2) == 60
    assert training_criterion(inter, actions, threshold=90.0, window=2) == 20
    # dropping back above the threshold at the end: not reached
    assert training_criterion([1, 2, 3, 4], [10, 10, 10, 100], threshold=30.0, window=2) is None
    # fewer episodes than the window
    assert training_criterion([5], [1], threshold=30.0, window=2) is None
    # K=1, always within: the first episode's end
    assert training_criterion([7, 9, 11], [1, 1, 1], threshold=5.0, window=1) == 7
    with pytest.raises(ValueError):
        training_criterion([1, 2], [1], threshold=1.0, window=1)


def test_heldout_criterion_first_evaluation() -> None:
    inter = [1000, 2000, 3000]
    mean = [300.0, 100.0, 50.0]
    success = [0.5, 0.8, 0.95]
    assert heldout_criterion(inter, mean, success, threshold=120.0, min_success=0.9) == 3000
    assert heldout_criterion(inter, mean, success, threshold=120.0, min_success=0.8) == 2000
    assert heldout_criterion(inter, mean, success, threshold=40.0, min_success=0.8) is None


def test_episode_curve_binning() -> None:
    inter = [3, 5, 12, 30]
    actions = [3, 2, 7, 18]
    curve = episode_curve(inter, actions, [0, 5, 10, 20, 40])
    # (0,5]: episodes ending at 3 and 5 -> 2.5; (5,10]: none ends -> the episode in
    # progress (ends at 12) -> 7; (10,20]: 7; (20,40]: 18
    np.testing.assert_allclose(curve, [2.5, 7.0, 7.0, 18.0])
    tail = episode_curve(inter, actions, [0, 40, 50])
    assert tail[0] == pytest.approx(np.mean(actions)) and math.isnan(tail[1])
    with pytest.raises(ValueError, match="edges"):
        episode_curve(inter, actions, [0, 0])


def test_cumulative_at_interpolates_from_zero() -> None:
    out = cumulative_at([10, 20], [100, 300], [5, 10, 15, 25])
    np.testing.assert_allclose(out, [50, 100, 200, 300])


def test_across_runs_mean_and_sem() -> None:
    mean, sem = across_runs([[1.0, 3.0], [3.0, np.nan]])
    np.testing.assert_allclose(mean, [2.0, 3.0])
    # column 0: sample std sqrt(2), sem sqrt(2)/sqrt(2) = 1; column 1: one run -> 0
    np.testing.assert_allclose(sem, [1.0, 0.0])


def _run(
    method: str, index: int, actions: list[int], evals: list[tuple[int, float, float]]
) -> RunResult:
    episodes = []
    total = 0
    for k, a in enumerate(actions):
        total += a
        episodes.append(EpisodeRow(k, total, a, 1.0, True, False, total * 10, total * 0.001))
    evaluations = tuple(EvaluationRow(i, i * 10, m, s, 0.01) for i, m, s in evals)
    return RunResult(
        method, index, "f", total, total * 10, total * 0.001, 0.02, tuple(episodes), evaluations
    )


def test_summarize_hand_made_runs() -> None:
    config = ExperimentConfig(
        methods=(paper_method("q"), paper_method("ps")),
        runs=2,
        interactions=100,
        tau=0.1,
        criterion_window=2,
        criterion_factor=2.0,
        heldout_factor=2.0,
    )
    reference = {"mean_actions": 10.0, "success_rate": 1.0}
    # threshold 20. q run 0: episodes 40, 30, 10, 10 -> cumulative 40, 70, 80, 90;
    # trailing means nan, 35, 20, 10 -> criterion at episode 2, i.e. 80 interactions.
    q0 = _run("q", 0, [40, 30, 10, 10], [(50, 30.0, 1.0), (90, 15.0, 0.9)])
    # q run 1: 50, 50 -> means nan, 50: never.
    q1 = _run("q", 1, [50, 50], [(100, 500.0, 0.0)])
    ps0 = _run("ps", 0, [5, 5], [(10, 10.0, 1.0)])
    ps1 = _run("ps", 1, [10, 20, 10], [(40, 12.0, 0.95)])
    summary = summarize(config, [q0, q1, ps1, ps0], reference)
    assert set(summary["methods"]) == {"q", "ps"}
    q = summary["methods"]["q"]
    assert q["interactions_to_criterion"]["per_run"] == [80, None]
    assert q["interactions_to_criterion"]["mean"] == 80.0
    assert q["interactions_to_criterion"]["reached"] == 1
    assert q["interactions_to_criterion"]["mean_censored"] == 90.0  # (80 + 100) / 2
    assert q["heldout_interactions_to_criterion"]["per_run"] == [90, None]
    assert q["total_value_updates"]["per_run"] == [900, 1000]
    assert q["final_actions_to_target"]["per_run"] == [15.0, 500.0]
    assert q["final_actions_to_target"]["mean"] == 257.5
    assert q["wall_seconds"]["mean"] == pytest.approx(0.095)
    ps = summary["methods"]["ps"]
    # sorted by run index; ps0: means nan, 5 -> 10; ps1: nan, 15, 15 -> 30
    assert ps["run_indices"] == [0, 1]
    assert ps["interactions_to_criterion"]["per_run"] == [10, 30]
    assert ps["heldout_interactions_to_criterion"]["per_run"] == [10, 40]
    json.dumps(summary)  # JSON-ready
    table = format_table(summary)
    assert "| q |" in table and "| ps |" in table and "1/2" in table

    grid = criterion_grid(config, [q0, q1, ps0, ps1], reference, windows=(1, 2), factors=(2.0,))
    assert [(r["window"], r["factor"]) for r in grid] == [(1, 2.0), (2, 2.0)]
    # K=1, threshold 20: q0 episodes 40,30,10,10 -> from episode 2 (80); q1 never
    assert grid[0]["methods"]["q"] == {"reached": 1, "runs": 2, "mean_censored": 90.0}
    assert grid[1]["methods"]["ps"] == {"reached": 2, "runs": 2, "mean_censored": 20.0}
    assert "| 2 | 2 |" in format_criterion_grid(grid)


def test_run_seed_sequence_depends_only_on_its_key() -> None:
    a = run_seed_sequence(7, "ps+de", 3).generate_state(4)
    b = np.random.SeedSequence(7, spawn_key=(zlib.crc32(b"ps+de"), 3)).generate_state(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run_seed_sequence(7, "ps", 3).generate_state(4))
    assert not np.array_equal(a, run_seed_sequence(7, "ps+de", 4).generate_state(4))
    with pytest.raises(ValueError, match="run_index"):
        run_seed_sequence(0, "q", -1)


def test_config_round_trip_and_fingerprint() -> None:
    config = ExperimentConfig(runs=3, interactions=500, tau=0.07, master_seed=4)
    again = ExperimentConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config
    assert [m.name for m in config.methods] == ["q", "dyna", "ps", "ps+de", "ps+de+tr"]
    # fingerprint: independent of runs and of the other methods, sensitive to tau
    fp = config.run_fingerprint("ps")
    assert config.replace(runs=9).run_fingerprint("ps") == fp
    assert config.replace(methods=(paper_method("ps"),)).run_fingerprint("ps") == fp
    assert config.replace(tau=0.08).run_fingerprint("ps") != fp
    assert config.replace(criterion_factor=3.0).run_fingerprint("ps") == fp


def test_config_validation_names_the_field() -> None:
    with pytest.raises(ValueError, match="runs"):
        ExperimentConfig(runs=0, tau=0.1)
    with pytest.raises(ValueError, match="interactions"):
        ExperimentConfig(interactions=-5, tau=0.1)
    with pytest.raises(ValueError, match="tau"):
        ExperimentConfig(tau=0.0)
    with pytest.raises(ValueError, match="unknown method"):
        select_methods(["q", "sarsa"])
    assert PAPER_METHODS[0].kwargs == {
        "alpha": 0.3,
        "alpha_schedule": "constant",
        "exploration": "boltzmann",
        "q_init": 0.0,
    }
    assert paper_method("ps+de+tr").transformed_reward
    assert paper_method("dyna").planning_budget == 2000
