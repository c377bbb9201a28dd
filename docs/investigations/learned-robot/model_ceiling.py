"""Sanity check of the ceiling: plan on a model learned from 10**6 interactions.

    python docs/investigations/learned-robot/model_ceiling.py [CEILING.npz] [INTERACTIONS]

Collects INTERACTIONS (default 10**6) real CupFinder steps with a behaviour that covers
the task (the stored ceiling policy mixed half and half with uniform actions), builds
the maximum-likelihood model from them (a ``dyna`` agent's model, nothing planned while
collecting), runs value iteration to convergence (gamma 0.95, theta 1e-4), and
evaluates the greedy policy and Boltzmann policies over the planned Q at several tau
on the 50 held-out layouts with ``qorl.evaluate``. A policy planned on a Markov model
of this partially observable task is what PS and Dyna converge to, given unlimited
data: this shows how far that is from the policy found by direct search.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from qorl.agents.registry import make_agent
from qorl.envs.cupfinder import CupFinderEnv
from qorl.evaluation import TablePolicy, evaluate
from qorl.experiments.ceiling import load_ceiling
from qorl.exploration.boltzmann import BoltzmannExploration

SEEDS = [2**32 + k for k in range(50)]


def main() -> int:
    path = sys.argv[1] if len(sys.argv) > 1 else "src/qorl/experiments/data/ceiling_memoryless.npz"
    interactions = int(sys.argv[2]) if len(sys.argv) > 2 else 10**6
    table, _ = load_ceiling(path)
    behaviour = 0.5 * table + 0.5 / 6
    cumulative = np.cumsum(behaviour, axis=1)
    rng = np.random.default_rng(2024)
    env = CupFinderEnv()
    agent = make_agent("dyna", 189, 6, seed=0, gamma=0.95, tau=0.02, theta=1e-4, q_init=0.0)
    start = time.process_time()
    obs, _ = env.reset(seed=5 * 2**32)
    episodes = 0
    steps = 0
    for _ in range(interactions):
        row = cumulative[obs]
        a = min(int(np.searchsorted(row, rng.random() * row[-1], side="right")), 5)
        nxt, reward, terminated, _, _ = env.step(a)
        steps += 1
        agent.observe(obs, a, reward, nxt, terminated)
        if terminated or steps >= 500:
            episodes += 1
            steps = 0
            obs, _ = env.reset()
        else:
            obs = nxt
    updates = agent.plan(max_updates=None)
    print(
        f"{interactions} interactions, {episodes} episodes, {updates} backups to convergence, "
        f"{time.process_time() - start:.0f} s CPU"
    )
    q = np.asarray(agent.q)
    greedy = evaluate(TablePolicy(np.argmax(q, axis=1), 6), env, seed=SEEDS, max_steps=500)
    print(f"greedy on the planned Q: {greedy.mean_length:.1f} actions, {greedy.success_rate:.0%}")
    for tau in (0.005, 0.01, 0.02, 0.05, 0.1, 0.2):
        probs = BoltzmannExploration(tau).probabilities(q)
        result = evaluate(TablePolicy(probs), env, seed=SEEDS, max_steps=500)
        print(
            f"Boltzmann tau {tau:g} on the planned Q: {result.mean_length:.1f} actions, "
            f"{result.success_rate:.0%}"
        )
    ceiling = evaluate(TablePolicy(table), env, seed=SEEDS, max_steps=500)
    print(f"the searched table: {ceiling.mean_length:.1f} actions, {ceiling.success_rate:.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
