"""`qorl demo`: watch a small agent learn a Gymnasium task.

Trains a qorl agent on a Gymnasium task with discrete actions (and Discrete or
--bins-discretized observations) in ten chunks, each one train call continuing the same
loop; evaluates the greedy policy on a separate env after each chunk and prints one line
per chunk, then the final evaluation (with the exact expected return on toy-text tasks).

Example::

    qorl demo                                   # PS+DE on CliffWalking-v1, 3000 steps
    qorl demo --env FrozenLake-v1 --env-kwargs '{"is_slippery": true}' --interactions 20000
    qorl demo --env MountainCar-v0 --bins 20 --interactions 50000
    qorl demo --env CartPole-v1                 # the 162 boxes of Michie & Chambers

Observations must be ``Discrete``, or a ``Box`` cut with ``--bins``: a number of equal
bins per dimension (finite bounds only), or a JSON list with one entry per dimension,
each a number of bins or a list of edges (see ``qorl.envs.discretize``).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import gymnasium as gym

from qorl.agents.registry import METHODS, canonical_method, make_agent
from qorl.cli._common import CliError, Subparsers, add_command, int_at_least
from qorl.envs.discretize import CARTPOLE_BOXES, discretize
from qorl.evaluation import evaluate
from qorl.training import EpisodeRecord, check_discrete_env, train

#: Settings used when ``--env-kwargs`` / ``--bins`` are not given:
#: gymnasium id -> (make() keyword arguments, bins).
DEMO_ENVS: dict[str, tuple[dict[str, Any], Any]] = {
    "CliffWalking-v1": ({"max_episode_steps": 500}, None),
    "FrozenLake-v1": ({"is_slippery": False}, None),
    "Taxi-v4": ({}, None),
    "MountainCar-v0": ({}, 20),
    "CartPole-v1": ({}, [list(edges) for edges in CARTPOLE_BOXES]),
}

#: Chunks of training, each followed by an evaluation and a progress line.
CHUNKS = 10


def register(sub: Subparsers) -> None:
    """Add the ``demo`` sub-command to ``sub``."""
    p = add_command(sub, run)
    p.add_argument(
        "--env",
        default="CliffWalking-v1",
        metavar="ID",
        help="a registered Gymnasium id (default: CliffWalking-v1)",
    )
    p.add_argument(
        "--env-kwargs",
        default=None,
        metavar="JSON",
        help="keyword arguments of gymnasium.make as a JSON object, e.g. "
        "'{\"is_slippery\": true}' (default: the demo's settings for its known tasks)",
    )
    p.add_argument(
        "--bins",
        default=None,
        metavar="JSON",
        help="discretize Box observations: a number of equal bins, or a JSON list with one "
        "entry per dimension (bins, or a list of edges)",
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
    p.add_argument(
        "--eval-episodes", default="10", help="episodes of each greedy evaluation (default: 10)"
    )


def _int_arg(text: str, option: str, minimum: int) -> int:
    return int_at_least(text, option, minimum, f"an integer >= {minimum}")


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _json_arg(text: str, option: str) -> Any:
    try:
        return json.loads(text)
    except ValueError as exc:
        raise CliError(f"{option} is not valid JSON ({exc}): {text!r}") from None


def make_env(env_id: str, kwargs: dict[str, Any], bins: Any) -> gym.Env[Any, Any]:
    """``gymnasium.make(env_id, **kwargs)``, discretized with ``bins``; CliError if bad."""
    try:
        env = gym.make(env_id, **kwargs)
    except (gym.error.Error, TypeError, ValueError) as exc:
        raise CliError(_one_line(f"cannot make env {env_id!r}: {exc}")) from None
    try:
        env = discretize(env, bins)
        check_discrete_env(env)
    except ValueError as exc:
        env.close()
        hint = " (--bins)" if "bins" in str(exc) or "edges" in str(exc) else ""
        raise CliError(_one_line(f"{env_id}: {exc}{hint}")) from None
    return env


def run(args: argparse.Namespace) -> int:
    """Train in chunks, printing one line per chunk, then evaluate the greedy policy."""
    interactions = _int_arg(args.interactions, "--interactions", 1)
    seed = _int_arg(args.seed, "--seed", 0)
    budget = _int_arg(args.budget, "--budget", 0)
    eval_episodes = _int_arg(args.eval_episodes, "--eval-episodes", 1)
    method = canonical_method(args.method)
    if method == "ps+de+tr":
        raise CliError("--method ps+de+tr needs a task potential; the demo tasks have none")
    default_kwargs, default_bins = DEMO_ENVS.get(args.env, ({}, None))
    kwargs = (
        default_kwargs if args.env_kwargs is None else _json_arg(args.env_kwargs, "--env-kwargs")
    )
    if not isinstance(kwargs, dict):
        raise CliError(f"--env-kwargs must be a JSON object, got {args.env_kwargs!r}")
    bins = default_bins if args.bins is None else _json_arg(args.bins, "--bins")
    env = make_env(args.env, kwargs, bins)
    eval_env = make_env(args.env, kwargs, bins)
    n_states, n_actions = check_discrete_env(env)
    agent = make_agent(method, env=env, seed=seed)
    print(
        f"qorl demo: {method} on {args.env} ({n_states} states, {n_actions} actions), "
        f"{interactions} interactions, <= {budget} value updates each, seed {seed}"
    )
    start = time.perf_counter()
    done = 0
    greedy = None
    try:
        for chunk in range(CHUNKS):
            size = interactions * (chunk + 1) // CHUNKS - done
            if size == 0:
                continue
            window: list[EpisodeRecord] = train(
                agent, env, interactions=size, max_updates_per_step=budget, seed=seed
            )
            done += size
            greedy = evaluate(agent, eval_env, episodes=eval_episodes, seed=seed)
            ended = sum(r.terminated for r in window)
            mean_ret = sum(r.total_reward for r in window) / len(window) if window else float("nan")
            print(
                f"  {done:>7d} interactions  episodes {len(window):>4d} (terminated {ended:>4d})  "
                f"mean return {mean_ret:8.2f}  greedy return {greedy.mean_return:8.2f}  "
                f"value updates {agent.updates:>9d}  {time.perf_counter() - start:6.2f} s"
            )
        print(greedy)
    finally:
        env.close()
        eval_env.close()
    return 0
