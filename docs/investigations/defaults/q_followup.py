"""Q-learning follow-up: exploration, step size and optimism on CliffWalking, FrozenLake 4x4, Taxi.

The 0.2.0 defaults left Q-learning at 0 of 5 seeds on FrozenLake 4x4 (Boltzmann
tau = 0.005 S, constant alpha = 0.3, Q = 0). This script measures variants built as a
subclass of the library's ``QLearningAgent`` (the library's own update replaced, the
exploration and reward scale kept), on ``bench/tasks.py``'s tasks, budgets, seeds and
targets (exact return within 5% of the best stationary policy's)::

    .venv/bin/python docs/investigations/defaults/q_followup.py [--seeds 10] [--out FILE]

Variants (``VARIANTS``): the exploration (``boltzmann`` or ``directed``), the step of
the n-th update of a pair (``const`` alpha; ``trick`` alpha / (1 - (1 - alpha)^n),
Sutton & Barto's unbiased constant step; ``p0.6`` n^-0.6; ``H`` (H + 1) / (H + n)
with H = 1 / (1 - gamma), Jin et al. 2018), and ``opt``: never-updated pairs held at
the model-based agents' optimistic value max(R_hi, r_mean / (1 - gamma)), re-applied at
every change. One JSON line per run (final exact return, the curve) goes to ``--out``.
The chosen variant, ``directed`` + ``trick`` + ``opt``, is what ``QLearningAgent``
does by default since qorl 0.3.0 (same final returns on seeds 0-4 of FrozenLake 4x4
and CliffWalking, checked).
"""

from __future__ import annotations

import argparse
import gzip
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from _bench import B

import qorl
from qorl._validation import check_experience
from qorl.agents.q_learning import QLearningAgent
from qorl.training import train

VARIANTS: list[dict[str, Any]] = [
    {"exploration": "boltzmann", "step": "const"},  # qorl 0.2.0
    {"exploration": "directed", "step": "const"},
    {"exploration": "directed", "step": "p0.6"},
    {"exploration": "directed", "step": "p0.8"},
    {"exploration": "directed", "step": "p0.6", "opt": True},
    {"exploration": "directed", "step": "H"},
    {"exploration": "directed", "step": "trick"},
    {"exploration": "boltzmann", "step": "trick", "opt": True},
    {"exploration": "directed", "step": "trick", "opt": True},  # chosen
]


class Variant(QLearningAgent):
    """Q-learning with the variant's step and optimism (the paper's alpha = 0.3)."""

    def __init__(self, n_states: int, n_actions: int, *, step: str, opt: bool, **kw: Any):
        super().__init__(n_states, n_actions, alpha_schedule="constant", q_init=0.0, **kw)
        self.step, self.opt = step, opt
        self.n = np.zeros((n_states, n_actions))

    def observe(self, state: int, action: int, reward: float, next_state: int, terminated: bool):
        s, a, r, s2, term = check_experience(
            self.n_states, self.n_actions, state, action, reward, next_state, terminated
        )
        if self.reward_scale.see(r):
            self._rescale()
        if self.opt:
            self._q[self.n == 0] = self.reward_scale.optimistic_value(self.gamma)
        self.n[s, a] += 1
        n = self.n[s, a]
        if self.step == "const":
            alpha = self.alpha
        elif self.step == "trick":
            alpha = self.alpha / (1.0 - (1.0 - self.alpha) ** n)
        elif self.step == "H":
            h = 1.0 / (1.0 - self.gamma)
            alpha = (h + 1.0) / (h + n)
        else:
            alpha = n ** -float(self.step[1:])
        target = r if term else r + self.gamma * float(self._q[s2].max())
        self._q[s, a] += alpha * (target - self._q[s, a])
        self._updates += 1


def run(job: tuple[str, int, dict[str, Any]]) -> dict[str, Any]:
    name, seed, variant = job
    task = {t.name: t for t in B.TASKS}[name]
    env, eval_env = B.make_env(task), B.make_env(task)
    gamma = qorl.make_agent("q", env=env).gamma
    agent = Variant(
        env.observation_space.n,
        env.action_space.n,
        gamma=gamma,
        seed=seed,
        exploration=variant["exploration"],
        step=variant["step"],
        opt=bool(variant.get("opt", False)),
    )
    curve, done = [], 0
    for chunk in range(10):
        size = task.interactions * (chunk + 1) // 10 - done
        train(agent, env, interactions=size, seed=seed)
        done += size
        curve.append(qorl.evaluate(agent, eval_env, episodes=1, seed=0).exact_return)
    return {"task": name, "seed": seed, "variant": variant, "exact": curve[-1], "curve": curve}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--tasks", default="lake4,cliff,taxi")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--out", default=str(Path(__file__).parent / "results" / "q_followup.jsonl.gz")
    )
    args = parser.parse_args()
    names = args.tasks.split(",")
    settings = B.Settings(interactions={t.name: t.interactions for t in B.TASKS})
    by_name = {t.name: t for t in B.TASKS}
    optima = Path(__file__).parent / "results"
    threshold = {n: B.optimum(by_name[n], settings, optima)["threshold"] for n in names}
    jobs = [(n, s, v) for v in VARIANTS for n in names for s in range(args.seeds)]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    results: dict[tuple[str, str], list[float]] = {}
    with ProcessPoolExecutor(args.workers) as pool, gzip.open(out, "wt") as fh:
        for record in pool.map(run, jobs):
            record["ok"] = record["exact"] >= threshold[record["task"]] - 1e-9
            fh.write(json.dumps(record) + "\n")
            key = (json.dumps(record["variant"]), record["task"])
            results.setdefault(key, []).append(record["exact"])
    for (variant, name), finals in results.items():
        ok = sum(f >= threshold[name] - 1e-9 for f in finals)
        print(f"{variant:60s} {name:6s} {ok}/{len(finals)}  {[round(f, 3) for f in finals]}")


if __name__ == "__main__":
    main()
