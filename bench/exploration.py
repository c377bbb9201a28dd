"""Exploration that finds what is far: qorl against R-MAX, MBIE-EB and the optimum.

Usage::

    .venv/bin/python bench/exploration.py [--out bench/results/exploration]
        [--tasks riverswim,sixarms,chain50,deepsea] [--methods ps+de,rmax,...]
        [--seeds 20] [--deep-sea-sizes 10,12,...] [--quick]

Tasks
-----
=========  =========================================  ==============================
task       env                                        measure
=========  =========================================  ==============================
riverswim  ``qorl/RiverSwim-v0`` (Strehl & Littman)   cumulative reward, 5000 steps
sixarms    ``qorl/SixArms-v0`` (Strehl & Littman)     cumulative reward, 5000 steps
chain50    ``qorl/ResetChain-v0``, 50 states          far end reached within 5000 steps
deepsea    bsuite ``deep_sea`` (N x N, one state per  solved within 10,000 episodes
           cell), sizes 10..30 step 2 by default      (bsuite's criterion)
=========  =========================================  ==============================

The first three are continuing tasks run as the paper runs them: one trajectory of 5000
steps, never reset. The reset chain's forward actions are drawn from ``layout_seed =
seed``, a different chain for every run. ``deep_sea`` is bsuite's own environment
(``bsuite.environments.deep_sea.DeepSea``, its sweep's ``mapping_seed=42``,
deterministic, move cost 0.01; ``pip install -e '.[exploration-bench]'``); its
observation, one-hot on the N x N grid, is one state per cell (``row * N + column``).
bsuite's sweep has sizes 10..50 step 2 and 10,000 episodes each; "solved" is bsuite's criterion
(``bsuite/experiments/deep_sea/analysis.py``: some episode e <= 10,000 at which fewer
than 90% of the episodes so far were "bad", i.e. left the optimal path; checked here
after every episode, bsuite checks at its logging points) and a run stops there.
``--deep-sea-mapping per-seed`` draws a different sea per run (mapping_seed 1000 +
seed) instead of bsuite's one.

Methods (one loop for all: act, env step, observe, ``plan(max_updates=2000)``, the
order and budget of ``qorl.training.train``)
-----------------------------------------------------------------------------------
* ``q``, ``dyna``, ``ps``, ``ps+de``, ``rmax``, ``mbie-eb``: ``qorl.make_agent(m,
  env=env, seed=seed)`` at the library's defaults (the discount from the env's
  5000-step limit; for ``rmax`` and ``mbie-eb``, capped at a 100-step horizon).
* ``ref-rmax``: R-MAX (Brafman & Tennenholtz, JMLR 2002), written here as a reference: a
  pair seen fewer than m times is worth V_max = R_max / (1 - gamma); a known pair's
  model is its first m samples; the greedy policy of that optimistic model, re-planned
  (value iteration to 1e-6 V_max) each time a pair becomes known. m = 16, gamma = 0.95,
  R_max the task's largest reward (given to the agent, as in the papers).
* ``ref-mbie-eb``: MBIE-EB (Strehl & Littman, JCSS 2008, Sec. 5): Q(s, a) = r^(s, a) +
  beta / sqrt(n(s, a)) + gamma sum_s' T^(s' | s, a) max Q(s'), untried pairs at V_max,
  every count kept (m = infinity), re-planned after every step (value iteration warm
  started from the last Q, to 1e-6 V_max). beta = 0.4 R_max, gamma = 0.95.
* ``eps-q``: epsilon-greedy Q-learning, epsilon = 0.1, alpha = 0.1, Q_0 = 0,
  gamma = 0.95 (the undirected baseline of Tse, Chandrasekar & Machado 2025).
* ``optimum``: the optimal gain of the true model times the steps (``qorl.envs
  .exploration.optimal_gain``; relative value iteration); on deep_sea, 100% solved.

The reference parameters are those of the literature's experiments, not tuned here:
gamma = 0.95 is Strehl & Littman's; m = 16 and the coefficient 0.4 of beta are those of
a public third-party reproduction (MBIE-EB 3.08M, R-MAX 3.01M on RiverSwim, 10 trials),
which attributes them to the paper's Section 6; they were not checked against the
paper's own text. beta is in reward units per step: the bonus is added to r^ inside
every backup, so it is worth about beta / (sqrt(n) (1 - gamma)) in value; Q is capped
at V_max.

Output: ``OUT/results.json`` (every run: method, task, seed, score, wall and CPU
seconds) and ``OUT/table.md``: per task and method the mean with a 95% interval
(Student t over the seeds) or, for the rates, k/n with a 95% Wilson interval, and the
mean wall and CPU seconds per run. ``--quick`` is a smoke test (2 seeds, 300 steps,
deep_sea size 6 with 100 episodes): its numbers mean nothing.

This is a benchmark, not a test: it asserts nothing. Learning results do not depend on
the machine's load; wall times do.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import asdict, dataclass  # noqa: E402
from datetime import UTC, datetime  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any, Protocol  # noqa: E402

import gymnasium as gym  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402

import qorl  # noqa: E402
from _stats import rate_with_interval, t_interval, wilson_interval  # noqa: E402, F401
from qorl.envs.exploration import optimal_gain  # noqa: E402

QORL_METHODS: tuple[str, ...] = ("q", "dyna", "ps", "ps+de", "rmax", "mbie-eb")
REFERENCE_METHODS: tuple[str, ...] = ("ref-rmax", "ref-mbie-eb", "eps-q")
METHODS: tuple[str, ...] = (*QORL_METHODS, *REFERENCE_METHODS)

#: The reference agents' parameters (see the module docstring).
REFERENCE_GAMMA = 0.95
RMAX_M = 16
MBIE_BETA_PER_RMAX = 0.4
EPS_Q_EPSILON = 0.1
EPS_Q_ALPHA = 0.1
#: bsuite's deep_sea sweep (bsuite/experiments/deep_sea/sweep.py).
DEEP_SEA_EPISODES = 10_000
DEEP_SEA_MAPPING_SEED = 42
DEEP_SEA_BAD_FRACTION = 0.9
DEFAULT_DEEP_SEA_SIZES: tuple[int, ...] = tuple(range(10, 31, 2))
#: The planning budget per interaction (qorl.training.train's default).
PLAN_BUDGET = 2000


# --------------------------------------------------------------------------- learners


class Learner(Protocol):
    """What the loop needs: qorl's agents have it, the reference agents below too."""

    def act(self, state: int) -> int: ...
    def observe(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> None: ...
    def plan(self, max_updates: int | None = None) -> int: ...


@numba.njit(cache=True)
def _value_iteration(
    succ: np.ndarray,
    count: np.ndarray,
    n_succ: np.ndarray,
    n: np.ndarray,
    reward_sum: np.ndarray,
    bonus: np.ndarray,
    known: np.ndarray,
    v_max: float,
    gamma: float,
    q: np.ndarray,
    v: np.ndarray,
    tol: float,
    max_sweeps: int,
) -> int:
    """Gauss-Seidel value iteration on the empirical model plus ``bonus``; pairs with
    ``known`` False are worth ``v_max``. v has one extra entry (the terminal, 0)."""
    n_states, n_actions = n.shape
    for sweep in range(max_sweeps):
        delta = 0.0
        for i in range(n_states):
            s = i if sweep % 2 == 0 else n_states - 1 - i
            best = -np.inf
            for a in range(n_actions):
                if not known[s, a]:
                    value = v_max
                else:
                    total = 0.0
                    for k in range(n_succ[s, a]):
                        total += count[s, a, k] * v[succ[s, a, k]]
                    value = (reward_sum[s, a] + gamma * total) / n[s, a] + bonus[s, a]
                    if value > v_max:
                        value = v_max
                q[s, a] = value
                if value > best:
                    best = value
            change = abs(best - v[s])
            if change > delta:
                delta = change
            v[s] = best
        if delta <= tol:
            return sweep + 1
    return max_sweeps


class _CountModel:
    """Empirical model with successor lists (terminal = state index n_states)."""

    def __init__(self, n_states: int, n_actions: int, slots: int = 4) -> None:
        self.succ = np.zeros((n_states, n_actions, slots), dtype=np.int64)
        self.count = np.zeros((n_states, n_actions, slots))
        self.n_succ = np.zeros((n_states, n_actions), dtype=np.int64)
        self.n = np.zeros((n_states, n_actions))
        self.reward_sum = np.zeros((n_states, n_actions))
        self.n_states = n_states

    def add(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        target = self.n_states if terminated else s2
        row = self.succ[s, a, : self.n_succ[s, a]]
        hit = np.flatnonzero(row == target)
        if hit.size:
            self.count[s, a, hit[0]] += 1.0
        else:
            k = int(self.n_succ[s, a])
            if k == self.succ.shape[2]:
                grow = self.succ.shape[2]
                self.succ = np.concatenate([self.succ, np.zeros_like(self.succ)[..., :grow]], 2)
                self.count = np.concatenate([self.count, np.zeros_like(self.count)[..., :grow]], 2)
            self.succ[s, a, k] = target
            self.count[s, a, k] = 1.0
            self.n_succ[s, a] = k + 1
        self.n[s, a] += 1.0
        self.reward_sum[s, a] += r


class _GreedyOnModel:
    """Shared shell of the two reference agents: greedy on Q, ties at random."""

    def __init__(self, n_states: int, n_actions: int, r_max: float, seed: int) -> None:
        self.model = _CountModel(n_states, n_actions)
        self.v_max = r_max / (1.0 - REFERENCE_GAMMA)
        self.q = np.full((n_states, n_actions), self.v_max)
        self.v = np.zeros(n_states + 1)
        self.v[:n_states] = self.v_max
        self.bonus = np.zeros((n_states, n_actions))
        self.rng = np.random.default_rng(seed)

    def act(self, state: int) -> int:
        row = self.q[state]
        best = np.flatnonzero(row >= row.max() - 1e-9 * self.v_max)
        return int(best[0] if best.size == 1 else self.rng.choice(best))

    def _solve(self, known: np.ndarray) -> None:
        m = self.model
        _value_iteration(
            m.succ, m.count, m.n_succ, np.maximum(m.n, 1.0), m.reward_sum, self.bonus, known,
            self.v_max, REFERENCE_GAMMA, self.q, self.v, 1e-6 * self.v_max, 100_000,
        )  # fmt: skip

    def plan(self, max_updates: int | None = None) -> int:
        return 0


class RMax(_GreedyOnModel):
    """R-MAX with a known-ness threshold m (Brafman & Tennenholtz 2002)."""

    def __init__(self, n_states: int, n_actions: int, r_max: float, seed: int) -> None:
        super().__init__(n_states, n_actions, r_max, seed)
        self.m = RMAX_M

    def observe(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        if self.model.n[s, a] >= self.m:
            return  # a known pair's model is its first m samples
        self.model.add(s, a, r, s2, terminated)
        if self.model.n[s, a] == self.m:
            self._solve(self.model.n >= self.m)


class MBIEEB(_GreedyOnModel):
    """MBIE-EB: the empirical model plus beta / sqrt(n) in every backup."""

    def __init__(self, n_states: int, n_actions: int, r_max: float, seed: int) -> None:
        super().__init__(n_states, n_actions, r_max, seed)
        self.beta = MBIE_BETA_PER_RMAX * r_max

    def observe(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        self.model.add(s, a, r, s2, terminated)
        self.bonus[s, a] = self.beta / math.sqrt(self.model.n[s, a])
        self._solve(self.model.n > 0)


class EpsilonGreedyQ:
    """Q-learning with a constant step and epsilon-greedy exploration."""

    def __init__(self, n_states: int, n_actions: int, r_max: float, seed: int) -> None:
        self.q = np.zeros((n_states, n_actions))
        self.rng = np.random.default_rng(seed)

    def act(self, state: int) -> int:
        if self.rng.random() < EPS_Q_EPSILON:
            return int(self.rng.integers(self.q.shape[1]))
        row = self.q[state]
        best = np.flatnonzero(row == row.max())
        return int(best[0] if best.size == 1 else self.rng.choice(best))

    def observe(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        target = r if terminated else r + REFERENCE_GAMMA * self.q[s2].max()
        self.q[s, a] += EPS_Q_ALPHA * (target - self.q[s, a])

    def plan(self, max_updates: int | None = None) -> int:
        return 0


_REFERENCES: dict[str, Callable[[int, int, float, int], Learner]] = {
    "ref-rmax": RMax,
    "ref-mbie-eb": MBIEEB,
    "eps-q": EpsilonGreedyQ,
}


def make_learner(method: str, env: gym.Env[Any, Any], r_max: float, seed: int) -> Learner:
    """qorl's ``make_agent(method, env=env, seed=seed)`` at its defaults, or a reference."""
    if method in _REFERENCES:
        n_states = int(env.observation_space.n)  # type: ignore[attr-defined]
        n_actions = int(env.action_space.n)  # type: ignore[attr-defined]
        return _REFERENCES[method](n_states, n_actions, r_max, seed)
    return qorl.make_agent(method, env=env, seed=seed)  # type: ignore[return-value]


# --------------------------------------------------------------------------- tasks


class DeepSeaGym(gym.Env[int, int]):
    """bsuite's ``DeepSea`` as a Gymnasium env: observation ``row * N + column``."""

    def __init__(self, size: int, seed: int = 0, mapping_seed: int = DEEP_SEA_MAPPING_SEED) -> None:
        from bsuite.environments.deep_sea import DeepSea

        self.size = size
        self.dm_env = DeepSea(size, mapping_seed=mapping_seed, seed=seed)
        self.observation_space = spaces.Discrete(size * size)
        self.action_space = spaces.Discrete(2)
        self.reward_range = (-0.01 / size, 1.0)

    def _encode(self, observation: np.ndarray) -> int:
        flat = np.flatnonzero(observation.reshape(-1))
        return int(flat[0]) if flat.size else 0  # the null observation after the end

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        return self._encode(self.dm_env.reset().observation), {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        step = self.dm_env.step(int(action))
        return self._encode(step.observation), float(step.reward), step.last(), False, {}

    def bad_episodes(self) -> int:
        return int(self.dm_env.bsuite_info()["total_bad_episodes"])


@dataclass(frozen=True)
class Run:
    """One run's result."""

    task: str
    method: str
    seed: int
    score: float
    """Cumulative reward (riverswim, sixarms), 1/0 far end reached (chain50), 1/0
    solved (deepsea)."""
    steps: int
    episodes: int
    wall_seconds: float
    cpu_seconds: float
    extra: dict[str, Any]


def run_continuing(
    task: str, env: gym.Env[Any, Any], method: str, seed: int, steps: int, r_max: float
) -> Run:
    """One trajectory of ``steps`` interactions, never reset (the paper's protocol)."""
    learner = make_learner(method, env, r_max, seed)
    wall, cpu = time.perf_counter(), time.process_time()
    state, _ = env.reset(seed=seed)
    far = int(env.observation_space.n) - 1  # type: ignore[attr-defined]
    total, first_far = 0.0, -1
    for t in range(steps):
        action = learner.act(state)
        next_state, reward, terminated, _, _ = env.step(action)
        learner.observe(state, int(action), float(reward), int(next_state), bool(terminated))
        learner.plan(max_updates=PLAN_BUDGET)
        total += float(reward)
        if first_far < 0 and next_state == far:
            first_far = t + 1
        state = int(next_state)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    reached = first_far >= 0
    score = float(reached) if task.startswith("chain") else total
    extra = {"cumulative_reward": total, "first_far_step": first_far}
    return Run(task, method, seed, score, steps, 1, wall, cpu, extra)


def run_deep_sea(
    size: int, method: str, seed: int, episodes: int, mapping_seed: int = DEEP_SEA_MAPPING_SEED
) -> Run:
    """Episodes of bsuite's deep_sea until solved (bsuite's criterion) or the budget."""
    env = DeepSeaGym(size, seed=seed, mapping_seed=mapping_seed)
    learner = make_learner(method, env, 1.0, seed)
    wall, cpu = time.perf_counter(), time.process_time()
    solved_at, steps = -1, 0
    episode = 0
    for episode in range(1, episodes + 1):
        state, _ = env.reset(seed=seed if episode == 1 else None)
        terminated = False
        while not terminated:
            action = learner.act(state)
            next_state, reward, terminated, _, _ = env.step(action)
            learner.observe(state, int(action), float(reward), int(next_state), bool(terminated))
            learner.plan(max_updates=PLAN_BUDGET)
            state = int(next_state)
            steps += 1
        if env.bad_episodes() / episode < DEEP_SEA_BAD_FRACTION:
            solved_at = episode
            break
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    extra = {
        "size": size,
        "solved_at_episode": solved_at,
        "bad_episodes": env.bad_episodes(),
        "mapping_seed": mapping_seed,
    }
    solved = float(solved_at > 0)
    return Run(f"deepsea{size}", method, seed, solved, steps, episode, wall, cpu, extra)


CONTINUING: dict[str, Callable[[int], gym.Env[Any, Any]]] = {
    "riverswim": lambda seed: gym.make("qorl/RiverSwim-v0"),
    "sixarms": lambda seed: gym.make("qorl/SixArms-v0"),
    "chain50": lambda seed: gym.make("qorl/ResetChain-v0", layout_seed=seed),
}
TASKS: tuple[str, ...] = (*CONTINUING, "deepsea")


def optimum_of(task: str, steps: int) -> float:
    """The optimal gain of the task's true model times ``steps`` (chain: of layout 0;
    every layout has gain 1)."""
    return optimal_gain(CONTINUING[task](0).unwrapped.mdp) * steps  # type: ignore[attr-defined]


# --------------------------------------------------------------------------- report


def _fmt(x: float) -> str:
    return f"{x / 1e6:.2f}M" if abs(x) >= 1e5 else f"{x:,.0f}"


def table(runs: Sequence[Run], optimum: dict[str, float]) -> str:
    """The markdown table of ``runs`` (pure)."""
    lines = [
        "| task | method | runs | result (mean [95% interval] or k/n [Wilson 95%]) "
        "| wall s/run | CPU s/run |",
        "|---|---|---|---|---|---|",
    ]
    tasks = list(dict.fromkeys(r.task for r in runs))
    for task in tasks:
        rows = [r for r in runs if r.task == task]
        for method in dict.fromkeys(r.method for r in rows):
            mine = [r for r in rows if r.method == method]
            scores = [r.score for r in mine]
            if task.startswith(("chain", "deepsea")):
                result = rate_with_interval(int(sum(scores)), len(scores))
                if task.startswith("deepsea"):
                    solved = [r.extra["solved_at_episode"] for r in mine if r.score]
                    if solved:
                        result += f", median solved at episode {int(np.median(solved))}"
            else:
                mean, lo, hi = t_interval(scores)
                result = f"{_fmt(mean)} [{_fmt(lo)}, {_fmt(hi)}], median {_fmt(np.median(scores))}"
            wall = np.mean([r.wall_seconds for r in mine])
            cpu = np.mean([r.cpu_seconds for r in mine])
            lines.append(f"| {task} | {method} | {len(mine)} | {result} | {wall:.2f} | {cpu:.2f} |")
        if task in optimum:
            lines.append(f"| {task} | optimum (gain x steps) | - | {_fmt(optimum[task])} | - | - |")
        elif task.startswith("deepsea"):
            lines.append(f"| {task} | optimum | - | solved (0.99 per episode) | - | - |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- main


def _csv(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("bench/results/exploration"))
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument(
        "--methods", default=",".join(("ps+de", "rmax", "mbie-eb", *REFERENCE_METHODS))
    )
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--deep-sea-sizes", default=",".join(map(str, DEFAULT_DEEP_SEA_SIZES)))
    parser.add_argument("--deep-sea-episodes", type=int, default=DEEP_SEA_EPISODES)
    parser.add_argument(
        "--deep-sea-mapping",
        choices=("bsuite", "per-seed"),
        default="bsuite",
        help="deep_sea's action mapping: bsuite's mapping_seed=42 for every run (its "
        "transitions are deterministic, so runs differ only by the agent's draws), or "
        "mapping_seed = 1000 + seed (a different sea per run)",
    )
    parser.add_argument("--quick", action="store_true", help="a smoke test")
    args = parser.parse_args(argv)
    tasks, methods = _csv(args.tasks), _csv(args.methods)
    for name, given, known in (("task", tasks, TASKS), ("method", methods, METHODS)):
        bad = sorted(set(given) - set(known))
        if bad:
            print(f"unknown {name}(s) {bad}; known: {', '.join(known)}", file=sys.stderr)
            return 2
    seeds = range(args.first_seed, args.first_seed + (2 if args.quick else args.seeds))
    steps = 300 if args.quick else args.steps
    sizes = [6] if args.quick else [int(s) for s in _csv(args.deep_sea_sizes)]
    episodes = 100 if args.quick else args.deep_sea_episodes
    args.out.mkdir(parents=True, exist_ok=True)
    runs: list[Run] = []
    optimum: dict[str, float] = {}
    r_max = {"riverswim": 10_000.0, "sixarms": 6000.0, "chain50": 1.0}
    for task in tasks:
        if task == "deepsea":
            jobs = [(f"deepsea{n}", m, s, n) for n in sizes for m in methods for s in seeds]
        else:
            optimum[task] = optimum_of(task, steps)
            jobs = [(task, m, s, 0) for m in methods for s in seeds]
        for name, method, seed, size in jobs:
            if task == "deepsea":
                mapping = DEEP_SEA_MAPPING_SEED
                if args.deep_sea_mapping == "per-seed":
                    mapping = 1000 + seed
                run = run_deep_sea(size, method, seed, episodes, mapping)
            else:
                run = run_continuing(task, CONTINUING[task](seed), method, seed, steps, r_max[task])
            runs.append(run)
            print(
                f"{name:10s} {method:8s} seed {seed:2d}: score {run.score:,.1f} "
                f"({run.wall_seconds:.1f} s wall, {run.cpu_seconds:.1f} s CPU)",
                flush=True,
            )
    header = {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()} {platform.processor()} {os.cpu_count()} CPUs",
        "qorl": qorl.__version__,
        "argv": sys.argv[1:] if argv is None else list(argv),
        "quick": args.quick,
    }
    (args.out / "results.json").write_text(
        json.dumps({**header, "optimum": optimum, "runs": [asdict(r) for r in runs]}, indent=1)
    )
    text = table(runs, optimum)
    (args.out / "table.md").write_text(f"{json.dumps(header)}\n\n{text}")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
