"""The simulated training loop: one agent, one Gymnasium env, a budget of interactions.

This is the one loop used by the tests, the CLI, the experiments and the benches.
Per real interaction (the paper's Algorithm 1, simulated):

    a = agent.act(s)
    s', r, terminated, truncated = env.step(a)
    agent.observe(s, a, r, s', terminated)
    agent.plan(max_updates=max_updates_per_step)      # paper: at most 2000
    callbacks see the transition

Continuing: the loop of an (agent, env) pair
--------------------------------------------
``train`` keeps the state of its loop for each env it has run on: the agent, the
observation the next interaction starts from, the unfinished episode's actions and
reward, the episode index, the interactions and the learner's seconds so far
(:class:`LoopState`, see :func:`loop_state`). Calling ``train`` again with the same
agent and env *continues* that loop: no reset, the unfinished episode goes on, episode
indices, interaction counts and ``wall_seconds`` keep counting. So training can be
split into chunks, the agent saved between them, and evaluation interleaved, and

    train(agent, env, interactions=1000, seed=0)
    train(agent, env, interactions=1000, seed=0)

gives exactly what ``train(agent, env, interactions=2000, seed=0)`` gives.

A new loop starts (``env.reset(seed=seed)``, episode 0) when the env has no loop yet,
when its loop belongs to another agent, or with ``reset=True``. The env is reset once
with ``seed`` and afterwards without a seed, so one seed fixes the whole stream of
episodes; continuing a loop with a *different* seed is refused (ValueError; pass
``reset=True``). A loop can only continue if nothing else stepped or reset the env in
between: evaluate on a separate env (``qorl.evaluate`` resets the env it is given).
Such outside use is detected (from the step counters of the env's time limits and the
state of its random generator, which every reset and every random step advances) and
refused with a ValueError. If ``train``
raises (an exception in the env, the agent or a callback, or Ctrl-C), its loop is
dropped and the next call starts a new one. The loop state lives as long as the env
object (a weak reference); it is not saved with the agent.

Callbacks
---------
In the spirit of Stable-Baselines3's callbacks: a :class:`Callback` has four hooks,
``on_training_start(agent, env, state)``, ``on_step(agent, transition)`` after every
interaction (a :class:`Transition`: s, a, r, s', terminated, truncated, info, with the
interaction's counters and its planning work), ``on_episode(agent, record)`` after
every finished episode and ``on_training_end(agent, state)``. ``on_step`` or
``on_episode`` returning ``False`` stops the call after the current interaction (the
loop stays continuable). The functions ``on_step(n)`` and ``on_episode(record)`` are a
shorthand kept from the first version of this API. Time spent in callbacks (an
evaluation, writing logs) is *not* counted in ``EpisodeRecord.wall_seconds``.
"""

from __future__ import annotations

import contextlib
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from qorl._validation import check_bool, check_discrete_env, check_nonnegative_int
from qorl.agents.base import Agent


@dataclass(frozen=True)
class EpisodeRecord:
    """One finished training episode."""

    episode: int
    """Index of the episode in its loop (0-based)."""
    interactions: int
    """Cumulative number of interactions of the loop at the end of the episode."""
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
    """Cumulative wall-clock seconds of the loop (all ``train`` calls that continued
    it) at the end of the episode, without the time spent in callbacks."""


@dataclass(frozen=True)
class Transition:
    """One real interaction as the loop saw it: what :meth:`Callback.on_step` receives."""

    state: int
    """s: the observation the action was chosen in."""
    action: int
    """a: the action taken."""
    reward: float
    """r: the env's reward (the agent may transform it, e.g. with a potential)."""
    next_state: int
    """s': the observation after the action."""
    terminated: bool
    """s' is terminal."""
    truncated: bool
    """The env's time limit cut the episode at s'."""
    info: Mapping[str, Any]
    """The env's ``info`` of this step."""
    interaction: int
    """Number of this interaction in the loop (1-based, cumulative over calls)."""
    episode: int
    """Index of the episode it belongs to."""
    value_updates: int
    """Value updates done by this step's ``plan`` call."""
    planning_seconds: float
    """Wall-clock seconds of this step's ``plan`` call."""


@dataclass(frozen=True)
class LoopState:
    """Where the loop of an (agent, env) pair stands between two ``train`` calls."""

    seed: int | None
    """Seed of the reset that started the loop."""
    observation: int
    """The observation the next interaction starts from."""
    interactions: int
    """Interactions since the loop started."""
    episode: int
    """Index of the current, unfinished episode."""
    episode_actions: int
    """Actions taken so far in the current episode."""
    episode_reward: float
    """Reward collected so far in the current episode."""
    wall_seconds: float
    """Learner seconds of the loop so far (callback time excluded)."""


class Callback:
    """Hooks into :func:`train`; override the ones you need (each defaults to nothing).

    ``on_step`` and ``on_episode`` may return ``False`` to stop training after the
    current interaction; any other return value (None included) continues.
    """

    def on_training_start(self, agent: Agent, env: gym.Env[Any, Any], state: LoopState) -> None:
        """Before the first interaction of a ``train`` call (``state``: where it starts)."""

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        """After each interaction: the agent has observed it and planned."""
        return None

    def on_episode(self, agent: Agent, record: EpisodeRecord) -> bool | None:
        """After each finished episode, before the env is reset."""
        return None

    def on_training_end(self, agent: Agent, state: LoopState) -> None:
        """After the last interaction of a ``train`` call (``state``: where it stopped)."""


def _check_agent(agent: Agent, env: gym.Env[Any, Any]) -> None:
    n_s, n_a = check_discrete_env(env)
    if not isinstance(agent, Agent):
        raise ValueError(f"agent must be a qorl Agent, got {type(agent).__name__}")
    if (agent.n_states, agent.n_actions) != (n_s, n_a):
        raise ValueError(
            f"agent has n_states={agent.n_states}, n_actions={agent.n_actions} but the env "
            f"has {n_s} observations and {n_a} actions"
        )


def _callback_list(callbacks: Callback | Sequence[Callback] | None) -> list[Callback]:
    if callbacks is None:
        return []
    items = [callbacks] if isinstance(callbacks, Callback) else list(callbacks)
    for cb in items:
        if not isinstance(cb, Callback):
            raise ValueError(
                f"callbacks must be qorl.training.Callback instances, got {type(cb).__name__}"
            )
    return items


# ------------------------------------------------------------- the loops' states
@dataclass
class _Loop:
    agent: weakref.ref[Agent]
    state: LoopState
    clock: tuple[Any, ...]


_LOOPS: weakref.WeakKeyDictionary[gym.Env[Any, Any], _Loop] = weakref.WeakKeyDictionary()


def _env_clock(env: gym.Env[Any, Any]) -> tuple[Any, ...]:
    """What changes when anyone steps or resets ``env``: the step counters of the time
    limits in its wrapper chain, and the identity and state of the unwrapped env's
    random generator (read without creating one)."""
    marks: list[Any] = []
    inner: Any = env
    while isinstance(inner, gym.Wrapper):
        if isinstance(inner, gym.wrappers.TimeLimit):
            marks.append(getattr(inner, "_elapsed_steps", None))
        inner = inner.env
    rng = getattr(inner, "_np_random", None)
    if isinstance(rng, np.random.Generator):
        marks.append((id(rng), rng.bit_generator.state))
    return tuple(marks)


def _loop_of(env: gym.Env[Any, Any]) -> _Loop | None:
    try:
        return _LOOPS.get(env)
    except TypeError:  # an env that cannot be weakly referenced or hashed: never continued
        return None


def loop_state(agent: Agent, env: gym.Env[Any, Any]) -> LoopState | None:
    """Where ``agent``'s training loop on ``env`` stands, or None if the next
    :func:`train` call would start a new one."""
    loop = _loop_of(env)
    if loop is None or loop.agent() is not agent:
        return None
    return loop.state


def forget_loop(env: gym.Env[Any, Any]) -> None:
    """Drop the loop kept for ``env``: the next :func:`train` call on it starts anew."""
    if _loop_of(env) is not None:
        del _LOOPS[env]


def _start_or_continue(
    agent: Agent, env: gym.Env[Any, Any], seed: int | None, reset: bool
) -> LoopState:
    loop = _loop_of(env)
    if not reset and loop is not None and loop.agent() is agent:
        if seed is not None and seed != loop.state.seed:
            raise ValueError(
                f"this agent's training loop on this env started with seed {loop.state.seed} "
                f"and would continue; pass reset=True to start a new one with seed {seed}"
            )
        if _env_clock(env) != loop.clock:
            raise ValueError(
                "the env was stepped or reset outside train since the last call, so its "
                "episode cannot continue; evaluate on a separate env, or pass reset=True"
            )
        return loop.state
    forget_loop(env)
    observation, _ = env.reset(seed=seed)
    return LoopState(seed, int(observation), 0, 0, 0, 0.0, 0.0)


def train(
    agent: Agent,
    env: gym.Env[Any, Any],
    *,
    interactions: int,
    max_updates_per_step: int | None = 2000,
    seed: int | None = None,
    reset: bool = False,
    callbacks: Callback | Sequence[Callback] | None = None,
    on_episode: Callable[[EpisodeRecord], None] | None = None,
    on_step: Callable[[int], None] | None = None,
) -> list[EpisodeRecord]:
    """Train ``agent`` on ``env`` for ``interactions`` more real steps; return the
    episodes that finished during this call.

    Parameters
    ----------
    agent, env:
        A qorl agent and an env with ``Discrete`` observation and action spaces of the
        agent's sizes (for continuous sensors see :func:`qorl.envs.discretize.discretize`).
    interactions:
        Real interactions to run in this call (0: nothing happens, not even a reset).
    max_updates_per_step:
        Planning budget after each step (the paper's 2000; None: plan until the planner
        stops by itself).
    seed:
        Seed of the reset that starts a new loop (see the module docstring).
    reset:
        Start a new loop even if ``agent`` has one on ``env`` to continue.
    callbacks:
        A :class:`Callback` or a sequence of them, called in order.
    on_step, on_episode:
        Shorthand hooks: ``on_step(n)`` after the loop's n-th interaction,
        ``on_episode(record)`` after each finished episode (after the callbacks).

    An episode still running when the call ends is recorded by the call that ends it.
    """
    _check_agent(agent, env)
    n = check_nonnegative_int("interactions", interactions)
    budget = (
        None
        if max_updates_per_step is None
        else check_nonnegative_int("max_updates_per_step", max_updates_per_step)
    )
    if seed is not None:
        check_nonnegative_int("seed", seed)
    check_bool("reset", reset)
    hooks = _callback_list(callbacks)
    records: list[EpisodeRecord] = []
    if not n:
        return records
    state = _start_or_continue(agent, env, None if seed is None else int(seed), reset)
    forget_loop(env)  # stored again below only if this call completes
    observation = state.observation
    episode, actions, total_reward = state.episode, state.episode_actions, state.episode_reward
    t = state.interactions
    callback_seconds = 0.0
    start = time.perf_counter()
    if hooks:
        for hook in hooks:
            hook.on_training_start(agent, env, state)
        callback_seconds += time.perf_counter() - start
    for _ in range(int(n)):
        t += 1
        action = agent.act(observation)
        next_obs, reward, terminated, truncated, info = env.step(action)
        next_state = int(next_obs)
        actions += 1
        total_reward += float(reward)
        agent.observe(observation, action, float(reward), next_state, bool(terminated))
        plan_start = time.perf_counter()
        updates = agent.plan(max_updates=budget)
        plan_end = time.perf_counter()
        stop = False
        if hooks:
            transition = Transition(
                observation,
                int(action),
                float(reward),
                next_state,
                bool(terminated),
                bool(truncated),
                info,
                t,
                episode,
                int(updates),
                plan_end - plan_start,
            )
            for hook in hooks:
                stop |= hook.on_step(agent, transition) is False
        if on_step is not None:
            on_step(t)
        if hooks or on_step is not None:
            callback_seconds += time.perf_counter() - plan_end
        if terminated or truncated:
            ended = time.perf_counter()
            record = EpisodeRecord(
                episode,
                t,
                actions,
                total_reward,
                bool(terminated),
                bool(truncated),
                agent.updates,
                state.wall_seconds + (ended - start - callback_seconds),
            )
            records.append(record)
            if hooks or on_episode is not None:
                for hook in hooks:
                    stop |= hook.on_episode(agent, record) is False
                if on_episode is not None:
                    on_episode(record)
                callback_seconds += time.perf_counter() - ended
            episode += 1
            actions = 0
            total_reward = 0.0
            observation = int(env.reset()[0])
        else:
            observation = next_state
        if stop:
            break
    wall = state.wall_seconds + (time.perf_counter() - start - callback_seconds)
    state = LoopState(state.seed, observation, t, episode, actions, total_reward, wall)
    if hooks:
        for hook in hooks:
            hook.on_training_end(agent, state)
    with contextlib.suppress(TypeError):
        _LOOPS[env] = _Loop(weakref.ref(agent), state, _env_clock(env))
    return records


__all__ = [
    "Callback",
    "EpisodeRecord",
    "LoopState",
    "Transition",
    "check_discrete_env",
    "forget_loop",
    "loop_state",
    "train",
]
