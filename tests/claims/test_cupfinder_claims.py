"""Claims of the paper's Fig. 2b/2c on CupFinder, with fixed seeds and reduced budgets.

* Q-learning needs the most interactions;
* PS+DE needs fewer than PS;
* PS+DE+TR needs the fewest;
* Dyna makes more value updates than PS.

What is run
-----------
The runs of ``RUNS`` in ``_cupfinder_runs.py``, seeded as ``qorl reproduce`` seeds them
(master seed 0, run indices from 0), with the paper's parameters from
``qorl.experiments.config.PAPER_METHODS`` and every other value of the paper's experiment
passed explicitly: Q-learning, Dyna and PS 40 runs of 40,000 interactions each; PS+DE
80 runs of 15,000 and 80 of 5,000; PS+DE+TR 160 runs of 5,000; on 2 worker processes.

The measure
-----------
"Needs fewer interactions" is measured as *more training episodes finished within the
same budget* (= fewer actions per episode on average over the run; the measure of the tau
sweep in docs/experiments.md). The training criterion of docs/experiments.md (the
50-episode mean stays within 2x the scripted controller) was measured too, and separated
the methods less well at these budgets: it cannot be met before a run's 50th episode, and
runs that never meet it are censored at the budget (the numbers are in the measurement
below). A comparison holds when the better method's mean exceeds the other's by more than
``MIN_STANDARD_ERRORS`` = 2 standard errors of the difference (Welch), computed from the
test's own runs.

Each comparison is made at the smallest budget at which it was robust: PS+DE+TR's lead
is there from the first episodes (5,000 interactions), but over PS+DE it is the smallest
difference of all (with 40 runs each, t = 4.4-5.3 in three groups; with 80, 3.3-7.3 in
four), hence 160 runs each; PS+DE separates from PS by 15,000. Q-learning, Dyna and PS are within noise of each other up to 20,000
interactions (t of PS over Q: 1.4 with 40 runs, 0.8-2.3 in groups of 20); Q falls behind
only afterwards, when its one-bump lock-in sets in
(docs/investigations/q-learning-lock-in.md), so those two comparisons use 40,000.

The measurement behind the thresholds
-------------------------------------
``tests/claims/measure_spread.py --groups 4 --workers 2`` (2026-12-15, commit fc4e984 plus
these uncommitted test files, simulation code of main 8c3c8fe) trained four disjoint
groups of 40 runs per method (group 0 = this test's runs) and printed, per comparison,
the advantage in standard errors (t) in each group:

MEASUREMENT_TABLE

Breaking each claim on purpose (scratch copies of the source; "Claims guarded by tests"
in docs/experiments.md) made its test fail:

BROKEN_TABLE
"""

from __future__ import annotations

import os

import pytest

from ._cupfinder_runs import COMPARISONS, Run, compare, group_jobs, train_all


@pytest.fixture(scope="module")
def runs() -> dict[str, list[Run]]:
    """The runs of ``RUNS`` (group 0; about 3 CPU-minutes in all)."""
    return train_all(0, workers=min(2, os.cpu_count() or 1))


def check(claim: str, runs: dict[str, list[Run]]) -> None:
    outcomes = [compare(c, runs) for c in COMPARISONS if c.claim == claim]
    assert outcomes
    report = "\n".join(str(o) for o in outcomes)
    assert all(o.holds for o in outcomes), f"claim {claim!r} does not hold:\n{report}"


@pytest.mark.slow
def test_q_learning_needs_the_most_interactions(runs: dict[str, list[Run]]) -> None:
    check("q-needs-most", runs)


@pytest.mark.slow
def test_ps_de_needs_fewer_interactions_than_ps(runs: dict[str, list[Run]]) -> None:
    check("de-fewer-than-ps", runs)


@pytest.mark.slow
def test_ps_de_tr_needs_the_fewest_interactions(runs: dict[str, list[Run]]) -> None:
    check("tr-fewest", runs)


@pytest.mark.slow
def test_dyna_makes_more_value_updates_than_ps(runs: dict[str, list[Run]]) -> None:
    check("dyna-more-updates", runs)


@pytest.mark.slow
def test_q_learning_makes_one_value_update_per_interaction(runs: dict[str, list[Run]]) -> None:
    """Also checks that every method has all its runs, each of its full budget."""
    made = sorted((r.method, r.index, r.interactions) for rs in runs.values() for r in rs)
    assert made == sorted(group_jobs(0))
    assert all(r.episodes_total > 0 for rs in runs.values() for r in rs)
    assert all(r.value_updates == r.interactions for r in runs["q"])
