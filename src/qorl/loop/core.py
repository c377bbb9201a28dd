"""The per-step core of every loop: the paper's Algorithm 1, written once.

One interaction, in the order of the paper (Sect. III, Algorithm 1)::

    a = agent.act(s)                        # exploration; PS promotes (s, a)
    executor.execute(s, a)                  # env.step, or log the intent and send to the robot
    ... idle time: the previous step's hooks, book-keeping ...
    outcome = wait for the executor         # real time: plan in slices until it arrives
    agent.observe(s, a, r, s', terminated)  # model update; PS promotes (s, a) again
    agent.plan(max_updates=budget)          # simulation: the per-step planning budget
    Transition -> Callback.on_step; at an episode's end EpisodeRecord -> on_episode

The executor is what makes a loop simulated or real-time. A Gymnasium env
(:mod:`qorl.training`) executes at once; planning then gets a fixed budget after the
observation. A robot (:mod:`qorl.realtime.learner`) takes ~0.4 s per action; the core
then plans while it waits, in slices of ``plan_slice`` seconds until the outcome arrives
(:func:`plan_until`), chooses the next action the moment it has observed, and runs the
hooks of a step in the idle time of the next one, so that nothing but the agent and the
executor sits between an observation and the next action.

This module imports only the base modules and the agent contract.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol, TypeVar

from qorl.agents.base import Agent
from qorl.loop.steps import Callback, EpisodeRecord, LoopState, StepMetrics, Transition

#: Longest single blocking wait on the executor when the planner has nothing to do (s).
IDLE_WAIT = 0.05

#: The ``info`` of an outcome that has none (a robot's).
NO_INFO: Mapping[str, Any] = {}

R = TypeVar("R")


class Outcome(NamedTuple):
    """What the executor reports after an action."""

    obs: int
    """s': the observation after the action."""
    reward: float
    """r: the reward."""
    terminated: bool
    """s' is terminal."""
    truncated: bool
    """A time limit cut the episode at s'."""
    info: Mapping[str, Any]
    """Extra information (a Gymnasium env's ``info``)."""


class Executor(Protocol):
    """Where actions are executed: a Gymnasium env, or the link to a robot."""

    def execute(self, state: int, action: int) -> None:
        """Start executing ``action``, chosen in ``state``."""

    def poll(self, timeout: float) -> Outcome | None:
        """The outcome of the action, waiting at most ``timeout`` seconds (None: not yet)."""


def plan_until(
    agent: Agent,
    poll: Callable[[float], R | None],
    *,
    plan_slice: float,
    max_backups: int | None,
    clock: Callable[[], float] = time.perf_counter,
) -> tuple[R, int, float]:
    """Plan in slices of ``plan_slice`` seconds until ``poll(0)`` returns a result:
    ``(result, backups, planning seconds)``; at most ``max_backups`` backups (None: no cap).

    When the planner has nothing left (PS queue empty, or the cap reached) no new work
    can appear before the result, so it blocks in ``poll(IDLE_WAIT)``, which wakes the
    moment the result arrives (fewer wake-ups than polling in slices).
    """
    backups = 0
    planning = 0.0
    while True:
        result = poll(0.0)
        if result is not None:
            return result, backups, planning
        budget = None if max_backups is None else max_backups - backups
        if budget is not None and budget <= 0:
            done = 0
        else:
            t0 = clock()
            done = agent.plan(max_updates=budget, deadline=t0 + plan_slice)
            if done == 0:
                # 0 can also mean "the deadline passed before the first chunk" (the
                # process was preempted); one unbounded backup tells them apart
                done = agent.plan(max_updates=1)
            planning += clock() - t0
            backups += done
        if done == 0:
            result = poll(IDLE_WAIT)
            if result is not None:
                return result, backups, planning


class PendingStep(NamedTuple):
    """A step whose hooks have not run yet (real time: they run in the next idle time)."""

    state: int
    action: int
    outcome: Outcome
    interaction: int
    episode: int
    backups: int
    planning: float
    record: EpisodeRecord | None


class LoopCore:
    """One agent, one executor, one list of callbacks: the loop's counters and its step.

    Parameters
    ----------
    agent, executor, callbacks:
        The learner, what executes its actions, and the hooks (called in order).
    clock:
        The clock of the loop (``time.perf_counter``).
    max_updates:
        Planning after each observation, ``agent.plan(max_updates=max_updates)`` (None:
        until the planner stops by itself); only with ``plan_after_observe``.
    plan_after_observe:
        Plan with that budget after each observation (simulation).
    plan_slice, max_backups:
        With a ``plan_slice``, plan while the action executes, in slices of that many
        seconds, at most ``max_backups`` backups per action (real time).
    measure:
        Real time: the step hooks run in the idle time of the next action, and
        ``measure(step, followed)`` gives the pending step's :class:`StepMetrics` then
        (``followed``: a next action was sent; False at :meth:`flush`).
    on_idle:
        Book-keeping to do in each idle time, after the previous step's hooks.

    The counters (``interaction``, ``episode``, ``episode_actions``,
    ``episode_reward``) are the driver's to set when it starts or resumes a loop.
    """

    def __init__(
        self,
        agent: Agent,
        executor: Executor,
        callbacks: Sequence[Callback] = (),
        *,
        clock: Callable[[], float] = time.perf_counter,
        max_updates: int | None = None,
        plan_after_observe: bool = True,
        plan_slice: float | None = None,
        max_backups: int | None = None,
        measure: Callable[[PendingStep, bool], StepMetrics] | None = None,
        on_idle: Callable[[], None] | None = None,
    ) -> None:
        self.agent = agent
        self.executor = executor
        self.callbacks = list(callbacks)
        self.clock = clock
        self.max_updates = max_updates
        self.plan_after_observe = plan_after_observe
        self.plan_slice = plan_slice
        self.max_backups = max_backups
        self.measure = measure
        self.on_idle = on_idle
        self.interaction = 0
        self.episode = 0
        self.episode_actions = 0
        self.episode_reward = 0.0
        self.stop = False
        """A hook returned False: the driver stops after the current interaction."""
        self.t_observed = 0.0
        """Real time: the clock when the last observation had been observed."""
        self._wall_base = 0.0
        self._started = 0.0
        self._hook_seconds = 0.0
        self._pending: PendingStep | None = None

    # ------------------------------------------------------------ start and end
    def start(self, env: Any, state: LoopState) -> None:
        """Begin a call at ``state`` (counters, clock) and run ``on_training_start``."""
        self.interaction = state.interactions
        self.episode = state.episode
        self.episode_actions = state.episode_actions
        self.episode_reward = state.episode_reward
        self._wall_base = state.wall_seconds
        self._hook_seconds = 0.0
        self.stop = False
        self._started = self.clock()
        if self.callbacks:
            for hook in self.callbacks:
                hook.on_training_start(self.agent, env, state)
            self._hook_seconds += self.clock() - self._started

    def state(self, observation: int | None, seed: int | None) -> LoopState:
        """Where the loop stands now (the next interaction starts from ``observation``)."""
        return LoopState(
            seed,
            observation,
            self.interaction,
            self.episode,
            self.episode_actions,
            self.episode_reward,
            self.wall_seconds(),
        )

    def end(self, state: LoopState) -> None:
        """Run ``on_training_end`` (after :meth:`flush` in real time)."""
        for hook in self.callbacks:
            hook.on_training_end(self.agent, state)

    def wall_seconds(self, now: float | None = None) -> float:
        """Learner seconds of the loop so far, callback time excluded."""
        now = self.clock() if now is None else now
        return self._wall_base + (now - self._started - self._hook_seconds)

    # ------------------------------------------------------------------ a step
    def step(self, state: int, action: int | None = None) -> tuple[Outcome, EpisodeRecord | None]:
        """One interaction from ``state`` (``action``: already chosen, e.g. re-sent
        after a resume); return the outcome and the record of the episode it ended."""
        agent = self.agent
        executor = self.executor
        if action is None:
            action = agent.act(state)
        executor.execute(state, action)
        if self.measure is not None:  # real time: the idle time begins
            self._idle()
        if self.plan_slice is None:
            outcome = executor.poll(0.0)
            while outcome is None:
                outcome = executor.poll(IDLE_WAIT)
            backups, planning = 0, 0.0
        else:
            outcome, backups, planning = plan_until(
                agent,
                executor.poll,
                plan_slice=self.plan_slice,
                max_backups=self.max_backups,
                clock=self.clock,
            )
        reward = outcome.reward
        agent.observe(state, action, reward, outcome.obs, outcome.terminated)
        clock = self.clock
        if self.plan_after_observe:
            t0 = clock()
            backups = agent.plan(max_updates=self.max_updates)
            done = clock()
            planning = done - t0
        elif self.measure is not None:
            done = self.t_observed = clock()
        self.interaction += 1
        self.episode_actions += 1
        self.episode_reward += reward
        record = None
        if outcome.terminated or outcome.truncated:
            record = self._end_episode(outcome.terminated, outcome.truncated)
        pending = PendingStep(
            state,
            int(action),
            outcome,
            self.interaction,
            self.episode,
            int(backups),
            planning,
            record,
        )
        if record is not None:
            self.episode += 1
        if self.measure is not None:
            self._pending = pending
        elif self.callbacks:
            self._emit(pending, None)
            self._hook_seconds += clock() - done
        return outcome, record

    def _end_episode(self, terminated: bool, truncated: bool) -> EpisodeRecord:
        record = EpisodeRecord(
            self.episode,
            self.interaction,
            self.episode_actions,
            self.episode_reward,
            terminated,
            truncated,
            self.agent.updates,
            self.wall_seconds(),
        )
        self.episode_actions = 0
        self.episode_reward = 0.0
        return record

    def new_episode(self, episode: int) -> None:
        """Real time: a new episode ``episode`` begins (after a reset of the robot). An
        episode the robot lost (a new one had to begin before it ended) is recorded,
        with neither ``terminated`` nor ``truncated``, if it had actions."""
        if self.episode_actions:
            self.flush()
            record = self._end_episode(False, False)
            t = self.clock()
            self._stop_if(hook.on_episode(self.agent, record) for hook in self.callbacks)
            self._hook_seconds += self.clock() - t
        self.episode = episode

    # ------------------------------------------------------------------ hooks
    def _idle(self) -> None:
        if self._pending is not None:
            self._emit_pending(followed=True)
        if self.on_idle is not None:
            self.on_idle()

    def flush(self) -> None:
        """Run the hooks of the step still pending (real time), with no next decision."""
        if self._pending is not None:
            self._emit_pending(followed=False)

    def _emit_pending(self, followed: bool) -> None:
        pending = self._pending
        assert pending is not None and self.measure is not None
        self._pending = None
        t = self.clock()
        self._emit(pending, self.measure(pending, followed))
        self._hook_seconds += self.clock() - t

    def _emit(self, step: PendingStep, metrics: StepMetrics | None) -> None:
        agent = self.agent
        outcome = step.outcome
        transition = Transition(
            step.state,
            step.action,
            outcome.reward,
            outcome.obs,
            outcome.terminated,
            outcome.truncated,
            outcome.info,
            step.interaction,
            step.episode,
            step.backups,
            step.planning,
            metrics,
        )
        self._stop_if(hook.on_step(agent, transition) for hook in self.callbacks)
        if step.record is not None:
            record = step.record
            self._stop_if(hook.on_episode(agent, record) for hook in self.callbacks)

    def _stop_if(self, answers: Any) -> None:
        for answer in list(answers):
            if answer is False:
                self.stop = True


__all__ = [
    "IDLE_WAIT",
    "NO_INFO",
    "Executor",
    "LoopCore",
    "Outcome",
    "PendingStep",
    "plan_until",
]
