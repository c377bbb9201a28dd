"""Learning with aliased observations: qorl's learners beside the best memoryless policy.

Usage::

    .venv/bin/python bench/pomdp.py [--out bench/results/pomdp] [--tasks 4x3,cheese]
        [--methods q,dyna,ps,ps+de,...] [--seeds 20] [--interactions 5000,20000]

Tasks: Parr & Russell's 4x3 grid (``qorl/FourByThree-v0``) and McCallum's cheese maze
(``qorl/CheeseMaze-v0``), ``qorl.envs.pomdp``: the agent sees only the aliased
observation. Both know their model, so every number here is exact, not sampled:
``J(pi)``, the expected discounted return (gamma 0.95) from the start distribution of
a memoryless policy ``pi(a | o)`` (:meth:`TabularPOMDPEnv.policy_value`).

The yardsticks, computed from the model:

* **best deterministic memoryless policy**: every action table over the acting
  observations, exhaustively (4^4 = 256 for the 4x3 grid, 4^6 = 4,096 for the maze);
* **best stochastic memoryless policy**: exact gradient ascent on softmax logits
  (:meth:`TabularPOMDPEnv.policy_gradient`, Adam, 1,500 steps) from each of the 10
  best deterministic tables softened and from 10 random starts; the best ``J`` found
  (a lower bound on the true optimum, which is what a learner is compared with).

Every learner (``qorl.make_agent(method, env=env, gamma=0.95)``, otherwise its library
defaults) trains with ``qorl.training.train`` (2,000 value updates per interaction at
most) for each budget of ``--interactions``, 20 seeds (agent seed s, env reset seed
1000 + s); at each budget the exact ``J`` of its behaviour policy
(``action_probabilities()``) and of its greedy policy is recorded. The table gives the
mean over seeds with a 95% t-interval, and the behaviour policy's mean as a fraction
of the best stochastic memoryless ``J``. Results: ``OUT/summary.json``, ``OUT/table.md``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import qorl.envs  # noqa: F401  (registers the envs)
from qorl.agents.registry import make_agent
from qorl.envs.pomdp import TabularPOMDPEnv
from qorl.training import train

TASKS: dict[str, str] = {"4x3": "qorl/FourByThree-v0", "cheese": "qorl/CheeseMaze-v0"}
GAMMA = 0.95
#: Two-sided 95% t quantile for 19 degrees of freedom (20 seeds).
T95 = {20: 2.093, 10: 2.262, 5: 2.776, 3: 4.303, 2: 12.706}


def model(task: str) -> TabularPOMDPEnv:
    env = gym.make(TASKS[task]).unwrapped
    assert isinstance(env, TabularPOMDPEnv)
    return env


def _table(env: TabularPOMDPEnv, actions: dict[int, int]) -> np.ndarray:
    pi = np.full((env.n_observations, env.n_actions), 1.0 / env.n_actions)
    for o, a in actions.items():
        pi[o] = 0.0
        pi[o, a] = 1.0
    return pi


def best_deterministic(env: TabularPOMDPEnv) -> list[tuple[float, np.ndarray]]:
    """Every deterministic memoryless table with its J, best first."""
    acting = [int(o) for o in env.acting_observations()]
    found = []
    for choice in itertools.product(range(env.n_actions), repeat=len(acting)):
        pi = _table(env, dict(zip(acting, choice, strict=True)))
        found.append((env.policy_value(pi), pi))
    found.sort(key=lambda item: -item[0])
    return found


def _softmax(theta: np.ndarray) -> np.ndarray:
    z = np.exp(theta - theta.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


def ascend(
    env: TabularPOMDPEnv, theta: np.ndarray, steps: int = 3000, lr: float = 0.05
) -> tuple[float, np.ndarray]:
    """Exact softmax policy-gradient ascent with Adam; the best (J, pi) seen."""
    m = np.zeros_like(theta)
    v = np.zeros_like(theta)
    best = (-np.inf, _softmax(theta))
    for t in range(1, steps + 1):
        pi = _softmax(theta)
        value, grad = env.policy_gradient(pi)
        if value > best[0]:
            best = (value, pi)
        m = 0.9 * m + 0.1 * grad
        v = 0.999 * v + 0.001 * grad**2
        theta = theta + lr * (m / (1 - 0.9**t)) / (np.sqrt(v / (1 - 0.999**t)) + 1e-12)
    return best


def best_stochastic(
    env: TabularPOMDPEnv, deterministic: list[tuple[float, np.ndarray]], seed: int = 0
) -> tuple[float, np.ndarray]:
    rng = np.random.default_rng(seed)
    starts = [np.log(0.7 * pi + 0.3 / env.n_actions) for _, pi in deterministic[:10]]
    starts += [rng.normal(0.0, 1.0, (env.n_observations, env.n_actions)) for _ in range(10)]
    return max((ascend(env, theta) for theta in starts), key=lambda item: item[0])


def interval(values: list[float]) -> tuple[float, float]:
    arr = np.asarray(values, dtype=float)
    half = T95.get(len(arr), 1.96) * arr.std(ddof=1) / np.sqrt(len(arr)) if len(arr) > 1 else 0.0
    return float(arr.mean()), float(half)


def run_learner(task: str, method: str, seed: int, budgets: list[int]) -> dict[str, Any]:
    env = gym.make(TASKS[task])
    truth = model(task)
    agent = make_agent(method, env=env, gamma=GAMMA, seed=seed)
    done = 0
    out: dict[str, Any] = {"behaviour": [], "greedy": [], "cpu_seconds": 0.0}
    start = time.process_time()
    for budget in budgets:
        train(agent, env, interactions=budget - done, seed=1000 + seed)
        done = budget
        pi = agent.action_probabilities()
        greedy = np.eye(env.action_space.n)[agent.greedy_policy()]
        out["behaviour"].append(truth.policy_value(pi))
        out["greedy"].append(truth.policy_value(greedy))
    out["cpu_seconds"] = time.process_time() - start
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench/results/pomdp")
    parser.add_argument("--tasks", default=",".join(TASKS))
    parser.add_argument("--methods", default="q,dyna,ps,ps+de")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--interactions", default="5000,20000")
    args = parser.parse_args(argv)
    budgets = sorted(int(b) for b in args.interactions.split(","))
    methods = [m for m in args.methods.split(",") if m]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"budgets": budgets, "seeds": args.seeds, "gamma": GAMMA, "tasks": {}}
    lines = []
    for task in args.tasks.split(","):
        env = model(task)
        det = best_deterministic(env)
        stoch_j, stoch_pi = best_stochastic(env, det)
        uniform = env.policy_value(np.full((env.n_observations, env.n_actions), 1 / env.n_actions))
        entry: dict[str, Any] = {
            "best_deterministic": det[0][0],
            "best_stochastic": stoch_j,
            "best_stochastic_policy": np.round(stoch_pi, 4).tolist(),
            "uniform": uniform,
            "methods": {},
        }
        print(
            f"{task}: best deterministic {det[0][0]:.4f}, best stochastic {stoch_j:.4f}, "
            f"uniform {uniform:.4f}",
            flush=True,
        )
        lines += [
            f"### {task} (best memoryless: stochastic J = {stoch_j:.4f}, "
            f"deterministic {det[0][0]:.4f}; uniform {uniform:.4f})",
            "",
            "| method | interactions | behaviour J (95% CI) | of best | greedy J (95% CI) "
            "| CPU s/run |",
            "|---|---|---|---|---|---|",
        ]
        for method in methods:
            runs = [run_learner(task, method, s, budgets) for s in range(args.seeds)]
            rows = []
            for i, budget in enumerate(budgets):
                b_mean, b_half = interval([r["behaviour"][i] for r in runs])
                g_mean, g_half = interval([r["greedy"][i] for r in runs])
                cpu = float(np.mean([r["cpu_seconds"] for r in runs]))
                rows.append(
                    {
                        "interactions": budget,
                        "behaviour": [b_mean, b_half],
                        "greedy": [g_mean, g_half],
                    }
                )
                lines.append(
                    f"| {method} | {budget:,} | {b_mean:.4f} +- {b_half:.4f} | "
                    f"{b_mean / stoch_j:.1%} | {g_mean:.4f} +- {g_half:.4f} | {cpu:.1f} |"
                )
                print(lines[-1], flush=True)
            entry["methods"][method] = {"rows": rows, "per_seed": runs}
        lines.append("")
        summary["tasks"][task] = entry
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "table.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
