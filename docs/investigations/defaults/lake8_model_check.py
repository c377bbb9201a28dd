"""Is PS+DE's miss on FrozenLake 8x8 a planning or a data problem?

For each of ``bench/tasks.py``'s five seeds: PS+DE with ``make_agent`` defaults is
trained exactly as the bench trains it (100k interactions in ten chunks); a callback
counts every transition; the maximum-likelihood model of those counts is solved by
value iteration to 1e-12 (never-tried pairs at 1, above any value); the exact return
of that model's greedy policy on the true model is printed beside the agent's own; and,
for PS and PS+DE, the states often visited by the optimal policy (expected visits per
episode > 0.05) where the agent's greedy action differs from the optimal one, with the
samples of both actions there::

    .venv/bin/python docs/investigations/defaults/lake8_model_check.py
"""

from __future__ import annotations

from typing import Any

import numpy as np
from _bench import B

import qorl
from qorl.evaluation import discounted_optimal_policy, exact_return, model_arrays
from qorl.training import Callback, Transition, train


class Counts(Callback):
    def __init__(self, n_states: int, n_actions: int) -> None:
        self.next = np.zeros((n_states, n_actions, n_states))
        self.terminal = np.zeros((n_states, n_actions))
        self.reward = np.zeros((n_states, n_actions))

    def on_step(self, agent: qorl.Agent, t: Transition) -> None:
        if t.terminated:
            self.terminal[t.state, t.action] += 1
        else:
            self.next[t.state, t.action, t.next_state] += 1
        self.reward[t.state, t.action] += t.reward


def solve(c: Counts, gamma: float) -> np.ndarray:
    n = c.next.sum(axis=2) + c.terminal
    p = c.next / np.maximum(n, 1)[..., None]
    r = c.reward / np.maximum(n, 1)
    q = np.zeros_like(r)
    for _ in range(100_000):
        new = r + gamma * p @ q.max(axis=1)
        new[n == 0] = 1.0
        if np.abs(new - q).max() < 1e-12:
            return new
        q = new
    return q


def occupancy(env: Any, policy: np.ndarray, horizon: int) -> np.ndarray:
    """Expected visits per episode of each state under ``policy`` (true model)."""
    _, cont, _, mu = model_arrays(env)
    step = cont[np.arange(mu.shape[0]), policy]
    d, visits = mu.copy(), np.zeros_like(mu)
    for _ in range(horizon):
        visits += d
        d = d @ step
    return visits


def main() -> None:
    task = {t.name: t for t in B.TASKS}["lake8"]
    runs = [("ps+de", seed) for seed in range(5)] + [("ps", 0), ("ps", 3)]
    for method, seed in runs:
        env, eval_env = B.make_env(task), B.make_env(task)
        agent = qorl.make_agent(method, env=env, seed=seed)
        counts = Counts(env.observation_space.n, env.action_space.n)
        done = 0
        for chunk in range(10):
            size = task.interactions * (chunk + 1) // 10 - done
            train(agent, env, interactions=size, seed=seed, callbacks=[counts])
            done += size
        q = solve(counts, agent.gamma)
        horizon = eval_env.spec.max_episode_steps
        own = exact_return(eval_env, np.eye(4)[agent.greedy_policy()], horizon=horizon)
        model = exact_return(eval_env, np.eye(4)[q.argmax(axis=1)], horizon=horizon)
        visited = (counts.next.sum(axis=2) + counts.terminal).sum(axis=1) > 0
        differ = int((agent.greedy_policy() != q.argmax(axis=1))[visited].sum())
        optimal = discounted_optimal_policy(eval_env, agent.gamma)
        visits = occupancy(eval_env, optimal, horizon)
        n = counts.next.sum(axis=2) + counts.terminal
        greedy = agent.greedy_policy()
        wrong = [
            f"state {s} ({visits[s]:.1f} visits/episode; samples: greedy {n[s, greedy[s]]:.0f},"
            f" optimal {n[s, optimal[s]]:.0f})"
            for s in np.flatnonzero((greedy != optimal) & (visits > 0.05))
        ]
        busiest = np.argsort(-visits)[:10]
        print(
            f"{method} seed {seed}: agent {own:.4f}, its model's optimum {model:.4f}, "
            f"states where they differ {differ}; fewest samples of the optimal action in "
            f"the 10 busiest states {min(n[s, optimal[s]] for s in busiest):.0f}; greedy "
            f"not optimal in: {', '.join(wrong) or 'none'}"
        )


if __name__ == "__main__":
    main()
