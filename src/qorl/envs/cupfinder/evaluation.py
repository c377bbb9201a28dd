"""Measuring a policy on CupFinder: actions-to-target over a fixed set of layouts.

``evaluate_policy(policy, seeds)`` runs one episode per seed (``reset(seed=seed)``:
the same layout and the same noise for the same seed, whatever the policy) and records
how many actions the policy needed to bump the cup; an episode that reaches
``max_steps`` counts as ``max_steps`` and as a failure (SPEC Sec. 5, robust
evaluation).

Policies: a controller object (``reset()`` and ``act(obs)``), a plain callable
``obs -> action`` (e.g. ``agent.greedy_action``), or an integer array of shape (189,)
(``action = table[obs]``; (216,) with ``memory``), which runs entirely in a compiled
loop (:meth:`CupFinderEnv.rollout_table`). Stochastic policies are evaluated with
:func:`qorl.evaluation.evaluate`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from qorl._types import BoolArray, IntArray
from qorl.envs.cupfinder.codec import N_ACTIONS
from qorl.envs.cupfinder.env import CupFinderEnv


@runtime_checkable
class Controller(Protocol):
    """A policy with per-episode memory."""

    def reset(self) -> None: ...

    def act(self, obs: int) -> int: ...


@dataclass(frozen=True)
class EvaluationResult:
    """Per-episode outcomes of :func:`evaluate_policy` (one entry per seed)."""

    actions_to_target: IntArray
    """Actions until the cup was bumped; ``max_steps`` for a truncated episode."""
    success: BoolArray
    """Whether the cup was bumped within ``max_steps``."""

    @property
    def mean_actions(self) -> float:
        """Mean actions-to-target (truncated episodes count as ``max_steps``)."""
        return float(np.mean(self.actions_to_target))

    @property
    def median_actions(self) -> float:
        """Median actions-to-target."""
        return float(np.median(self.actions_to_target))

    @property
    def success_rate(self) -> float:
        """Fraction of episodes that bumped the cup."""
        return float(np.mean(self.success))


def evaluate_policy(
    policy: Controller | Callable[[int], int] | np.ndarray,
    seeds: Iterable[int],
    *,
    max_steps: int = 500,
    **env_kwargs: Any,
) -> EvaluationResult:
    """Run ``policy`` for one episode on each seed's layout; see the module docstring.

    ``env_kwargs`` go to :class:`CupFinderEnv` (``perception``, parameter overrides).
    """
    seed_list = [int(s) for s in seeds]
    if not seed_list:
        raise ValueError("seeds must not be empty")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive int, got {max_steps!r}")
    env_kwargs.pop("render_mode", None)
    env = CupFinderEnv(**env_kwargs)
    n_obs = env.task.n_observations
    if isinstance(policy, np.ndarray):
        if policy.shape != (n_obs,) or not np.issubdtype(policy.dtype, np.integer):
            raise ValueError(
                f"a policy table must be an int array of shape ({n_obs},), got {policy.dtype} "
                f"{policy.shape}"
            )
        if policy.min() < 0 or policy.max() >= N_ACTIONS:
            raise ValueError(f"a policy table must hold actions in [0, {N_ACTIONS})")
        outcomes = env.rollout_table(
            policy.astype(np.int64), None, seed_list, int(max_steps), np.random.default_rng(0)
        )
        env.close()
        return EvaluationResult(
            actions_to_target=np.array([o[0] for o in outcomes], dtype=np.int64),
            success=np.array([o[2] for o in outcomes], dtype=np.bool_),
        )
    if isinstance(policy, Controller):
        act: Callable[[int], int] = policy.act
    elif callable(policy):
        act = policy
    else:
        env.close()
        raise ValueError(
            f"policy must be a controller, a callable or a ({n_obs},) table, got {policy!r}"
        )
    actions = np.zeros(len(seed_list), dtype=np.int64)
    success = np.zeros(len(seed_list), dtype=np.bool_)
    for i, seed in enumerate(seed_list):
        obs, _ = env.reset(seed=seed)
        if isinstance(policy, Controller):
            policy.reset()
        steps = 0
        done = False
        while steps < max_steps:
            obs, _, done = env.fast_step(int(act(obs)))
            steps += 1
            if done:
                break
        actions[i] = steps
        success[i] = done
    env.close()
    return EvaluationResult(actions_to_target=actions, success=success)
