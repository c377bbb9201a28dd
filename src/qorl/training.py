"""The simulated training loop: one agent, one Gymnasium env, a budget of interactions.

This is the one loop used by the tests, the CLI, the experiments and the benches.
Per real interaction (the paper's Algorithm 1, simulated):

    a = agent.act(s)
    s', r, terminated, truncated = env.step(a)
    agent.observe(s, a, r, s', terminated)
    agent.plan(max_updates=max_updates_per_step)      # paper: at most 2000

The env is reset once with ``seed`` and afterwards without a seed, so one seed fixes
the whole stream of episodes.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from qorl._validation import check_discrete_env
from qorl.agents.base import Agent


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished training episode."""

    episode: int
    """Index of the episode (0-based)."""
    interactions: int
    """Cumulative number of interactions at the end of the episode."""
    actions: int
    """Actions taken in this episode."""
    total_reward: float
    """Sum of the env's (original, untransformed) rewards in this episode."""
    terminated: bool
    """The episode reached a terminal state."""
    truncated: bool
    """The episode was cut by the env's time limit."""
    value_updates: int
    """Cumulative value updates of the agent at the end of the episode."""
    wall_seconds: float
    """Cumulative wall-clock seconds since ``train`` started."""


def _check_agent(agent: Agent, env: gym.Env[Any, Any]) -> None:
    n_s, n_a = check_discrete_env(env)
    if not isinstance(agent, Agent):
        raise ValueError(f"agent must be a qorl Agent, got {type(agent).__name__}")
    if (agent.n_states, agent.n_actions) != (n_s, n_a):
        raise ValueError(
            f"agent has n_states={agent.n_states}, n_actions={agent.n_actions} but the env "
            f"has {n_s} observations and {n_a} actions"
        )


def train(
    agent: Agent,
    env: gym.Env[Any, Any],
    *,
    interactions: int,
    max_updates_per_step: int | None = 2000,
    seed: int | None = None,
    on_episode: Callable[[EpisodeRecord], None] | None = None,
    on_step: Callable[[int], None] | None = None,
) -> list[EpisodeRecord]:
    """Train ``agent`` on ``env`` for ``interactions`` real steps; return the finished episodes.

    ``max_updates_per_step`` is the planning budget after each step (None: plan until
    the planner stops by itself). ``on_step(n)`` is called after the n-th interaction,
    ``on_episode(record)`` after each finished episode. An episode cut by the
    interaction limit is not recorded.
    """
    _check_agent(agent, env)
    if (
        isinstance(interactions, bool)
        or not isinstance(interactions, (int, np.integer))
        or interactions < 0
    ):
        raise ValueError(f"interactions must be an integer >= 0, got {interactions!r}")
    if max_updates_per_step is not None and (
        isinstance(max_updates_per_step, bool)
        or not isinstance(max_updates_per_step, (int, np.integer))
        or max_updates_per_step < 0
    ):
        raise ValueError(
            f"max_updates_per_step must be None or an integer >= 0, got {max_updates_per_step!r}"
        )
    records: list[EpisodeRecord] = []
    if interactions == 0:
        return records
    start = time.perf_counter()
    state, _ = env.reset(seed=seed)
    episode = 0
    actions = 0
    total_reward = 0.0
    for t in range(1, int(interactions) + 1):
        action = agent.act(int(state))
        next_state, reward, terminated, truncated, _ = env.step(action)
        actions += 1
        total_reward += float(reward)
        agent.observe(int(state), action, float(reward), int(next_state), bool(terminated))
        agent.plan(max_updates=max_updates_per_step)
        if on_step is not None:
            on_step(t)
        if terminated or truncated:
            record = EpisodeRecord(
                episode,
                t,
                actions,
                total_reward,
                bool(terminated),
                bool(truncated),
                agent.updates,
                time.perf_counter() - start,
            )
            records.append(record)
            if on_episode is not None:
                on_episode(record)
            episode += 1
            actions = 0
            total_reward = 0.0
            state, _ = env.reset()
        else:
            state = next_state
    return records


@dataclass(frozen=True)
class GreedyEpisode:
    """One evaluation episode of the greedy policy."""

    seed: int | None
    actions: int
    total_reward: float
    terminated: bool
    truncated: bool


def evaluate_greedy(
    agent: Agent, env: gym.Env[Any, Any], seeds: Sequence[int | None], *, max_actions: int = 1000
) -> list[GreedyEpisode]:
    """Run the greedy policy argmax_a Q(s, a) (no learning, no exploration) once per seed.

    Each episode starts with ``env.reset(seed=seed)`` and ends on termination,
    truncation or after ``max_actions`` actions (then ``truncated`` is True).
    """
    _check_agent(agent, env)
    if (
        isinstance(max_actions, bool)
        or not isinstance(max_actions, (int, np.integer))
        or max_actions < 1
    ):
        raise ValueError(f"max_actions must be a positive integer, got {max_actions!r}")
    results = []
    for seed in seeds:
        state, _ = env.reset(seed=seed)
        total = 0.0
        terminated = truncated = False
        n = 0
        while n < max_actions:
            state, reward, terminated, truncated, _ = env.step(agent.greedy_action(int(state)))
            n += 1
            total += float(reward)
            if terminated or truncated:
                break
        results.append(
            GreedyEpisode(seed, n, total, bool(terminated), bool(truncated or not terminated))
        )
    return results
