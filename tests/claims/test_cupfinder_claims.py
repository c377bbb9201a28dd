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

Each comparison is made at the smallest budget at which it was robust. PS+DE+TR's lead
is there from the first episodes (5,000 interactions), but over PS+DE it is the
smallest difference of all, hence 160 runs of each at 5,000 (with 80 runs each, t was
7.3, 5.1, 4.9 and 3.3 in four disjoint groups: too close to 2). PS+DE separates from PS
by 15,000. Q-learning, Dyna and PS are within noise of each other up to 20,000
interactions (exploratory runs of ``train_run``: t of PS over Q 0.8-2.3 in four groups
of 20 runs); Q falls behind only afterwards, when its one-bump lock-in sets in
(docs/investigations/q-learning-lock-in.md), so those comparisons use 40,000.

The measurement behind the thresholds
-------------------------------------
``nice -n 10 .venv/bin/python tests/claims/measure_spread.py --groups 4 --workers 2``
(2026-12-15, commit 1d79209, 826 s wall on the shared 2-core machine) trained four
disjoint groups of runs, each as this test trains them (group 0 = this test's runs), and
printed the advantage of the better method in standard errors (t; the test needs > 2):

====================================  ==========  ========================  =====
comparison                            runs        t in groups 0; 1; 2; 3    min
====================================  ==========  ========================  =====
dyna > q (episodes at 40,000)         40 vs 40    9.2; 8.4; 7.8; 7.7        7.7
ps > q (episodes at 40,000)           40 vs 40    6.0; 6.1; 8.1; 9.4        6.0
ps+de > q (episodes at 15,000)        80 vs 40    7.5; 7.8; 8.0; 11.2       7.5
ps+de+tr > q (episodes at 5,000)      160 vs 40   13.0; 13.1; 14.8; 17.1    13.0
ps+de > ps (episodes at 15,000)       80 vs 40    5.7; 5.7; 5.0; 8.3        5.0
ps+de+tr > dyna (episodes at 5,000)   160 vs 40   7.0; 8.1; 9.9; 10.5       7.0
ps+de+tr > ps (episodes at 5,000)     160 vs 40   8.0; 8.6; 7.2; 14.1       7.2
ps+de+tr > ps+de (episodes at 5,000)  160 vs 160  8.8; 5.8; 9.3; 12.1       5.8
dyna > ps (value updates at 40,000)   40 vs 40    38.0; 46.0; 31.2; 36.1    31.2
====================================  ==========  ========================  =====

Group 0 means: episodes Q 210.8, Dyna 290.8, PS 263.4 (40,000 interactions); PS+DE
119.0 (15,000) and 36.7 (5,000); PS+DE+TR 43.9 (5,000); value updates Dyna 12.7 M,
PS 2.8 M (40,000). Made with the training criterion instead (the script's last
column), the same comparisons gave t down to 0.4 (PS+DE+TR over PS+DE) and 1.1
(PS+DE+TR over PS): too weak for a test at these budgets.

Duration: the fixture trains 440 runs in 220 CPU-seconds (user time of ``CI=true pytest
tests/claims -m slow``, warm numba cache; 300 s wall on the shared machine), so about
2 minutes on 2 idle cores (an estimate from the CPU time, not measured on an idle
machine); the other claims tests take well under a second each.

Broken on purpose
-----------------
2026-12-15, each on a copy of ``src/`` and ``tests/`` with one change (run with
``PYTHONPATH=<copy>/src``, numba caches removed); in each copy every other test of
this module passed:

* Q-learning given a model (``make_agent("q")`` built a PS agent, its spec 2000
  backups per step): ``test_q_learning_needs_the_most_interactions`` failed (PS over
  "Q" 263.4 vs 261.1 episodes, 0.3 standard errors), as did
  ``test_q_learning_makes_one_value_update_per_interaction`` and
  ``test_the_runs_use_the_paper_parameters``;
* PS+DE+TR's potential zero (``potential_table()`` all zeros):
  ``test_ps_de_tr_needs_the_fewest_interactions`` failed (over PS+DE 35.7 vs 35.9
  episodes, -0.2);
* directed exploration's bonus dropped (epsilon forced to 0):
  ``test_ps_de_needs_fewer_interactions_than_ps`` failed (94.4 vs 96.5 episodes, -0.5),
  and so did ``test_q_learning_needs_the_most_interactions`` (PS+DE over Q: 0.6);
* Dyna built with the PS planner: ``test_dyna_makes_more_value_updates_than_ps`` failed
  (2.84 M vs 2.85 M value updates, -0.1).
"""

from __future__ import annotations

import os

import pytest

from qorl.experiments.config import PAPER_METHODS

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


@pytest.mark.slow
def test_the_runs_use_the_paper_parameters() -> None:
    """The specs the runs are built from hold the paper's values (SPEC section 5)."""
    model_based = {"q_init": 0.0, "theta": 1e-4}
    directed = {**model_based, "epsilon": 0.02, "nu": 0.1}
    expected = {
        "q": (
            0,
            {
                "alpha": 0.3,
                "alpha_schedule": "constant",
                "exploration": "boltzmann",
                "q_init": 0.0,
            },
            False,
        ),
        "dyna": (2000, model_based, False),
        "ps": (2000, model_based, False),
        "ps+de": (2000, directed, False),
        "ps+de+tr": (2000, directed, True),
    }
    found = {
        s.name: (s.planning_budget, s.kwargs, s.transformed_reward)
        for s in PAPER_METHODS
        if s.agent_name == s.name and s.tau is None
    }
    assert found == expected
