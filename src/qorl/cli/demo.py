"""`qorl demo`: a small agent learning a Gymnasium toy task, printing its progress.

Example::

    qorl demo                                   # PS+DE on CliffWalking-v1, 3000 steps
    qorl demo --env FrozenLake-v1 --method q --interactions 5000 --seed 3
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import gymnasium as gym

from qorl.agents.registry import METHODS, canonical_method, make_agent
from qorl.cli import CliError
from qorl.training import EpisodeRecord, evaluate_greedy, train

#: The toy tasks the demo offers (gymnasium id -> make() keyword arguments).
DEMO_ENVS: dict[str, dict[str, Any]] = {
    "CliffWalking-v1": {"max_episode_steps": 500},
    "FrozenLake-v1": {"is_slippery": False},
    "Taxi-v4": {},
}


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``demo`` sub-command to ``sub``."""
    p = sub.add_parser(
        "demo",
        help="watch a small agent learn a Gymnasium toy task",
        description="Train a qorl agent on a Gymnasium toy task and print its progress.",
    )
    p.add_argument(
        "--env",
        default="CliffWalking-v1",
        choices=sorted(DEMO_ENVS),
        help="the task (default: CliffWalking-v1)",
    )
    p.add_argument(
        "--method", default="ps+de", help=f"one of {', '.join(METHODS[:4])} (default: ps+de)"
    )
    p.add_argument(
        "--interactions", default="3000", help="real interactions to train (default: 3000)"
    )
    p.add_argument("--seed", default="0", help="seed of the agent and the env (default: 0)")
    p.add_argument(
        "--budget", default="2000", help="max value updates per interaction (default: 2000)"
    )
    p.set_defaults(func=run)


def _int_arg(text: str, option: str, minimum: int) -> int:
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise CliError(f"{option} must be an integer >= {minimum}, got {text!r}") from None
    if value < minimum:
        raise CliError(f"{option} must be an integer >= {minimum}, got {value}")
    return value


def run(args: argparse.Namespace) -> int:
    """Train, printing one line per tenth of the run, then evaluate the greedy policy."""
    interactions = _int_arg(args.interactions, "--interactions", 1)
    seed = _int_arg(args.seed, "--seed", 0)
    budget = _int_arg(args.budget, "--budget", 0)
    method = canonical_method(args.method)
    if method == "ps+de+tr":
        raise CliError("--method ps+de+tr needs a task potential; the toy tasks have none")
    env = gym.make(args.env, **DEMO_ENVS[args.env])
    n_states, n_actions = int(env.observation_space.n), int(env.action_space.n)  # type: ignore[attr-defined]
    agent = make_agent(method, n_states, n_actions, seed=seed)
    print(
        f"qorl demo: {method} on {args.env} ({n_states} states, {n_actions} actions), "
        f"{interactions} interactions, <= {budget} value updates each, seed {seed}"
    )
    window: list[EpisodeRecord] = []
    every = max(1, interactions // 10)
    start = time.perf_counter()

    def on_step(t: int) -> None:
        if t % every == 0 or t == interactions:
            done = [r for r in window if r.terminated]
            mean_len = sum(r.actions for r in window) / len(window) if window else float("nan")
            mean_ret = sum(r.total_reward for r in window) / len(window) if window else float("nan")
            print(
                f"  {t:>7d} interactions  episodes {len(window):>4d} (terminated {len(done):>4d})  "
                f"mean actions {mean_len:7.1f}  mean return {mean_ret:8.2f}  "
                f"value updates {agent.updates:>9d}  {time.perf_counter() - start:6.2f} s"
            )
            window.clear()

    train(
        agent,
        env,
        interactions=interactions,
        max_updates_per_step=budget,
        seed=seed,
        on_episode=window.append,
        on_step=on_step,
    )
    result = evaluate_greedy(agent, env, [seed], max_actions=500)[0]
    print(
        f"greedy policy: {result.actions} actions, return {result.total_reward:.2f}, "
        f"{'reached the end' if result.terminated else 'did not terminate'}"
    )
    env.close()
    return 0
