"""The behaviour-policy evaluation, the paper's explicit parameters, variants, memory, ceiling."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import qorl.experiments.runner as runner
from qorl.evaluation import TablePolicy, evaluate
from qorl.experiments.analysis import heldout_criterion, summarize
from qorl.experiments.config import (
    PAPER_METHODS,
    ExperimentConfig,
    MethodSpec,
    run_seed_sequence,
    select_methods,
)
from qorl.experiments.runner import make_run_agent, run_one
from qorl.experiments.variants import OPTIMISTIC, suite_config, target_rows, variant

SMALL = ExperimentConfig(
    methods=select_methods(["ps+de"]),
    runs=1,
    interactions=1500,
    eval_every=500,
    eval_layouts=6,
    master_seed=3,
)


def test_behaviour_evaluation_is_the_agents_frozen_stochastic_policy(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    snapshots: list[tuple[Any, Any]] = []
    real = runner.evaluate_agent

    def spy(config: Any, agent: Any, env: Any) -> Any:
        snapshots.append((agent.greedy_policy(), agent.action_probabilities()))
        return real(config, agent, env)

    monkeypatch.setattr(runner, "evaluate_agent", spy)
    result = run_one(SMALL, "ps+de", 0)
    assert [v.interactions for v in result.evaluations] == [500, 1000, 1500]
    from qorl.envs.cupfinder import CupFinderEnv

    for row, (greedy, probs) in zip(result.evaluations, snapshots, strict=True):
        seeds = SMALL.eval_seeds()
        g = evaluate(TablePolicy(greedy, 6), CupFinderEnv(), seed=seeds, max_steps=500)
        b = evaluate(TablePolicy(probs), CupFinderEnv(), seed=seeds, max_steps=500)
        assert (row.mean_actions, row.success_rate) == (g.mean_length, g.success_rate)
        assert (row.behaviour_mean_actions, row.behaviour_success_rate) == (
            b.mean_length,
            b.success_rate,
        )


def test_behaviour_evaluation_changes_nothing_else(monkeypatch: pytest.MonkeyPatch) -> None:
    with_it = run_one(SMALL, "ps+de", 0)

    def greedy_only(config: Any, agent: Any, env: Any) -> Any:
        greedy = evaluate(agent, env, seed=config.eval_seeds(), max_steps=config.eval_max_steps)
        return greedy, greedy

    monkeypatch.setattr(runner, "evaluate_agent", greedy_only)
    without = run_one(SMALL, "ps+de", 0)
    a, b = with_it.deterministic_view(), without.deterministic_view()
    assert a["episodes"] == b["episodes"] and a["total_value_updates"] == b["total_value_updates"]
    for x, y in zip(a["evaluations"], b["evaluations"], strict=True):
        assert (x["mean_actions"], x["success_rate"]) == (y["mean_actions"], y["success_rate"])
    assert any(
        x["behaviour_mean_actions"] != y["behaviour_mean_actions"]
        for x, y in zip(a["evaluations"], b["evaluations"], strict=True)
    )


def test_lasting_criterion_hand_computed() -> None:
    inter = [1000, 2000, 3000, 4000]
    # passes at 1000, fails at 2000, passes from 3000 on -> 3000 (first passing: 1000)
    assert (
        heldout_criterion(inter, [50, 200, 60, 70], [1, 1, 0.95, 0.9], 100, 0.9, lasting=True)
        == 3000
    )
    assert (
        heldout_criterion(inter, [50, 60, 60, 70], [1, 1, 1, 0.5], 100, 0.9, lasting=True) is None
    )
    assert heldout_criterion(inter, [50, 60, 60, 70], [1, 1, 1, 1], 100, 0.9, lasting=True) == 1000
    assert heldout_criterion([], [], [], 100, 0.9, lasting=True) is None


def test_summary_holds_behaviour_fields() -> None:
    result = run_one(SMALL, "ps+de", 0)
    summary = summarize(SMALL, [result], {"mean_actions": 80.0, "success_rate": 1.0})
    m = summary["methods"]["ps+de"]
    final = result.evaluations[-1]
    assert m["behaviour_final_actions_to_target"]["per_run"] == [final.behaviour_mean_actions]
    assert m["behaviour_final_success_rate"]["per_run"] == [final.behaviour_success_rate]
    for key in (
        "behaviour_heldout_interactions_to_criterion",
        "behaviour_heldout_interactions_to_lasting_criterion",
    ):
        assert set(m[key]) == {"mean", "per_run", "reached", "mean_censored"}


def test_paper_methods_spell_out_every_parameter() -> None:
    config = ExperimentConfig()
    assert (config.tau, config.gamma) == (0.02, 0.95)
    for spec in PAPER_METHODS:
        agent: Any = make_run_agent(config, spec, 189, 6, seed=0)
        kwargs = spec.kwargs
        assert kwargs["q_init"] == 0.0 and not np.asarray(agent.q).any()
        assert agent.gamma == 0.95 and agent.explorer.tau == 0.02
        if spec.name == "q":
            assert kwargs == {
                "alpha": 0.3,
                "alpha_schedule": "constant",
                "exploration": "boltzmann",
                "q_init": 0.0,
            }
            assert (agent.alpha, agent.alpha_schedule, agent.exploration_name) == (
                0.3,
                "constant",
                "boltzmann",
            )
        else:
            assert kwargs["theta"] == 1e-4 and agent.planner.theta == 1e-4
        if spec.name.startswith("ps+de"):
            assert (kwargs["epsilon"], kwargs["nu"]) == (0.02, 0.1)
            assert (agent.explorer.epsilon, agent.explorer.nu) == (0.02, 0.1)


def test_variants_are_new_names_with_their_paper_methods_seeds() -> None:
    v = variant("ps+de", "q1", "(Q0=1)", q_init=1.0)
    assert v.name == "ps+de@q1" and v.agent_name == "ps+de" and v.seed_name == "ps+de"
    assert v.kwargs["q_init"] == 1.0 and v.kwargs["theta"] == 1e-4
    assert MethodSpec.from_dict(v.to_dict()) == v
    assert "agent" not in PAPER_METHODS[2].to_dict()  # paper specs serialise as before
    hot = variant("q", "tau=0.1", "(tau 0.1)", tau=0.1)
    config = ExperimentConfig(methods=(hot,))
    assert config.method_tau("q@tau=0.1") == 0.1
    assert make_run_agent(config, hot, 189, 6, 0).explorer.tau == 0.1  # type: ignore[attr-defined]
    names = {m.name for m in OPTIMISTIC}
    assert names.isdisjoint(m.name for m in PAPER_METHODS)
    a = run_seed_sequence(0, v.seed_name, 2).generate_state(2)
    assert np.array_equal(a, run_seed_sequence(0, "ps+de", 2).generate_state(2))
    with pytest.raises(ValueError, match="tau"):
        MethodSpec("x", "x", 0, tau=0.0)


def test_memory_suite_trains_on_216_states(tmp_path: Path) -> None:
    config = suite_config("memory", runs=1, interactions=300).replace(
        methods=select_methods(["ps+de+tr"]), eval_every=0, eval_layouts=3
    )
    result = run_one(config, "ps+de+tr", 0)
    assert result.episodes or result.evaluations
    agent: Any = make_run_agent(config, config.methods[0], 216, 6, seed=0)
    assert agent.q.shape == (216, 6) and agent.shaping.table.shape == (216,)
    rows = target_rows(config, [result], summarize(config, [result], {"mean_actions": 80.0}))
    assert rows[0]["method"] == "ps+de+tr" and rows[0]["runs"] == 1
