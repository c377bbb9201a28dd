"""Monte-Carlo evaluation: one ``evaluate`` for every caller, so every number is measured alike.

:func:`evaluate` runs a frozen policy (no learning) for a number of episodes and
returns an :class:`EvaluationSummary`: mean and standard deviation of the return,
success rate, mean length, and the per-episode records. It is what the tests, the
benchmarks, the command line and peers wrapped as policies all call (as
Stable-Baselines3's ``evaluate_policy``).

What is evaluated
-----------------
* a qorl :class:`~qorl.agents.base.Agent`, with ``policy="greedy"`` (argmax_a Q,
  ties to the lowest index) or ``policy="behaviour"`` (the stochastic policy the agent
  acts with, frozen at the start of the evaluation: ``agent.action_probabilities()``);
* a :class:`TablePolicy` (actions or probabilities per discrete state);
* any :class:`Policy`: a callable ``(observation, rng) -> action``, e.g. an adapter
  around another library's model.

Seeding
-------
With an integer ``seed``, episode ``k`` starts with ``env.reset(seed=seed + k)``, so
every policy meets the same start states (common random numbers), whatever the length
of earlier episodes; a sequence of seeds gives one episode per seed. A stochastic
policy draws its actions from its own stream, ``SeedSequence(seed, spawn_key=(1,))``,
never from the env's.

Compiled rollouts
-----------------
An env may run a table policy itself, in compiled code, by implementing
:class:`TableRollout` on its unwrapped class (CupFinder does). ``evaluate`` then hands
the table over instead of stepping in Python, when nothing but Gymnasium's own
bookkeeping wrappers (time limit, order enforcing, env checker) sit in between and no
custom ``success`` is given. The contract is strict: the same episodes as the Python
loop, drawing the same random numbers (one ``rng.random()`` per step for a
probability table, none for an action table), so results do not depend on the path.

Exact return
------------
When the env exposes its true model (Gymnasium's toy-text envs) and the policy is a
table, ``evaluate`` also reports the expected return over the same horizon from
:func:`qorl.evaluation.exact.exact_return`, beside the Monte-Carlo mean.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from qorl._types import FloatArray, IntArray
from qorl._validation import check_discrete_space, check_positive_int, time_limit
from qorl.agents.base import Agent
from qorl.evaluation.exact import exact_return, has_model

#: Names of the two policies of an agent that :func:`evaluate` can run.
POLICIES = ("greedy", "behaviour")

#: Step cap of an evaluation episode when the env has no time limit of its own.
DEFAULT_MAX_STEPS = 10_000


@runtime_checkable
class Policy(Protocol):
    """A frozen policy: ``policy(observation, rng) -> action``.

    ``rng`` is the only source of randomness a stochastic policy may use; a
    deterministic one ignores it.
    """

    def __call__(self, observation: Any, rng: np.random.Generator) -> Any: ...


@runtime_checkable
class TableRollout(Protocol):
    """An env that runs a stationary table policy itself (see the module docstring)."""

    def rollout_table(
        self,
        actions: IntArray | None,
        cumulative: FloatArray | None,
        seeds: Sequence[int | None],
        max_steps: int,
        rng: np.random.Generator,
    ) -> list[tuple[int, float, bool, bool, bool | None]]:
        """One episode per seed: ``reset(seed=seed)``, then the policy until it ends.

        Exactly one of ``actions`` (``(n_states,)``, the action per state) and
        ``cumulative`` (``(n_states, n_actions)``, cumulative probabilities per row; the
        action is the first index whose entry exceeds ``rng.random() * row[-1]``) is
        given. Returns ``(length, total_reward, terminated, truncated, success)`` per
        episode, ``truncated`` True for an episode cut at ``max_steps`` or by the env.
        """
        ...


#: Wrappers that do not change what a policy sees or gets (gymnasium.make adds them).
_BOOKKEEPING_WRAPPERS = (
    gym.wrappers.TimeLimit,
    gym.wrappers.OrderEnforcing,
    gym.wrappers.PassiveEnvChecker,
)


def _compiled_rollout(env: gym.Env[Any, Any]) -> TableRollout | None:
    inner: Any = env
    while isinstance(inner, gym.Wrapper):
        if type(inner) not in _BOOKKEEPING_WRAPPERS:
            return None
        inner = inner.env
    return inner if isinstance(inner, TableRollout) else None


class TablePolicy:
    """A stationary policy over discrete states ``0 .. n_states-1``.

    Parameters
    ----------
    table:
        Either an integer array of shape ``(n_states,)`` (the action of each state) or
        a float array of shape ``(n_states, n_actions)`` whose rows are probability
        distributions (each row non-negative and summing to 1 within 1e-9).
    n_actions:
        Required with an action table (the number of actions, for
        :meth:`probabilities`); inferred from a probability table.
    """

    def __init__(self, table: Any, n_actions: int | None = None) -> None:
        arr = np.asarray(table)
        if arr.ndim == 1:
            if arr.size == 0 or arr.dtype.kind not in "iu":
                raise ValueError(
                    f"an action table must be a non-empty 1-D integer array, got dtype "
                    f"{arr.dtype} and shape {arr.shape}"
                )
            if n_actions is None or isinstance(n_actions, bool) or int(n_actions) < 1:
                raise ValueError(
                    f"n_actions must be a positive integer with an action table, got {n_actions!r}"
                )
            if arr.min() < 0 or arr.max() >= n_actions:
                raise ValueError(
                    f"actions must lie in [0, {n_actions}), got {arr.min()}..{arr.max()}"
                )
            self.actions: IntArray | None = arr.astype(np.int64).copy()
            self._probs = np.zeros((arr.size, int(n_actions)))
            self._probs[np.arange(arr.size), self.actions] = 1.0
        elif arr.ndim == 2:
            probs = np.asarray(arr, dtype=np.float64)
            if probs.size == 0 or not np.isfinite(probs).all() or (probs < 0).any():
                raise ValueError("a probability table must be non-empty, finite and >= 0")
            sums = probs.sum(axis=1)
            if not np.allclose(sums, 1.0, rtol=0.0, atol=1e-9):
                i = int(np.argmax(np.abs(sums - 1.0)))
                raise ValueError(f"each row must sum to 1, row {i} sums to {sums[i]!r}")
            if n_actions is not None and n_actions != probs.shape[1]:
                raise ValueError(f"n_actions={n_actions!r} but the table has {probs.shape[1]}")
            self.actions = None
            self._probs = probs.copy()
        else:
            raise ValueError(f"table must be 1-D (actions) or 2-D (probabilities), got {arr.shape}")
        self._cumulative = np.cumsum(self._probs, axis=1)

    @property
    def cumulative(self) -> FloatArray:
        """Cumulative probabilities per row (what a :class:`TableRollout` is given)."""
        return self._cumulative.copy()

    @property
    def n_states(self) -> int:
        return int(self._probs.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self._probs.shape[1])

    @property
    def deterministic(self) -> bool:
        """True for an action table (no randomness is drawn)."""
        return self.actions is not None

    def probabilities(self) -> FloatArray:
        """p(a | s) for every state (a copy)."""
        return self._probs.copy()

    def __call__(self, observation: Any, rng: np.random.Generator) -> int:
        s = int(observation)
        if not 0 <= s < self.n_states:
            raise ValueError(f"observation must be a state in [0, {self.n_states}), got {s}")
        if self.actions is not None:
            return int(self.actions[s])
        row = self._cumulative[s]
        a = int(np.searchsorted(row, rng.random() * row[-1], side="right"))
        return min(a, self.n_actions - 1)


@dataclass(frozen=True)
class EvaluationEpisode:
    """One evaluation episode."""

    seed: int | None
    """The seed of its ``reset`` (None: not seeded)."""
    length: int
    """Actions taken."""
    total_reward: float
    """Sum of the env's rewards (undiscounted)."""
    terminated: bool
    """Ended in a terminal state."""
    truncated: bool
    """Cut by a time limit (the env's, or ``max_steps``)."""
    success: bool | None
    """The success signal of the episode, None when the env gives none (see :func:`evaluate`)."""


@dataclass(frozen=True)
class EvaluationSummary:
    """What :func:`evaluate` measured."""

    episodes: tuple[EvaluationEpisode, ...]
    """The per-episode records, in order."""
    policy: str
    """``"greedy"``, ``"behaviour"``, ``"table"`` or ``"callable"``."""
    exact_return: float | None = None
    """Expected return from the env's true model over ``horizon`` steps (see
    :func:`exact_return`), None when the env exposes no model or the policy is not a
    table."""
    horizon: int | None = None
    """The horizon of ``exact_return`` (the per-episode step cap)."""
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def returns(self) -> FloatArray:
        return np.array([e.total_reward for e in self.episodes], dtype=np.float64)

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.returns))

    @property
    def std_return(self) -> float:
        """Population standard deviation of the returns (numpy's default, as SB3)."""
        return float(np.std(self.returns))

    @property
    def mean_length(self) -> float:
        return float(np.mean([e.length for e in self.episodes]))

    @property
    def success_rate(self) -> float | None:
        """Fraction of successful episodes, None if the env gives no success signal."""
        flags = [e.success for e in self.episodes]
        if any(f is None for f in flags):
            return None
        return sum(bool(f) for f in flags) / len(flags)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready summary (without the per-episode records)."""
        return {
            "policy": self.policy,
            "episodes": len(self.episodes),
            "mean_return": self.mean_return,
            "std_return": self.std_return,
            "mean_length": self.mean_length,
            "success_rate": self.success_rate,
            "exact_return": self.exact_return,
            "horizon": self.horizon,
        }

    def __str__(self) -> str:
        success = "n/a" if self.success_rate is None else f"{self.success_rate:.0%}"
        exact = "" if self.exact_return is None else f", exact {self.exact_return:.4f}"
        return (
            f"{self.policy} policy, {len(self.episodes)} episodes: return "
            f"{self.mean_return:.3f} +- {self.std_return:.3f}{exact}, success {success}, "
            f"mean length {self.mean_length:.1f}"
        )


def _episode_seeds(episodes: int | None, seed: int | Sequence[int] | None) -> list[int | None]:
    if seed is None or isinstance(seed, (int, np.integer)):
        if isinstance(seed, bool) or (seed is not None and seed < 0):
            raise ValueError(f"seed must be None, an int >= 0 or a sequence of them, got {seed!r}")
        n = check_positive_int("episodes", 10 if episodes is None else episodes)
        return [None if seed is None else int(seed) + k for k in range(n)]
    seeds = list(seed)
    if not seeds or any(
        isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0 for s in seeds
    ):
        raise ValueError(f"seed must be None, an int >= 0 or a sequence of them, got {seed!r}")
    if episodes is not None and check_positive_int("episodes", episodes) != len(seeds):
        raise ValueError(f"episodes={episodes!r} but {len(seeds)} seeds were given")
    return [int(s) for s in seeds]


def _check_table_env(table: TablePolicy, env: gym.Env[Any, Any]) -> None:
    """A table (or an agent) needs Discrete spaces of its sizes."""
    for name, size in (("observation_space", table.n_states), ("action_space", table.n_actions)):
        space = getattr(env, name, None)
        if check_discrete_space(name, space) != size:
            raise ValueError(f"the policy has {size} entries for {name} but the env has {space!r}")


def _resolve_policy(
    target: Agent | TablePolicy | Policy, policy: str | None
) -> tuple[Callable[[Any, np.random.Generator], Any], TablePolicy | None, str]:
    if isinstance(target, Agent):
        name = "greedy" if policy is None else policy
        if name not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {policy!r}")
        if name == "greedy":
            table = TablePolicy(target.greedy_policy(), target.n_actions)
        else:
            table = TablePolicy(target.action_probabilities())
        return table, table, name
    if policy is not None:
        raise ValueError(
            f"policy={policy!r} selects one of an agent's policies; "
            f"got a {type(target).__name__}, which is already one policy"
        )
    if isinstance(target, TablePolicy):
        return target, target, "table"
    if callable(target):
        return target, None, "callable"
    raise ValueError(
        f"expected a qorl Agent, a TablePolicy or a callable (observation, rng) -> action, "
        f"got {type(target).__name__}"
    )


def evaluate(
    agent: Agent | TablePolicy | Policy,
    env: gym.Env[Any, Any],
    *,
    episodes: int | None = None,
    policy: Literal["greedy", "behaviour"] | None = None,
    seed: int | Sequence[int] | None = 0,
    max_steps: int | None = None,
    success: Callable[[EvaluationEpisode, dict[str, Any]], bool] | None = None,
    exact: bool = True,
) -> EvaluationSummary:
    """Run a frozen policy on ``env`` and summarise the episodes; nothing learns.

    Parameters
    ----------
    agent:
        A qorl agent (then ``policy`` picks ``"greedy"``, the default, or
        ``"behaviour"``), a :class:`TablePolicy`, or a callable ``(obs, rng) -> action``.
    env:
        A Gymnasium env. Agents and tables need integer (Discrete) observations.
    episodes:
        Number of episodes (default 10), or the number of seeds given.
    seed:
        Episode ``k`` is reset with ``seed + k``; a sequence gives one episode per
        seed; None leaves the env unseeded (and the policy's stream fresh).
    max_steps:
        Cap on an episode's length (a capped episode counts as truncated). Default:
        the env's own time limit, or :data:`DEFAULT_MAX_STEPS` if it has none.
    success:
        ``success(episode, last_info) -> bool``. Default: ``last_info["is_success"]``
        when the env reports it (Gymnasium/SB3 convention), else unknown (None).
    exact:
        Also compute :func:`exact_return` when the env exposes its model and the
        policy is a table.
    """
    step_policy, table, name = _resolve_policy(agent, policy)
    if table is not None:
        _check_table_env(table, env)
    seeds = _episode_seeds(episodes, seed)
    limit = time_limit(env)
    if max_steps is None:
        cap = limit if limit is not None else DEFAULT_MAX_STEPS
    else:
        cap = check_positive_int("max_steps", max_steps)
    entropy = None if seed is None else [int(s) for s in seeds if s is not None]
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy, spawn_key=(1,))))
    results: list[EvaluationEpisode] = []
    rollout = _compiled_rollout(env) if table is not None and success is None else None
    if rollout is not None and table is not None:
        actions = table.actions
        cumulative = None if actions is not None else table.cumulative
        outcomes = rollout.rollout_table(actions, cumulative, seeds, cap, rng)
        results = [
            EvaluationEpisode(seed_k, int(n), float(ret), bool(term), bool(trunc), ok)
            for seed_k, (n, ret, term, trunc, ok) in zip(seeds, outcomes, strict=True)
        ]
    for episode_seed in seeds if rollout is None else ():
        obs, info = env.reset(seed=episode_seed)
        total = 0.0
        n = 0
        terminated = truncated = False
        while n < cap:
            obs, reward, terminated, truncated, info = env.step(step_policy(obs, rng))
            n += 1
            total += float(reward)
            if terminated or truncated:
                break
        record = EvaluationEpisode(
            episode_seed, n, total, bool(terminated), bool(truncated or not terminated), None
        )
        if success is not None:
            record = replace(record, success=bool(success(record, info)))
        elif "is_success" in info:
            record = replace(record, success=bool(info["is_success"]))
        results.append(record)
    exact_value = None
    if exact and table is not None and has_model(env):
        exact_value = exact_return(env, table.probabilities(), horizon=cap)
    return EvaluationSummary(
        tuple(results), name, exact_value, cap if exact_value is not None else None
    )
