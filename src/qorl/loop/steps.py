"""The step vocabulary both loops speak: transitions, episode records, step metrics, hooks.

The simulated loop (:mod:`qorl.training`, a Gymnasium env executes each action) and the
real-time learner (:mod:`qorl.realtime.learner`, a robot in another process executes
it) run the same per-step core (:mod:`qorl.loop.core`) and describe what happened in
the same words:

* :class:`Transition`: one real interaction (s, a, r, s', terminated, truncated, info)
  with its counters and the planning work that went with it; in real time it also
  carries the interaction's timing (:class:`StepMetrics`);
* :class:`EpisodeRecord`: one finished episode;
* :class:`LoopState`: where a loop stands when a call starts or stops;
* :class:`Callback`: the one hook protocol, in the spirit of Stable-Baselines3's
  ``BaseCallback`` (``on_training_start``, ``on_step``, ``on_episode``,
  ``on_training_end``). Any callback (TensorBoard, a progress display, the metrics
  file, the run summary) works in both loops.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from qorl.agents.base import Agent


@dataclass(frozen=True)
class StepMetrics:
    """Timing of one real-time interaction (times in seconds).

    ``latency`` is the decision latency that *followed this step's observation*: from
    its arrival to the next action being sent (None when an episode ended -- a reset
    came next -- or for the last step of a run). It splits into ``log_time`` (the two
    commits: this outcome, the next intent), ``agent_time`` (``observe`` + ``act``) and
    ``send_time``. ``backups`` and ``planning`` count what the planner did while this
    step's action ran (``action`` seconds from send to observation). ``delivery`` is
    robot send -> learner receipt of the observation (same host only).
    """

    step: int
    episode: int
    latency: float | None
    backups: int
    planning: float
    action: float
    utilisation: float
    delivery: float | None
    updates: int
    reward: float
    log_time: float | None = None
    agent_time: float | None = None
    send_time: float | None = None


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
    """The episode was cut by the env's time limit. (In real time, an episode the
    robot lost -- a new one had to begin -- is recorded with neither flag.)"""
    value_updates: int
    """Cumulative value updates of the agent at the end of the episode."""
    wall_seconds: float
    """Cumulative wall-clock seconds of the loop (all calls that continued it) at the
    end of the episode, without the time spent in callbacks."""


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
    """The env's ``info`` of this step (empty in real time)."""
    interaction: int
    """Number of this interaction in the loop (1-based, cumulative over calls)."""
    episode: int
    """Index of the episode it belongs to."""
    value_updates: int
    """Value updates done by this step's planning: the ``plan`` call after the
    observation (simulation), or the planning while the action ran (real time)."""
    planning_seconds: float
    """Wall-clock seconds of that planning."""
    metrics: StepMetrics | None = None
    """The real-time timing of the interaction (None in simulation)."""


@dataclass(frozen=True)
class LoopState:
    """Where a loop stands between two calls (or when one starts or stops)."""

    seed: int | None
    """Seed of the reset that started the loop (None: unseeded, or a robot)."""
    observation: int | None
    """The observation the next interaction starts from (None: the next interaction
    begins with a reset of the robot)."""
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
    """Hooks into a loop; override the ones you need (each defaults to nothing).

    The same hooks are called by :func:`qorl.training.train` (and
    :class:`qorl.training.TrainingRun`) and by
    :class:`qorl.realtime.learner.RealTimeLearner`. In simulation a step's hooks run
    right after it; in real time they run in the idle time of the *next* action (off
    the decision path), so a step's :class:`Transition` can carry the latency of the
    decision that followed it. ``on_step`` and ``on_episode`` may return ``False`` to
    stop after the current interaction; any other return value (None included)
    continues.
    """

    def on_training_start(self, agent: Agent, env: Any, state: LoopState) -> None:
        """Before the first interaction of a call (``env``: the Gymnasium env or the
        robot; ``state``: where the loop starts)."""

    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        """After each interaction: the agent has observed it (and, in simulation,
        planned)."""
        return None

    def on_episode(self, agent: Agent, record: EpisodeRecord) -> bool | None:
        """After each finished episode (after its last step's ``on_step``)."""
        return None

    def on_training_end(self, agent: Agent, state: LoopState) -> None:
        """After the last interaction of a call (``state``: where it stopped)."""


def callback_list(callbacks: Callback | Sequence[Callback] | None) -> list[Callback]:
    """``callbacks`` as a list, each checked to be a :class:`Callback` (ValueError)."""
    if callbacks is None:
        return []
    items = [callbacks] if isinstance(callbacks, Callback) else list(callbacks)
    for cb in items:
        if not isinstance(cb, Callback):
            raise ValueError(
                f"callbacks must be qorl.training.Callback instances, got {type(cb).__name__}"
            )
    return items


__all__ = [
    "Callback",
    "EpisodeRecord",
    "LoopState",
    "StepMetrics",
    "Transition",
    "callback_list",
]
