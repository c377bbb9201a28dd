"""Beyond the paper: named variants of the five methods, and the experiments that measure them.

The paper's five methods (:data:`~qorl.experiments.config.PAPER_METHODS`) stay exactly
as the paper defines them. Every change measured here is a *new, named* method spec
(``<paper method>@<change>``) that runs beside them with the seeds of its paper method
(common random numbers, :attr:`MethodSpec.seed_name`), on the same runner, analysis
and figures as ``qorl reproduce``.

Suites (``qorl variants SUITE --out DIR``):

* ``memory``: the five methods (unchanged) on CupFinder with the opt-in observation
  memory (``memory=MEMORY_STEPS``), plus the optimistic variants there;
* ``candidates``: the variants on the paper's task (no memory), for the comparison
  with PPO's final training level (``PPO_TARGET`` actions);
* ``own-tau``: each paper method at its own temperature (:data:`OWN_TAU`, chosen by a
  sweep with a rule fixed in advance, docs/experiments.md);
* ``combined``: own tau and optimism together, with memory (:data:`COMBINED`).

Besides the usual files, each suite writes ``target.md``: per method the mean of the
last 50 training episodes, the interactions after which that mean stays <=
``PPO_TARGET``, and the final greedy/behaviour held-out numbers.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from qorl.experiments.config import (
    PAPER_METHODS,
    PAPER_TAU,
    ExperimentConfig,
    MethodSpec,
    paper_method,
)

#: The memory horizon of the ``memory`` suite: remember the last sighting's side for
#: this many actions (six 20-degree turns sweep 120 degrees, two fields of view).
#: Fixed before any measurement; not tuned.
MEMORY_STEPS: int = 6

#: PPO's final level on the paper's task (mean actions of the last training episodes,
#: Stable-Baselines3 PPO, one-hot observations), the target of the ``candidates``.
PPO_TARGET: float = 85.0
#: ... to be reached within this many interactions.
TARGET_INTERACTIONS: int = 10_000


def variant(base: str, tag: str, label: str, **changes: Any) -> MethodSpec:
    """The paper method ``base`` with agent keyword changes (or ``tau``) as a new spec
    called ``base@tag``."""
    spec = paper_method(base)
    tau = changes.pop("tau", None)
    changed = spec.with_overrides(**changes) if changes else spec
    return dataclasses.replace(
        changed, name=f"{base}@{tag}", label=f"{spec.label} {label}", agent=base, tau=tau
    )


#: Optimism at the return bound: every Q starts at 1, the largest return in this task
#: (+1 for the cup, never more), so untried actions look as good as reaching the cup.
OPTIMISTIC: tuple[MethodSpec, ...] = (
    variant("dyna", "q1", "(Q0=1)", q_init=1.0),
    variant("ps", "q1", "(Q0=1)", q_init=1.0),
    variant("ps+de", "q1", "(Q0=1)", q_init=1.0),
)

#: Each method's own temperature, from the per-method tau sweep with the rule fixed
#: before it (docs/experiments.md, "Per-method temperature"): the most training
#: episodes in 20,000 interactions, 5 runs of master seed 1, tau in {0.005, 0.01,
#: 0.02, 0.05, 0.1}.
OWN_TAU: dict[str, float] = {"q": 0.02, "dyna": 0.02, "ps": 0.01, "ps+de": 0.005, "ps+de+tr": 0.01}


#: The promising changes together, on the task with memory: each method's own tau, and
#: optimism at the return bound for the PS variants without the transformed reward.
COMBINED: tuple[MethodSpec, ...] = (
    variant("ps+de+tr", "tau=0.01", "(tau 0.01)", tau=0.01),
    variant("ps", "q1,tau=0.01", "(Q0=1, tau 0.01)", q_init=1.0, tau=0.01),
    variant("ps+de", "q1,tau=0.005", "(Q0=1, tau 0.005)", q_init=1.0, tau=0.005),
)


def own_tau_methods() -> tuple[MethodSpec, ...]:
    """The paper methods whose own temperature (:data:`OWN_TAU`) is not the shared
    :data:`PAPER_TAU` (the others' runs would be those of the main reproduction)."""
    return tuple(
        variant(
            m.name, f"tau={OWN_TAU[m.name]:g}", f"(tau {OWN_TAU[m.name]:g})", tau=OWN_TAU[m.name]
        )
        for m in PAPER_METHODS
        if OWN_TAU[m.name] != PAPER_TAU
    )


#: The suites :func:`suite_config` knows.
SUITES: tuple[str, ...] = ("memory", "candidates", "own-tau", "combined")


def suite_config(name: str, *, runs: int, interactions: int, seed: int = 0) -> ExperimentConfig:
    """The experiment of suite ``name`` (one of :data:`SUITES`)."""
    base = ExperimentConfig(runs=runs, interactions=interactions, master_seed=seed)
    if name == "memory":
        env = tuple(sorted({**base.env_options, "memory": MEMORY_STEPS}.items()))
        return base.replace(methods=PAPER_METHODS + OPTIMISTIC, env_kwargs=env)
    if name == "candidates":
        return base.replace(methods=OPTIMISTIC)
    if name == "combined":
        env = tuple(sorted({**base.env_options, "memory": MEMORY_STEPS}.items()))
        return base.replace(methods=COMBINED, env_kwargs=env)
    if name == "own-tau":
        return base.replace(methods=own_tau_methods())
    raise ValueError(f"unknown suite {name!r} (known: {', '.join(SUITES)})")


def target_rows(
    config: ExperimentConfig, results: Sequence[Any], summary: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """Per method: final training level (mean of the last K episodes), interactions to
    the PPO target (trailing K-episode mean stays <= PPO_TARGET), and the held-out
    greedy / behaviour numbers of the final policy."""
    from qorl.experiments.analysis import training_criterion

    rows = []
    for spec in config.methods:
        runs = sorted((r for r in results if r.method == spec.name), key=lambda r: r.run_index)
        reach = [
            training_criterion(
                [e.interactions for e in r.episodes],
                [e.actions for e in r.episodes],
                PPO_TARGET,
                config.criterion_window,
            )
            for r in runs
        ]
        within = [v is not None and v <= TARGET_INTERACTIONS for v in reach]
        m = summary["methods"][spec.name]
        rows.append(
            {
                "method": spec.name,
                "final_training_actions": m["final_training_actions"]["mean"],
                "reached_target": sum(v is not None for v in reach),
                "reached_within": sum(within),
                "runs": len(runs),
                "target_interactions": [v for v in reach],
                "mean_target_interactions": (
                    float(np.mean([v for v in reach if v is not None]))
                    if any(v is not None for v in reach)
                    else None
                ),
                "greedy_actions": m["final_actions_to_target"]["mean"],
                "greedy_success": m["final_success_rate"]["mean"],
                "behaviour_actions": m["behaviour_final_actions_to_target"]["mean"],
                "behaviour_success": m["behaviour_final_success_rate"]["mean"],
            }
        )
    return rows


def format_target(rows: Sequence[Mapping[str, Any]]) -> str:
    """:func:`target_rows` as a Markdown table."""

    def fmt(v: Any, digits: int = 1) -> str:
        return "-" if v is None else f"{v:,.{digits}f}"

    lines = [
        f"| method | last-50 training mean | stays <= {PPO_TARGET:g} (runs) | "
        f"within {TARGET_INTERACTIONS:,} | mean interactions to it | greedy actions / success "
        "| behaviour actions / success |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['method']} | {fmt(r['final_training_actions'])} | "
            f"{r['reached_target']}/{r['runs']} | {r['reached_within']}/{r['runs']} | "
            f"{fmt(r['mean_target_interactions'], 0)} | "
            f"{fmt(r['greedy_actions'])} / {fmt(r['greedy_success'], 2)} | "
            f"{fmt(r['behaviour_actions'])} / {fmt(r['behaviour_success'], 2)} |"
        )
    return "\n".join(lines)
