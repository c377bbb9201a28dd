"""One run of one method on one task, measured alike for every method.

A run trains for the method's budget (:func:`_peers.methods.budget`) and, each time
the interaction count reaches a point of the task's grid, evaluates the frozen policy
with :func:`qorl.evaluate` on the task's held-out seeds (the greedy policy; on
CupFinder the behaviour policy, since memoryless greedy policies loop there). It
records per evaluation the returns, the exact return where the env exposes its
model, the value/gradient updates so far, and per run the
training wall and process-CPU seconds (evaluations excluded), and the process's
resident memory before training and at its peak. Each run is meant to run in a
fresh process (``bench/peers.py`` starts one per run), so the peak is the run's own.

Seeding: run ``seed`` of every method on a task uses
``SeedSequence(BENCH_SEED, spawn_key=(crc32(task), seed)).spawn(2)``: the first child
seeds the learner (qorl agent, textbook Q-learning, SB3's ``seed``), the second the
first training reset (qorl and the textbook Q-learning reset once with it, then
unseeded, as ``qorl.training.train``; SB3 seeds its envs from its own ``seed``).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import inspect
import json
import platform
import resource
import sys
import time
import zlib
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from _peers.methods import Method, TextbookQLearning, budget, settings
from _peers.tasks import Task

BENCH_SEED = 20061010

#: Bump when the run procedure changes in a way that changes recorded numbers.
RUN_VERSION = 2


def seeds(task: Task, seed: int) -> tuple[int, int]:
    """(learner seed, first training reset seed) of run ``seed`` on ``task``."""
    learner, env = np.random.SeedSequence(
        BENCH_SEED, spawn_key=(zlib.crc32(task.name.encode()), int(seed))
    ).spawn(2)
    return int(learner.generate_state(1)[0] % 2**31), int(env.generate_state(1)[0])


def versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in ("qorl", "numpy", "numba", "gymnasium", "stable-baselines3", "torch"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def fingerprint(
    task: Task,
    method: Method,
    cap: int | None = None,
    recorded: dict[str, str | None] | None = None,
) -> str:
    """Hash of everything a run's numbers depend on, but the seed.

    Task and method settings, the run procedure's version, gymnasium's version; for
    qorl methods qorl's simulation code (``qorl.experiments.config.code_fingerprint``:
    agents, model, planning, exploration, shaping, envs, training); for the peers on
    CupFinder what qorl's env does (:func:`env_behaviour`); for SB3 the SB3 and torch
    versions (those ``recorded`` in a run when this Python has no SB3, so that a report
    made from the project's own venv accepts runs of the peers venv).
    """
    from qorl.experiments.config import code_fingerprint

    v = versions()
    data: dict[str, Any] = {
        "task": {
            k: repr(x)
            for k, x in vars(task).items()
            if not (k == "discretization" and method.family == "sb3")  # raw Box for SB3
        },
        "method": method.name,
        "settings": settings(task, method, cap),
        "run_version": RUN_VERSION,
        "gymnasium": v["gymnasium"],
    }
    if method.family == "qorl":
        data["qorl_code"] = code_fingerprint()
    elif task.kind == "cupfinder":
        data["qorl_env_behaviour"] = env_behaviour(task)
    if method.family == "sb3":
        if v["stable-baselines3"] is None and recorded is not None:
            v = recorded
        data["sb3"] = [v["stable-baselines3"], v["torch"]]
    blob = json.dumps(data, sort_keys=True, default=repr).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def env_behaviour(task: Task, episodes: int = 5, steps: int = 300) -> str:
    """Hash of what the env does: ``episodes`` seeded resets, each followed by ``steps``
    seeded random actions (resetting when an episode ends), every observation, reward
    and end flag hashed. Unlike a hash of the source, it survives refactoring and
    changes whenever the dynamics, the sensors or the layouts do."""
    env = task.make(tabular=True)
    rng = np.random.default_rng(0)
    digest = hashlib.sha256()
    for k in range(episodes):
        obs, _ = env.reset(seed=1000 + k)
        digest.update(repr(obs).encode())
        for _ in range(steps):
            obs, reward, terminated, truncated, _ = env.step(int(rng.integers(env.action_space.n)))
            digest.update(repr((obs, float(reward), terminated, truncated)).encode())
            if terminated or truncated:
                obs, _ = env.reset()
                digest.update(repr(obs).encode())
    env.close()
    return digest.hexdigest()[:16]


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20


class _Clock:
    """Training wall and CPU time with the evaluations taken out."""

    def __init__(self) -> None:
        self.eval_wall = 0.0
        self.eval_cpu = 0.0
        self.start_wall = time.perf_counter()
        self.start_cpu = time.process_time()

    def excluded(self, fn: Callable[[], None]) -> None:
        w, c = time.perf_counter(), time.process_time()
        fn()
        self.eval_wall += time.perf_counter() - w
        self.eval_cpu += time.process_time() - c

    def train(self) -> tuple[float, float]:
        wall = time.perf_counter() - self.start_wall - self.eval_wall
        cpu = time.process_time() - self.start_cpu - self.eval_cpu
        return wall, cpu


def _progress(total: int, label: str, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=label,
        unit="int",
        unit_scale=True,
        disable=not enabled,
        mininterval=1.0 if sys.stderr.isatty() else 60.0,
        leave=False,
    )


def run(
    task: Task,
    method: Method,
    seed: int,
    *,
    cap: int | None = None,
    interactions: int | None = None,
    evaluate_grid: bool = True,
    progress: bool = True,
) -> dict[str, Any]:
    """Train and evaluate one run; return its record (JSON-ready).

    ``cap`` limits the budget (part of the run's settings); ``interactions`` replaces
    it and ``evaluate_grid=False`` skips every evaluation (the timing-only run).
    """
    from qorl.evaluation import TablePolicy, evaluate

    n = budget(task, method, cap) if interactions is None else int(interactions)
    points = task.grid(n) if evaluate_grid else []
    learner_seed, reset_seed = seeds(task, seed)
    modes = ("behaviour",) if task.kind == "cupfinder" else ("greedy",)
    eval_seeds = task.eval_seeds()
    box_peer = method.family == "sb3" and task.kind == "box"
    eval_env = task.make(tabular=not box_peer)
    evaluations: list[dict[str, Any]] = []
    episodes: list[list[float]] = []
    record_episodes = task.kind == "cupfinder"
    bar = _progress(n, f"{task.name} {method.name} seed {seed}", progress)

    def evaluate_with(
        point: int, interactions_now: int, updates: int, policies: dict[str, Any]
    ) -> None:
        row: dict[str, Any] = {
            "point": int(point),
            "interactions": int(interactions_now),
            "updates": int(updates),
        }
        for mode, target in policies.items():
            if isinstance(target, tuple):  # a qorl agent and the policy to run
                summary = evaluate(target[0], eval_env, policy=target[1], seed=eval_seeds)
            else:
                summary = evaluate(target, eval_env, seed=eval_seeds)
            row[mode] = summary.to_dict()
        evaluations.append(row)

    rss_before = _rss_mb()
    extra: dict[str, Any] = {}
    if method.family == "sb3":
        from _peers import sb3
        from _peers.adapter import tabulate

        model, extra = sb3.build(task, method.name, learner_seed)
        rss_before = _rss_mb()
        n_states = getattr(eval_env.observation_space, "n", None)
        clock = _Clock()

        def sb3_point(now: int, point: int) -> None:
            def go() -> None:
                policies: dict[str, Any] = {}
                for mode in modes:
                    peer = sb3.policy(task, model, mode)
                    policies[mode] = peer if box_peer else tabulate(peer, int(n_states))
                evaluate_with(point, now, sb3.gradient_updates(model), policies)

            clock.excluded(go)
            bar.update(now - bar.n)

        def sb3_episode(now: int, length: int, ret: float) -> None:
            if record_episodes:
                episodes.append([now, length, ret])

        sb3.learn(model, n, sb3_point, points, sb3_episode)
        if not evaluate_grid:
            bar.update(n - bar.n)
        wall, cpu = clock.train()
        made, updates = int(model.num_timesteps), sb3.gradient_updates(model)
    else:
        env = task.make(tabular=True)
        n_s, n_a = int(env.observation_space.n), int(env.action_space.n)
        pending = list(points)
        learner: Any
        if method.family == "qorl":
            _warm_up(task, method)
            learner, train_kwargs = _qorl_agent(task, method, env, learner_seed)
        else:
            learner = TextbookQLearning(n_s, n_a, np.random.default_rng(learner_seed))
            train_kwargs = {}
        rss_before = _rss_mb()
        clock = _Clock()

        def policies_now() -> dict[str, Any]:
            if method.family == "qorl":
                return {mode: (learner, mode) for mode in modes}
            tables = {
                "greedy": TablePolicy(learner.greedy_policy(), n_a),
                "behaviour": TablePolicy(learner.action_probabilities()),
            }
            return {mode: tables[mode] for mode in modes}

        def on_step(t: int) -> None:
            if pending and t >= pending[0]:
                pending.pop(0)
                clock.excluded(lambda: evaluate_with(t, t, learner.updates, policies_now()))
            if t % 1000 == 0 or t == n:
                bar.update(t - bar.n)

        def on_episode(t: int, length: int, ret: float) -> None:
            if record_episodes:
                episodes.append([t, length, ret])

        if method.family == "qorl":
            from qorl.training import train

            train(
                learner,
                env,
                interactions=n,
                seed=reset_seed,
                on_step=on_step,
                on_episode=lambda r: on_episode(r.interactions, r.actions, r.total_reward),
                **train_kwargs,
            )
        else:
            _textbook_loop(learner, env, n, reset_seed, on_step, on_episode)
        wall, cpu = clock.train()
        made, updates = n, int(learner.updates)
        extra = {"train_kwargs": train_kwargs}
        env.close()
    bar.close()
    return {
        "task": task.name,
        "method": method.name,
        "family": method.family,
        "seed": int(seed),
        "learner_seed": learner_seed,
        "reset_seed": reset_seed,
        "settings": settings(task, method, cap),
        "cap": cap,
        "built_with": extra,
        "discretizer": task.discretizer_name(),
        "fingerprint": fingerprint(task, method, cap),
        "versions": versions(),
        "budget": n,
        "interactions": made,
        "updates": updates,
        "updates_unit": "optimizer steps" if method.family == "sb3" else "value updates",
        "train_wall_s": wall,
        "train_cpu_s": cpu,
        "eval_wall_s": clock.eval_wall,
        "eval_cpu_s": clock.eval_cpu,
        "rss_before_training_mb": rss_before,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "evaluations": evaluations,
        "episodes": episodes,
    }


def _qorl_agent(
    task: Task, method: Method, env: gym.Env[Any, Any], seed: int
) -> tuple[Any, dict[str, Any]]:
    """The qorl agent and ``train`` keywords: library defaults, or the paper's settings."""
    import qorl

    potential = None
    if method.base == "ps+de+tr":
        from qorl.envs.cupfinder import potential_table

        potential = potential_table()
    n_s, n_a = int(env.observation_space.n), int(env.action_space.n)
    if method.name.startswith("paper:"):
        from qorl.experiments.config import paper_agent_kwargs, paper_method

        kwargs = paper_agent_kwargs(method.base)
        agent = qorl.make_agent(method.base, n_s, n_a, seed=seed, potential=potential, **kwargs)
        return agent, {"max_updates_per_step": paper_method(method.base).planning_budget}
    extra = {} if potential is None else {"potential": potential}
    if "env" in inspect.signature(qorl.make_agent).parameters:
        agent = qorl.make_agent(method.base, env=env, seed=seed, **extra)
    else:
        agent = qorl.make_agent(method.base, n_s, n_a, seed=seed, **extra)
    return agent, {}  # train's default planning budget per step


def _warm_up(task: Task, method: Method) -> None:
    """Load the compiled kernels (numba) outside the clock: a throwaway agent, 200 steps."""
    from qorl.evaluation import evaluate
    from qorl.training import train

    env = task.make(tabular=True)
    agent, kwargs = _qorl_agent(task, method, env, 0)
    train(agent, env, interactions=200, seed=0, **kwargs)
    evaluate(agent, env, seed=[0])
    env.close()


def _textbook_loop(
    learner: TextbookQLearning,
    env: gym.Env[Any, Any],
    interactions: int,
    reset_seed: int,
    on_step: Callable[[int], None],
    on_episode: Callable[[int, int, float], None],
) -> None:
    """The same loop as ``qorl.training.train``: reset once with the seed, then unseeded."""
    state, _ = env.reset(seed=reset_seed)
    length, total = 0, 0.0
    for t in range(1, interactions + 1):
        action = learner.act(int(state))
        next_state, reward, terminated, truncated, _ = env.step(action)
        learner.observe(int(state), action, float(reward), int(next_state), bool(terminated))
        length += 1
        total += float(reward)
        on_step(t)
        if terminated or truncated:
            on_episode(t, length, total)
            length, total = 0, 0.0
            state, _ = env.reset()
        else:
            state = next_state
