"""The ceiling: the best memoryless policy found on CupFinder's observation, by policy search.

No learner that maps the current observation to an action can beat the best stationary
stochastic policy over those observations. This module searches for it directly on
the simulator, so that every method's gap to what its state representation allows is
known (docs/experiments.md, "The ceiling").

Method: a softmax table ``pi(a | s) = exp(theta[s, a]) / sum_b exp(theta[s, b])``
(189 x 6 logits; 216 x 6 with the ``memory`` option), improved by the likelihood-ratio
policy gradient (REINFORCE) of the mean actions-to-target, the measure of the held-out
evaluation (an episode capped at ``max_steps`` counts as ``max_steps``):

    grad E[T] = E[ sum_t (T - t - b(s_t)) grad log pi(a_t | s_t) ],

with the per-observation baseline ``b(s)`` a running mean of the actions still to go,
and Adam steps on ``theta``, starting from :func:`scripted_prior` (the scripted
controller's rules without their memory, softened). Each batch runs whole episodes in
one compiled call on layouts drawn from a fixed pool of *search* layouts (seeds
``SEARCH_SEED_BASE + k``, disjoint from the training seeds < 2**32 and from the
held-out seeds 2**32 + k), with fresh actuation and sensor noise every episode. Every
``validate_every`` batches the current table is measured on separate validation
layouts with common random numbers; the best one is kept. The result is evaluated
like every learner, on the held-out layouts with :func:`qorl.evaluation.evaluate`, by
:mod:`qorl.experiments.reproduction`.

``qorl ceiling --out DIR [--minutes M] [--memory K]`` runs the search (resumable from
DIR's checkpoint) and writes ``ceiling.npz`` (the table and its metadata) and
``progress.csv``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np

from qorl._types import FloatArray
from qorl.envs.cupfinder.codec import (
    SIDE_LEFT,
    SIDE_RIGHT,
    TURN_LEFT,
    TURN_RIGHT,
    decode_memory,
    encode,
    memory_update,
    task_spec,
)
from qorl.envs.cupfinder.dynamics import NOISE_PER_STEP, param_vector, rollout_segment, sense

#: Search layouts are ``reset(seed=SEARCH_SEED_BASE + k)``; validation layouts follow
#: the pool. Far from the training (< 2**32) and held-out (2**32 + k) seeds.
SEARCH_SEED_BASE: int = 3 * 2**32
#: How the stored tables in ``qorl/experiments/data/`` were made (docs/experiments.md).
CEILING_SEEDS_NOTE: str = (
    "ceiling tables are made by `qorl ceiling --out DIR` and "
    "exported with `--export src/qorl/experiments/data/ceiling_<name>.npz`"
)


@numba.njit(cache=True)
def _softmax_rows(theta: np.ndarray, out: np.ndarray) -> None:
    for s in range(theta.shape[0]):
        m = theta[s, 0]
        for a in range(1, theta.shape[1]):
            m = max(m, theta[s, a])
        total = 0.0
        for a in range(theta.shape[1]):
            out[s, a] = math.exp(theta[s, a] - m)
            total += out[s, a]
        for a in range(theta.shape[1]):
            out[s, a] /= total


#: Noise rows drawn at a time inside an episode of the search (one row per action).
_NOISE_ROWS = 32


@numba.njit(cache=True)
def _draw_noise(noise: np.ndarray, rng: np.random.Generator) -> None:
    for r in range(noise.shape[0]):
        for c in range(noise.shape[1]):
            noise[r, c] = rng.standard_normal()


@numba.njit(cache=True)
def policy_gradient_batch(
    pi: np.ndarray,
    starts: np.ndarray,
    obstacles: np.ndarray,
    targets: np.ndarray,
    p: np.ndarray,
    layouts: np.ndarray,
    rng: np.random.Generator,
    max_steps: int,
    memory_steps: int,
    baseline: np.ndarray,
    beta: float,
    grad: np.ndarray,
) -> tuple[int, int]:
    """Run one episode per entry of ``layouts`` with the stochastic table ``pi`` and
    accumulate ``sum_t (G_t - b(s_t)) grad_theta log pi(a_t | s_t)`` into ``grad``
    (``G_t`` = actions still to go; ``baseline`` is updated with rate ``beta``).
    Returns (total actions, successes). The episodes are the env's compiled rollout
    (:func:`qorl.envs.cupfinder.dynamics.rollout_segment`, which records each step's
    observation and action); actuation and sensor noise come from ``rng`` in blocks.
    """
    n_actions = pi.shape[1]
    cumulative = np.empty_like(pi)
    for s in range(pi.shape[0]):
        acc = 0.0
        for a in range(n_actions):
            acc += pi[s, a]
            cumulative[s, a] = acc
    no_table = np.zeros(1, dtype=np.int64)
    states = np.empty(max_steps, dtype=np.int64)
    acts = np.empty(max_steps, dtype=np.int64)
    noise = np.empty((_NOISE_ROWS, NOISE_PER_STEP))
    out = np.zeros(3, dtype=np.int64)
    mem = np.zeros(2, dtype=np.int64)
    pose = np.empty(3)
    total = 0
    successes = 0
    for e in range(layouts.shape[0]):
        j = layouts[e]
        pose[:] = starts[j]
        mem[:] = 0
        _draw_noise(noise, rng)
        sense(pose, obstacles[j], targets[j], p, noise, 0, True, out)  # the first percept
        if memory_steps > 0:
            memory_update(out[2], mem)
        row = 1
        steps = 0
        done = False
        while steps < max_steps and not done:
            if row >= noise.shape[0]:
                _draw_noise(noise, rng)
                row = 0
            k, _, done, row = rollout_segment(
                pose,
                obstacles[j],
                targets[j],
                p,
                noise,
                row,
                out,
                mem,
                memory_steps,
                no_table,
                cumulative,
                True,
                rng,
                max_steps - steps,
                0.0,
                states[steps:],
                acts[steps:],
            )
            steps += k
        total += steps
        successes += 1 if done else 0
        for t in range(steps):
            s = states[t]
            to_go = float(steps - t)
            advantage = to_go - baseline[s]
            baseline[s] += beta * (to_go - baseline[s])
            for b in range(n_actions):
                grad[s, b] -= advantage * pi[s, b]
            grad[s, acts[t]] += advantage
    return total, successes


@dataclass(frozen=True)
class LayoutPool:
    """Layouts as arrays for the compiled search: starts (n, 3), obstacles (n, k, 4),
    targets (n, 2), and the env's parameter vector."""

    starts: FloatArray
    obstacles: FloatArray
    targets: FloatArray
    params: FloatArray


def _batch(
    pi: np.ndarray,
    pool: LayoutPool,
    layouts: np.ndarray,
    rng: np.random.Generator,
    max_steps: int,
    memory: int,
    baseline: np.ndarray,
    beta: float,
    grad: np.ndarray,
) -> tuple[int, int]:
    """:func:`policy_gradient_batch` on ``pool``'s layouts."""
    return policy_gradient_batch(
        pi,
        pool.starts,
        pool.obstacles,
        pool.targets,
        pool.params,
        layouts,
        rng,
        max_steps,
        memory,
        baseline,
        beta,
        grad,
    )


def layout_pool(seeds: list[int], env_kwargs: dict[str, Any]) -> LayoutPool:
    """The layouts of ``reset(seed=s)`` for each seed (the env's own sampler)."""
    from qorl.envs.cupfinder import CupFinderEnv

    options = {k: v for k, v in env_kwargs.items() if k != "memory"}
    env = CupFinderEnv(**options)
    starts, obstacles, targets = [], [], []
    for seed in seeds:
        env.reset(seed=seed)
        layout = env.layout
        assert layout is not None
        starts.append(np.asarray(layout.start, dtype=np.float64))
        obstacles.append(np.asarray(layout.obstacles, dtype=np.float64).reshape(-1, 4))
        targets.append(np.asarray(layout.target, dtype=np.float64))
    return LayoutPool(
        np.ascontiguousarray(starts),
        np.ascontiguousarray(obstacles),
        np.ascontiguousarray(targets),
        param_vector(env.params),
    )


def scripted_prior(memory: int = 0, weight: float = 0.7) -> FloatArray:
    """A starting table from the scripted controller's rules without their memory: in
    each observation the action a fresh :class:`ScriptedController` picks gets
    probability ``weight``, the other five share the rest (with memory, a remembered
    side turns towards it). Only a start point: the search moves away from it."""
    from qorl.envs.cupfinder import ScriptedController

    spec = task_spec(memory)
    n_obs, n_actions = spec.n_observations, spec.n_actions
    table = np.full((n_obs, n_actions), (1.0 - weight) / (n_actions - 1))
    for s in range(n_obs):
        if memory:
            front, back, cell, side = decode_memory(s)
            action = ScriptedController().act(encode(front, back, cell))
            if side == SIDE_LEFT:
                action = TURN_LEFT
            elif side == SIDE_RIGHT:
                action = TURN_RIGHT
        else:
            action = ScriptedController().act(s)
        table[s, action] = weight
    return table


def probabilities(theta: FloatArray) -> FloatArray:
    """The softmax table of the logits ``theta``."""
    out = np.empty_like(theta)
    _softmax_rows(np.ascontiguousarray(theta, dtype=np.float64), out)
    return out


def measure(
    pi: FloatArray, pool: LayoutPool, seed: int, max_steps: int, memory: int, repeats: int = 1
) -> tuple[float, float]:
    """(mean actions, success rate) of ``pi`` on every pool layout ``repeats`` times
    (noise from ``default_rng(seed)``: common random numbers between tables)."""
    n = pool.starts.shape[0]
    layouts = np.tile(np.arange(n, dtype=np.int64), repeats)
    grad = np.zeros_like(pi)
    base = np.zeros(pi.shape[0])
    total, ok = _batch(
        pi, pool, layouts, np.random.default_rng(seed), max_steps, memory, base, 0.0, grad
    )
    return total / layouts.size, ok / layouts.size


def search(
    out_dir: Path,
    *,
    minutes: float,
    cpu_minutes: float | None = None,
    memory: int = 0,
    pool_size: int = 20_000,
    validation_size: int = 2_000,
    batch: int = 1_000,
    learning_rate: float = 0.05,
    validate_every: int = 25,
    max_steps: int = 500,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    log: Any = sys.stderr,
) -> dict[str, Any]:
    """Run (or continue) the policy search in ``out_dir`` for ``minutes`` of wall time
    or ``cpu_minutes`` of this process's CPU time, whichever ends first."""
    options = dict(env_kwargs or {"perception": "geometry"})
    out_dir.mkdir(parents=True, exist_ok=True)
    n_obs = task_spec(memory).n_observations
    pool = layout_pool([SEARCH_SEED_BASE + k for k in range(pool_size)], options)
    validation = layout_pool(
        [SEARCH_SEED_BASE + pool_size + k for k in range(validation_size)], options
    )
    checkpoint = out_dir / "checkpoint.npz"
    if checkpoint.exists():
        saved = np.load(checkpoint)
        theta, m1, m2 = saved["theta"], saved["m1"], saved["m2"]
        baseline, best_theta = saved["baseline"], saved["best_theta"]
        iteration, best, episodes = (
            int(saved["iteration"]),
            float(saved["best"]),
            int(saved["episodes"]),
        )
        rng = np.random.default_rng([seed, iteration])
    else:
        theta = np.log(scripted_prior(memory))
        m1, m2 = np.zeros_like(theta), np.zeros_like(theta)
        baseline = np.full(n_obs, float(max_steps) / 2)
        best_theta, best, iteration, episodes = theta.copy(), math.inf, 0, 0
        rng = np.random.default_rng([seed, 0])
    progress = out_dir / "progress.csv"
    new_file = not progress.exists()
    fh = progress.open("a", newline="", encoding="utf-8")
    writer = csv.writer(fh)
    if new_file:
        writer.writerow(
            ["iteration", "episodes", "batch_mean_actions", "batch_success", "val_mean", "val_ok"]
        )
    pi = np.empty_like(theta)
    grad = np.zeros_like(theta)
    deadline = time.monotonic() + 60.0 * minutes
    cpu_deadline = time.process_time() + 60.0 * (cpu_minutes if cpu_minutes else minutes)
    b1, b2, eps = 0.9, 0.999, 1e-8
    while time.monotonic() < deadline and time.process_time() < cpu_deadline:
        _softmax_rows(theta, pi)
        grad[:] = 0.0
        layouts = rng.integers(pool_size, size=batch).astype(np.int64)
        total, ok = _batch(pi, pool, layouts, rng, max_steps, memory, baseline, 0.01, grad)
        episodes += batch
        iteration += 1
        g = grad / batch
        m1 = b1 * m1 + (1 - b1) * g
        m2 = b2 * m2 + (1 - b2) * g * g
        step = (
            learning_rate * (m1 / (1 - b1**iteration)) / (np.sqrt(m2 / (1 - b2**iteration)) + eps)
        )
        theta = theta - step
        val_mean = val_ok = float("nan")
        if iteration % validate_every == 0:
            _softmax_rows(theta, pi)
            val_mean, val_ok = measure(pi, validation, 12345, max_steps, memory)
            if val_mean < best:
                best, best_theta = val_mean, theta.copy()
            np.savez(
                out_dir / "checkpoint.tmp.npz",
                theta=theta,
                m1=m1,
                m2=m2,
                baseline=baseline,
                best_theta=best_theta,
                iteration=iteration,
                best=best,
                episodes=episodes,
            )
            os.replace(out_dir / "checkpoint.tmp.npz", checkpoint)
            print(
                f"iteration {iteration}: batch {total / batch:.1f} actions, validation "
                f"{val_mean:.1f} / {val_ok:.1%} (best {best:.1f})",
                file=log,
                flush=True,
            )
        writer.writerow([iteration, episodes, total / batch, ok / batch, val_mean, val_ok])
        fh.flush()
    fh.close()
    meta = _metadata(
        memory,
        options,
        iteration,
        episodes,
        batch,
        learning_rate,
        pool_size,
        validation_size,
        best,
        max_steps,
    )
    np.savez(
        out_dir / "ceiling.npz", probabilities=probabilities(best_theta), meta=json.dumps(meta)
    )
    return meta


def _metadata(
    memory: int,
    options: dict[str, Any],
    iteration: int,
    episodes: int,
    batch: int,
    learning_rate: float,
    pool_size: int,
    validation_size: int,
    best: float,
    max_steps: int,
) -> dict[str, Any]:
    return {
        "method": "REINFORCE with per-observation baseline, Adam on softmax logits",
        "memory": memory,
        "env_kwargs": options,
        "iterations": iteration,
        "episodes": episodes,
        "batch": batch,
        "learning_rate": learning_rate,
        "pool_size": pool_size,
        "validation_size": validation_size,
        "validation_mean_actions": best,
        "max_steps": max_steps,
        "seed_base": SEARCH_SEED_BASE,
    }


def export(out_dir: Path, path: Path, *, memory: int, cpu_seconds: float | None = None) -> None:
    """Write the best table of ``out_dir``'s checkpoint to ``path`` (a ``ceiling.npz``),
    e.g. while or after a search runs; ``cpu_seconds`` is recorded if given."""
    saved = np.load(out_dir / "checkpoint.npz")
    options: dict[str, Any] = {"perception": "geometry"}
    if memory:
        options["memory"] = memory
    meta = _metadata(
        memory,
        options,
        int(saved["iteration"]),
        int(saved["episodes"]),
        1000,
        0.05,
        20_000,
        2_000,
        float(saved["best"]),
        500,
    )
    if cpu_seconds is not None:
        meta["cpu_seconds"] = cpu_seconds
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, probabilities=probabilities(saved["best_theta"]), meta=json.dumps(meta))
    os.replace(tmp, path)


def load_ceiling(path: str | Path) -> tuple[FloatArray, dict[str, Any]]:
    """(probability table, metadata) of a ``ceiling.npz`` written by :func:`search`."""
    with np.load(path) as data:
        table = np.array(data["probabilities"], dtype=np.float64)
        meta = json.loads(str(data["meta"]))
    return table, meta
