"""The quasi-online real-time loop: plan in the robot's idle time, decide the moment it reports.

This is the paper's Algorithm 1 against a real clock (Sect. III; "parallel anytime
Prioritized Sweeping ... using all idle time"), a thin driver of the loop core
(:class:`qorl.loop.core.LoopCore`) whose executor is the robot link and the log:

    loop
      a <- agent.act(s)                         # exploration; PS promotes (s, a)
      log.begin_step(k, s, a)  (commit)         # intent: what the robot may be doing
      robot.send_action(k, a)                   # the robot moves for ~0.4 s
      ... idle time: hooks of step k-1, book-keeping ...
      while robot.poll(0) is None:              # idle time:
          agent.plan(deadline=now + slice)      #   anytime planning in short slices
      log.complete_step(k, r, s2)  (commit)     # durable before anything uses it
      agent.observe(s, a, r, s2, terminated)    # model update (+ PS priorities)
      s <- s2

Per interaction it records the **decision latency** (observation received -> next
action sent, ``time.perf_counter``), the **backups** done while the action ran, and the
**idle-time utilisation** (time inside ``plan`` / time from send to observation), as a
:class:`~qorl.loop.steps.StepMetrics` on each step's
:class:`~qorl.loop.steps.Transition`. Callbacks (:class:`qorl.loop.steps.Callback`,
the same as :func:`qorl.training.train` takes: the metrics file, the progress display,
TensorBoard) run in the idle time of the next action, off the decision path; the run's
:class:`~qorl.loop.callbacks.RunSummary` is one of them.

Resume (:func:`resume_agent`): load the newest checkpoint that loads and matches its
checksum (or build a fresh agent), replay the logged interactions and voided intents
after it, then reconcile with the robot: a pending intent is re-sent with the same
step (the robot answers from its cache or executes it), or voided if the robot cannot
know it (it restarted); a robot that executed steps the log does not hold stops the
run with :class:`LostSteps`.

Faults of the robot never loop: an act that fails because the robot has no episode
(``needs_reset``) is voided and the episode is restarted, with a backoff after the
first failure (the idle time is used for planning);
:attr:`RealTimeConfig.max_failed_acts` such failures in a row end the run with
:class:`~qorl.realtime.robot.RobotUnusable`. An observation under another ``boot``
than its episode's (:class:`~qorl.realtime.robot.RobotBootChanged`) is never used:
it ends the run, the intent stays pending, and ``--resume`` sorts it out with the
robot's ``welcome``.

Memory stays flat over any run length: the summary keeps running totals and a
fixed-size latency histogram, and the metrics file is rotated
(:class:`~qorl.loop.callbacks.MetricsLog`).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from qorl.agents.base import Agent
from qorl.loop.callbacks import LatencyHistogram, MetricsLog, RunSummary
from qorl.loop.core import NO_INFO, LoopCore, Outcome, PendingStep, plan_until
from qorl.loop.steps import Callback, LoopState, StepMetrics, callback_list
from qorl.realtime.experience_log import (
    Checkpoint,
    ExperienceLog,
    ExperienceLogError,
    Intent,
    file_sha256,
)
from qorl.realtime.robot import (
    Robot,
    RobotNeedsReset,
    RobotUnusable,
    StepResult,
)


class LostSteps(RuntimeError):
    """The robot executed steps of this run that the log does not hold."""


@dataclass(frozen=True)
class RealTimeConfig:
    """Settings of the real-time loop.

    Attributes:
        interactions: stop when the log holds this many completed interactions.
        plan_slice: seconds per ``plan(deadline=...)`` call between two polls of the
            robot; bounds how late an arrived observation is noticed.
        checkpoint_every: save the agent every this many interactions.
        keep_checkpoints: how many checkpoints to keep on disk.
        max_backups_per_action: cap on backups while one action runs (None: use all
            idle time, the paper's anytime mode).
        resume_plan_budget: backups per replayed interaction after a resume (capped
            by ``resume_plan_seconds``), to propagate the replayed experience into Q.
        resume_plan_seconds: time limit of that catch-up planning.
        manage_gc: keep Python's cyclic garbage collector off the decision path: it
            is frozen and disabled during ``run`` and collected in idle time every
            ``gc_every`` interactions (a collection can otherwise land between an
            observation and the next action and cost milliseconds).
        gc_every: interactions between two idle-time collections.
        max_failed_acts: acts in a row that may fail because the robot has no episode
            for them (``needs_reset``), each followed by a reset, before the robot
            counts as unusable and the run stops.
        failure_backoff: wait before the reset after the second failed act in a row
            (seconds, doubling with each further one; the first failure, e.g. after a
            robot restart, resets at once). The wait is used for planning.
    """

    interactions: int
    plan_slice: float = 0.0005
    checkpoint_every: int = 100
    keep_checkpoints: int = 2
    max_backups_per_action: int | None = None
    resume_plan_budget: int = 2000
    resume_plan_seconds: float = 5.0
    manage_gc: bool = True
    gc_every: int = 100
    max_failed_acts: int = 5
    failure_backoff: float = 0.1

    def __post_init__(self) -> None:
        if (
            isinstance(self.interactions, bool)
            or not isinstance(self.interactions, int)
            or self.interactions < 0
        ):
            raise ValueError(f"interactions must be an int >= 0, got {self.interactions!r}")
        if not (isinstance(self.plan_slice, (int, float)) and 0 < self.plan_slice <= 1):
            raise ValueError(f"plan_slice must be in (0, 1] seconds, got {self.plan_slice!r}")
        if (
            isinstance(self.checkpoint_every, bool)
            or not isinstance(self.checkpoint_every, int)
            or self.checkpoint_every < 1
        ):
            raise ValueError(f"checkpoint_every must be an int >= 1, got {self.checkpoint_every!r}")
        if not isinstance(self.keep_checkpoints, int) or self.keep_checkpoints < 1:
            raise ValueError(f"keep_checkpoints must be an int >= 1, got {self.keep_checkpoints!r}")
        if self.max_backups_per_action is not None and (
            not isinstance(self.max_backups_per_action, int) or self.max_backups_per_action < 0
        ):
            raise ValueError(
                "max_backups_per_action must be None or an int >= 0, got "
                f"{self.max_backups_per_action!r}"
            )
        if (
            isinstance(self.max_failed_acts, bool)
            or not isinstance(self.max_failed_acts, int)
            or self.max_failed_acts < 1
        ):
            raise ValueError(f"max_failed_acts must be an int >= 1, got {self.max_failed_acts!r}")
        if not (isinstance(self.failure_backoff, (int, float)) and 0 <= self.failure_backoff <= 60):
            raise ValueError(
                f"failure_backoff must be in [0, 60] seconds, got {self.failure_backoff!r}"
            )


class _RobotLink:
    """The loop core's executor in real time: the intent is committed to the log, the
    action sent; the outcome is committed when it arrives. It keeps the clock marks
    that split the decision latency."""

    def __init__(self, learner: RealTimeLearner) -> None:
        self.learner = learner
        self.robot = learner.robot
        self.log = learner.log
        self.step = 0
        self.resending = False
        #: the last decision followed directly from the last observation
        self.chained = False
        self.t_acted = self.t_intent = self.sent = self.t_logged = 0.0
        self.action_seconds = 0.0
        self.result: StepResult | None = None

    def execute(self, state: int, action: int) -> None:
        clock = time.perf_counter
        self.t_acted = clock()
        if self.resending:  # the intent is in the log already
            self.resending = False
            self.t_intent = self.t_acted
        else:
            learner = self.learner
            self.log.begin_step(
                self.step,
                learner._episode,
                state,
                action,
                boot=learner._robot_ctx[0],
                robot_episode=learner._robot_ctx[1],
            )
            self.t_intent = clock()
        self.robot.send_action(self.step, action)
        self.sent = clock()

    def poll(self, timeout: float) -> Outcome | None:
        result = self.robot.poll(timeout)
        if result is None:
            return None
        self.log.complete_step(
            self.step, result.reward, result.obs, result.terminated, result.truncated
        )
        self.t_logged = time.perf_counter()
        self.result = result
        self.action_seconds = result.received - self.sent
        return Outcome(result.obs, result.reward, result.terminated, result.truncated, NO_INFO)


class RealTimeLearner:
    """Drive ``agent`` on ``robot`` in real time, logging every interaction to ``log``.

    Args:
        robot: an asynchronous :class:`~qorl.realtime.robot.Robot`.
        agent: a :class:`qorl.agents.base.Agent` (already rebuilt from the log if
            resuming, see :func:`resume_agent`).
        log: the run's :class:`~qorl.realtime.experience_log.ExperienceLog`.
        config: loop settings.
        callbacks: :class:`qorl.loop.steps.Callback` hooks, called in the idle time;
            each step's transition carries its :class:`~qorl.loop.steps.StepMetrics`.
            The run's :class:`~qorl.loop.callbacks.RunSummary` (``self.summary``) is
            called first.
        say: receives one-line notices (resend, voided step, new episode).
    """

    def __init__(
        self,
        robot: Robot,
        agent: Agent,
        log: ExperienceLog,
        config: RealTimeConfig,
        *,
        callbacks: Callback | Sequence[Callback] | None = None,
        say: Callable[[str], None] | None = None,
    ) -> None:
        if robot.n_observations != agent.n_states or robot.n_actions != agent.n_actions:
            raise ValueError(
                f"robot has {robot.n_observations} observations and {robot.n_actions} actions, "
                f"agent expects {agent.n_states} and {agent.n_actions}"
            )
        self.robot = robot
        self.agent = agent
        self.log = log
        self.config = config
        self._say = say or (lambda text: None)
        self.summary = RunSummary()
        self._episode = -1
        self._robot_ctx: tuple[str, int] = ("", 0)
        self._last_ckpt = 0
        self._link = _RobotLink(self)
        self._core = LoopCore(
            agent,
            self._link,
            [self.summary, *callback_list(callbacks)],
            plan_after_observe=False,
            plan_slice=config.plan_slice,
            max_backups=config.max_backups_per_action,
            measure=self._measure,
            on_idle=self._book_keeping,
        )

    # ------------------------------------------------------------------ idle time
    def _book_keeping(self) -> None:
        """What the idle time does before planning: nothing here influences the choice."""
        log, cfg, step = self.log, self.config, self._link.step
        if step % 500 == 0:
            log.maintain()  # WAL checkpoint (fsyncs), off the decision path
        if cfg.manage_gc and step % cfg.gc_every == 0:
            gc.collect()
        if step - self._last_ckpt >= cfg.checkpoint_every:
            log.save_checkpoint(self.agent, step, acted=True)  # observed < step, acted for step
            log.prune_checkpoints(cfg.keep_checkpoints)
            self._last_ckpt = step

    def _measure(self, pending: PendingStep, followed: bool) -> StepMetrics:
        """The metrics of ``pending``, the step whose hooks run in this idle time
        (``followed``: the next action has been sent)."""
        link, core = self._link, self._core
        assert link.result is not None
        result = link.result
        if followed and link.chained:
            received = result.received
            latency: float | None = link.sent - received
            log_s: float | None = (link.t_logged - received) + (link.t_intent - link.t_acted)
            agent_s: float | None = (core.t_observed - link.t_logged) + (
                link.t_acted - core.t_observed
            )
            send_s: float | None = link.sent - link.t_intent
        else:
            latency = log_s = agent_s = send_s = None
        action_s = link.action_seconds
        planning = pending.planning
        return StepMetrics(
            pending.interaction - 1,
            pending.episode,
            latency,
            pending.backups,
            planning,
            action_s,
            planning / action_s if action_s > 0 else 0.0,
            None if result.robot_sent is None else result.received - result.robot_sent,
            int(self.agent.updates),
            result.reward,
            log_s,
            agent_s,
            send_s,
        )

    def _plan_for(self, seconds: float) -> None:
        """Use ``seconds`` of waiting (a backoff) for planning, then sleep the rest."""
        end = time.perf_counter() + seconds
        while (now := time.perf_counter()) < end:
            if self.agent.plan(deadline=min(end, now + 0.01)) == 0:
                time.sleep(max(0.0, end - time.perf_counter()))
                return

    def _reset(self) -> int:
        self.robot.start_reset()
        result, backups, _ = plan_until(
            self.agent,
            self.robot.poll,
            plan_slice=self.config.plan_slice,
            max_backups=self.config.max_backups_per_action,
        )
        self.summary.backups += backups
        self._episode += 1
        self._core.new_episode(self._episode)
        self._robot_ctx = (result.boot, result.episode)
        self._link.chained = False
        return result.obs

    # ------------------------------------------------------------------ the loop
    def run(self) -> RunSummary:
        """Run until the log holds ``config.interactions`` completed interactions."""
        if not self.config.manage_gc:
            return self._run()
        was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()  # long-lived objects leave the collected generations
        gc.disable()
        try:
            return self._run()
        finally:
            gc.unfreeze()
            if was_enabled:
                gc.enable()

    def _failed_act(self, step: int, exc: Exception, failures: int) -> None:
        """An act the robot could not use: void it, then back off or give up."""
        log, cfg = self.log, self.config
        log.void_step(step, str(exc))
        self.summary.voided += 1
        if failures >= cfg.max_failed_acts:
            raise RobotUnusable(
                f"{exc}; that is {failures} failed acts in a row, with a new episode before "
                "each retry: the robot cannot keep an episode going (is it stuck, or "
                "restarting?)"
            )
        if failures == 1:
            self._say(f"robot lost step {step} ({exc}); starting a new episode")
            return
        wait = cfg.failure_backoff * 2 ** (failures - 2)
        self._say(
            f"act step {step} failed again ({failures} in a row; {exc}); "
            f"new episode in {wait:.1f} s"
        )
        self._plan_for(wait)

    def _run(self) -> RunSummary:
        log, robot, agent, cfg = self.log, self.robot, self.agent, self.config
        core, link, summary = self._core, self._link, self.summary
        robot.run_id = log.run_id()
        state, resend, self._episode = self._reconcile()
        step = log.next_step()
        self._last_ckpt = max([c.step for c in log.checkpoints()], default=0)
        completed = log.count()
        failures = 0  # acts in a row the robot could not use
        core.start(robot, LoopState(None, state, step, self._episode, 0, 0.0, 0.0))
        while completed < cfg.interactions and not core.stop:
            action: int | None = None
            if resend is not None:
                step, action, state = resend.step, resend.a, resend.s
                resend = None
                link.resending, link.chained = True, False
            elif state is None:
                state = self._reset()
            core.interaction = link.step = step
            try:
                outcome, _ = core.step(state, action)
            except RobotNeedsReset as exc:
                failures += 1
                self._failed_act(step, exc, failures)
                state, link.chained = None, False
                continue
            failures = 0
            result = link.result
            assert result is not None
            self._robot_ctx = (result.boot, result.episode)
            completed += 1
            if outcome.terminated or outcome.truncated:
                state, link.chained = None, False
            else:
                state, link.chained = outcome.obs, True
            step += 1
        core.flush()
        log.save_checkpoint(agent, step, acted=False)
        log.prune_checkpoints(cfg.keep_checkpoints)
        summary.total_interactions = log.count()
        summary.updates = int(agent.updates)
        summary.resent = int(getattr(robot, "resent", 0))
        summary.ignored = int(getattr(robot, "ignored", 0))
        summary.robot_restarts = int(getattr(robot, "restarts", 0))
        summary.bad_replies = int(getattr(robot, "bad_replies", 0))
        core.end(core.state(state, None))
        return summary

    # ------------------------------------------------------------------ resume
    def _check_lost_steps(self, status: Any, intent: Intent | None) -> None:
        """Stop if the robot executed steps of this run beyond the end of the log."""
        log = self.log
        if status.last_run != log.run_id() or status.last_step is None:
            return
        first_lost = log.next_step() if intent is None else intent.step
        newest_known = first_lost - 1 if intent is None else intent.step
        if status.last_step <= newest_known:
            return
        lost = (
            f"step {first_lost}"
            if status.last_step == first_lost
            else f"steps {first_lost}..{status.last_step}"
        )
        log.event("lost-steps", first_lost, f"robot's last step {status.last_step}")
        raise LostSteps(
            f"{lost} of this run were lost from the log {str(log.path)!r}: the robot executed "
            f"them (its last step is {status.last_step}), but the log ends at step "
            f"{first_lost - 1} (was the log's -wal file deleted, or a backup restored?). "
            f"Restore {str(log.directory)!r} from a backup; or restart the robot (it then "
            f"forgets this run) and --resume to continue at step {first_lost} without them; "
            "or start a new run with another --log"
        )

    def _reconcile(self) -> tuple[int | None, Intent | None, int]:
        """Decide how to continue with the robot: (state, intent to re-send, episode)."""
        log = self.log
        intent = log.intent()
        last = log.last_completed()
        episode = max(intent.episode if intent else -1, last.episode if last else -1)
        if intent is None and last is None and log.void_count() == 0:
            return None, None, episode
        status = self.robot.status()
        self._check_lost_steps(status, intent)
        if intent is not None:
            same = status.boot == intent.boot and status.last_run in (None, log.run_id())
            cached = same and status.last_run == log.run_id() and status.last_step == intent.step
            runnable = (
                same
                and status.episode_active
                and status.episode == intent.robot_episode
                and status.obs == intent.s
                and (
                    status.last_run != log.run_id()
                    or status.last_step is None
                    or status.last_step < intent.step
                )
            )
            if cached or runnable:
                self._say(f"re-sending the pending action of step {intent.step}")
                log.event(
                    "resend", intent.step, f"robot boot {status.boot}, last step {status.last_step}"
                )
                self._robot_ctx = (intent.boot, intent.robot_episode)
                return intent.s, intent, episode
            reason = (
                f"robot (boot {status.boot}, episode {status.episode}, last step "
                f"{status.last_step}) cannot be executing step {intent.step} "
                f"(chosen with robot boot {intent.boot}, episode {intent.robot_episode})"
            )
            log.void_step(intent.step, reason)
            self.summary.voided += 1
            self._say(f"voided pending step {intent.step}: {reason}")
            return None, None, episode
        if last is None or last.terminated or last.truncated:
            return None, None, episode
        if (
            status.boot == last.boot
            and status.episode_active
            and status.episode == last.robot_episode
            and status.last_run == log.run_id()
            and status.last_step == last.step
            and status.obs == last.s2
        ):
            self._say(f"continuing episode {episode} from observation {last.s2}")
            self._robot_ctx = (last.boot, last.robot_episode)
            return last.s2, None, episode
        log.event(
            "new-episode",
            last.step + 1,
            f"robot (boot {status.boot}, episode {status.episode}, last step {status.last_step}) "
            f"does not continue step {last.step}",
        )
        self._say("the robot does not continue the logged episode; starting a new one")
        return None, None, episode


def replay_into(agent: Agent, log: ExperienceLog, checkpoint: Checkpoint | None) -> int:
    """Feed the log's interactions after ``checkpoint`` into ``agent``; return how many.

    The checkpointed agent has observed every interaction before ``checkpoint.step``
    (and, if ``checkpoint.acted``, chosen that step's action) and recorded the first
    ``checkpoint.voids`` voided intents; None means a fresh agent. The later history
    is replayed in the order it happened: a voided intent of step k was chosen before
    the action that completed step k (the step index is reused after a void), so each
    step's voids are recorded first (:meth:`qorl.agents.base.Agent.record_action`),
    then the completed row is recorded as a taken action and observed. Visit counts,
    recency, the step counter, the model and the priority queue are rebuilt. A pending
    intent is recorded as taken too: it will be re-sent.
    """
    start = 0 if checkpoint is None else checkpoint.step
    acted_through = start if checkpoint is not None and checkpoint.acted else start - 1
    voids = log.voids(after=0 if checkpoint is None else checkpoint.voids)
    v = 0
    n = 0
    for exp in log.experiences(start):
        while v < len(voids) and voids[v].step <= exp.step:
            agent.record_action(voids[v].s, voids[v].a)
            v += 1
        if exp.step > acted_through:
            agent.record_action(exp.s, exp.a)
        agent.observe(exp.s, exp.a, exp.r, exp.s2, exp.terminated)
        n += 1
    for void in voids[v:]:
        agent.record_action(void.s, void.a)
    intent = log.intent()
    if intent is not None and intent.step > acted_through:
        agent.record_action(intent.s, intent.a)
    return n


def load_checkpoint(ckpt: Checkpoint, load: Callable[[Path], Agent], n_states: int | None) -> Agent:
    """Load ``ckpt`` with ``load`` after checking its checksum; ValueError if it is
    missing, damaged or of another size."""
    path = ckpt.path
    if not path.is_file():
        raise ValueError(f"{path} is missing")
    if ckpt.sha256 is not None and file_sha256(path) != ckpt.sha256:
        raise ValueError(f"{path} does not match its checksum (the file is damaged)")
    agent = load(path)
    if n_states is not None and getattr(agent, "n_states", n_states) != n_states:
        raise ValueError(f"{path} holds an agent with {agent.n_states} states, not {n_states}")
    return agent


def resume_agent(
    log: ExperienceLog,
    make: Callable[[], Agent],
    load: Callable[[Path], Agent],
    *,
    say: Callable[[str], None] | None = None,
) -> tuple[Agent, int, Checkpoint | None]:
    """Rebuild the agent of a run from its log: ``(agent, replayed, checkpoint)``.

    Loads the newest checkpoint that loads and matches its checksum with ``load``,
    falling back to older ones (each refusal is passed to ``say``), or builds a fresh
    agent with ``make`` if none is usable -- the log alone always suffices. Then
    :func:`replay_into` feeds it every logged interaction and voided intent after the
    checkpoint. After this the model (counts, mean rewards, predecessors), visit
    counts, recency and step counter are exactly those of a replay of the whole log
    into a fresh agent, voids included (tested); Q is the checkpoint's Q plus whatever
    the caller's catch-up planning adds (never bit-identical to the crashed run, whose
    planning depended on wall-clock timing), and the random stream continues from the
    checkpoint rather than from the moment of the crash.
    """
    fresh = make()
    n_states = getattr(fresh, "n_states", None)
    agent, chosen = fresh, None
    for ckpt in reversed(log.checkpoints()):
        try:
            agent, chosen = load_checkpoint(ckpt, load, n_states), ckpt
            break
        except Exception as exc:  # any failure to load means: use an older one
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            if say is not None:
                say(
                    f"checkpoint at step {ckpt.step} cannot be used ({reason}); "
                    "falling back to the previous one"
                )
            log.event("bad-checkpoint", ckpt.step, reason)
    if chosen is None and log.checkpoints() and say is not None:
        say("no checkpoint can be used; rebuilding the agent from the whole log")
    replayed = replay_into(agent, log, chosen)
    return agent, replayed, chosen


def warm_up(make: Callable[[], Agent], n_states: int, n_actions: int) -> None:
    """Exercise a throw-away agent from ``make`` so every numba kernel is compiled or
    loaded from its cache before the first real decision (the first call of a kernel
    can take milliseconds)."""
    scratch = make()
    state = 0
    for k in range(3 * n_actions):
        action = scratch.act(state)
        nxt = (state + 1 + k) % n_states
        scratch.observe(state, action, -1.0 if k % 3 == 0 else 0.0, nxt, k == 3 * n_actions - 1)
        scratch.plan(max_updates=50)
        scratch.plan(deadline=time.perf_counter() + 1e-4)
        state = nxt
    scratch.greedy_action(0)


def open_metrics(directory: Path, *, say: Callable[[str], None] | None = None) -> MetricsLog:
    """The run's rotated metrics file (append mode, one JSON object per line)."""
    try:
        return MetricsLog(directory, say=say)
    except OSError as exc:
        raise ExperienceLogError(
            f"cannot open {str(Path(directory) / 'metrics.jsonl')!r}: {exc.strerror or exc}"
        ) from None


__all__ = [
    "LatencyHistogram",
    "LostSteps",
    "MetricsLog",
    "RealTimeConfig",
    "RealTimeLearner",
    "RunSummary",
    "StepMetrics",
    "load_checkpoint",
    "open_metrics",
    "replay_into",
    "resume_agent",
    "warm_up",
]
