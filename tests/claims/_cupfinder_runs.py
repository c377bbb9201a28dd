"""Training runs of the paper's five methods on CupFinder, for the claims tests.

The agents are built from :data:`qorl.experiments.config.PAPER_METHODS` (which spells
out alpha, theta, epsilon, nu and q_init) with gamma 0.95 and tau 0.02 passed
explicitly, so that later changes of the library defaults of :func:`qorl.make_agent` do
not change what these runs measure. Run ``i`` of method ``m`` under master seed ``k`` is seeded
like ``qorl reproduce`` (:func:`qorl.experiments.config.run_seed_sequence`): the agent
from the first child, the training environment from the second.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import qorl  # registers qorl/CupFinder-v0
from qorl.envs.cupfinder import potential_table
from qorl.experiments.config import MethodSpec, paper_method, run_seed_sequence
from qorl.training import train

#: The paper's five methods (Fig. 2), in its order.
METHODS: tuple[str, ...] = ("q", "dyna", "ps", "ps+de", "ps+de+tr")

#: The paper's experiment: gamma = 0.95 (SPEC 4) and one Boltzmann tau for all methods
#: (0.02, chosen for CupFinder by the sweep in docs/experiments.md, "Choosing tau").
#: Everything else (alpha, theta, epsilon, nu, q_init, the planning budgets) is spelled
#: out in PAPER_METHODS; test_cupfinder_claims.py checks that those are the paper's.
PAPER_GAMMA = 0.95
PAPER_TAU = 0.02


def paper_agent(spec: MethodSpec, seed: Any) -> qorl.Agent:
    """The agent of ``spec`` on CupFinder (189 states, 6 actions), every value explicit."""
    return qorl.make_agent(
        spec.name,
        189,
        6,
        seed=seed,
        gamma=PAPER_GAMMA,
        tau=PAPER_TAU,
        potential=potential_table() if spec.transformed_reward else None,
        **spec.kwargs,
    )


@dataclass(frozen=True)
class Run:
    """What one training run produced."""

    method: str
    index: int
    interactions: int
    episode_ends: np.ndarray
    """Cumulative interactions at the end of each finished episode."""
    episode_actions: np.ndarray
    """Actions of each finished episode (a truncated one counts its 500)."""
    value_updates: int
    """Cumulative value updates after the last interaction."""

    @property
    def episodes_total(self) -> int:
        """Training episodes finished in the whole run."""
        return int(self.episode_ends.size)


def train_run(method: str, index: int, interactions: int, master_seed: int = 0) -> Run:
    """Train run ``index`` of the paper's ``method`` for ``interactions`` real steps."""
    spec = paper_method(method)
    agent_seed, env_seed = run_seed_sequence(master_seed, method, index).spawn(2)
    env = gym.make("qorl/CupFinder-v0", perception="geometry")
    try:
        agent = paper_agent(spec, agent_seed)
        records = train(
            agent,
            env,
            interactions=interactions,
            max_updates_per_step=spec.planning_budget,
            seed=int(env_seed.generate_state(1)[0]),
        )
    finally:
        env.close()
    return Run(
        method,
        index,
        interactions,
        np.array([r.interactions for r in records], dtype=np.int64),
        np.array([r.actions for r in records], dtype=np.int64),
        int(agent.updates),
    )


# ------------------------------------------------------------ the comparisons
#: The runs of each method, as (number of runs, interactions per run). Each comparison
#: below is made at the smallest budget at which it was robust; PS+DE+TR and PS+DE,
#: whose difference is the smallest of all, get the most runs; PS+DE's first 80 runs
#: are long enough for its comparisons at 15,000 interactions, the other 80 serve the
#: comparison with PS+DE+TR at 5,000 (tests/claims/test_cupfinder_claims.py).
RUNS: dict[str, tuple[tuple[int, int], ...]] = {
    "q": ((40, 40_000),),
    "dyna": ((40, 40_000),),
    "ps": ((40, 40_000),),
    "ps+de": ((80, 15_000), (80, 5_000)),
    "ps+de+tr": ((160, 5_000),),
}


def group_jobs(group: int) -> list[tuple[str, int, int]]:
    """``(method, run index, interactions)`` of group ``group``: the run indices of
    method m are ``group * n_m .. (group + 1) * n_m - 1`` with n_m its number of runs
    in :data:`RUNS`, so disjoint groups hold disjoint runs. Group 0 is the test's."""
    jobs = []
    for method in METHODS:
        index = group * sum(count for count, _ in RUNS[method])
        for count, interactions in RUNS[method]:
            jobs.extend((method, i, interactions) for i in range(index, index + count))
            index += count
    return jobs


#: A comparison passes when the advantage of the better method exceeds this many
#: standard errors of the difference of the means.
MIN_STANDARD_ERRORS = 2.0


@dataclass(frozen=True)
class Comparison:
    """``better`` beats ``worse`` on ``measure`` over runs cut at ``budget`` interactions.

    ``measure`` is ``"episodes"`` (training episodes finished within the budget: more
    episodes in the same interactions = fewer actions to reach the cup) or
    ``"updates"`` (cumulative value updates after the budget).
    """

    claim: str
    better: str
    worse: str
    budget: int
    measure: str = "episodes"

    @property
    def label(self) -> str:
        return f"{self.better} > {self.worse} ({self.measure} at {self.budget})"

    def runs_of(self, method: str) -> int:
        """How many runs of ``method`` (of one group) this comparison uses."""
        return sum(n for n, length in RUNS[method] if length >= self.budget)


COMPARISONS: tuple[Comparison, ...] = (
    Comparison("q-needs-most", "dyna", "q", 40_000),
    Comparison("q-needs-most", "ps", "q", 40_000),
    Comparison("q-needs-most", "ps+de", "q", 15_000),
    Comparison("q-needs-most", "ps+de+tr", "q", 5_000),
    Comparison("de-fewer-than-ps", "ps+de", "ps", 15_000),
    Comparison("tr-fewest", "ps+de+tr", "q", 5_000),
    Comparison("tr-fewest", "ps+de+tr", "dyna", 5_000),
    Comparison("tr-fewest", "ps+de+tr", "ps", 5_000),
    Comparison("tr-fewest", "ps+de+tr", "ps+de", 5_000),
    Comparison("dyna-more-updates", "dyna", "ps", 40_000, "updates"),
)


def values(runs: list[Run], budget: int, measure: str) -> np.ndarray:
    """Per-run ``measure`` of those ``runs`` that lasted at least ``budget``, cut there."""
    if measure == "episodes":
        return np.array(
            [np.count_nonzero(r.episode_ends <= budget) for r in runs if r.interactions >= budget],
            dtype=np.float64,
        )
    if measure == "updates":  # known only at the end of a run
        return np.array(
            [r.value_updates for r in runs if r.interactions == budget], dtype=np.float64
        )
    raise ValueError(f"unknown measure {measure!r}")


@dataclass(frozen=True)
class Outcome:
    """The measured advantage of a comparison."""

    comparison: Comparison
    better_mean: float
    worse_mean: float
    standard_error: float
    """Standard error of the difference of the means (Welch)."""

    @property
    def advantage(self) -> float:
        return self.better_mean - self.worse_mean

    @property
    def t(self) -> float:
        return self.advantage / self.standard_error if self.standard_error > 0 else np.inf

    @property
    def holds(self) -> bool:
        return self.advantage > MIN_STANDARD_ERRORS * self.standard_error

    def __str__(self) -> str:
        return (
            f"{self.comparison.label}: {self.better_mean:.1f} vs {self.worse_mean:.1f}, "
            f"advantage {self.advantage:.1f} = {self.t:.1f} standard errors "
            f"(needed: > {MIN_STANDARD_ERRORS})"
        )


def compare(comparison: Comparison, runs: dict[str, list[Run]]) -> Outcome:
    """Measure ``comparison`` on ``runs`` (method -> its runs)."""
    a = values(runs[comparison.better], comparison.budget, comparison.measure)
    b = values(runs[comparison.worse], comparison.budget, comparison.measure)
    if a.size < 2 or b.size < 2:
        raise ValueError(f"{comparison.label}: too few runs of that length ({a.size}, {b.size})")
    se = float(np.sqrt(a.var(ddof=1) / a.size + b.var(ddof=1) / b.size))
    return Outcome(comparison, float(a.mean()), float(b.mean()), se)


def train_all(group: int, workers: int) -> dict[str, list[Run]]:
    """The runs of :func:`group_jobs` ``(group)`` on ``workers`` processes, by method."""
    jobs = sorted(group_jobs(group), key=lambda job: -job[2])  # longest first
    if workers <= 1:
        done = [train_run(*job) for job in jobs]
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=context) as pool:
            done = list(pool.map(_train_job, jobs, chunksize=1))
    return {m: sorted((r for r in done if r.method == m), key=lambda r: r.index) for m in METHODS}


def _train_job(job: tuple[str, int, int]) -> Run:
    return train_run(*job)
