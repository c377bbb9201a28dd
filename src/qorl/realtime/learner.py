"""The quasi-online real-time loop: plan in the robot's idle time, decide the moment it reports.

This is the paper's Algorithm 1 against a real clock (Sect. III; "parallel anytime
Prioritized Sweeping ... using all idle time"):

    loop
      a <- agent.act(s)                         # exploration; PS promotes (s, a)
      log.begin_step(k, s, a)  (commit)         # intent: what the robot may be doing
      robot.send_action(k, a)                   # the robot moves for ~0.4 s
      while robot.poll(0) is None:              # idle time:
          agent.plan(deadline=now + slice)      #   anytime planning in short slices
      log.complete_step(k, r, s2)  (commit)     # durable before anything uses it
      agent.observe(s, a, r, s2, terminated)    # model update (+ PS priorities)
      s <- s2

Per interaction it records the **decision latency** (observation received -> next
action sent, ``time.perf_counter``), the **backups** done while the action ran, and the
**idle-time utilisation** (time inside ``plan`` / time from send to observation).
Book-keeping that is not needed to choose the action (metrics file, progress display,
checkpoints) is done after the action is sent, inside the idle time.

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
(:class:`MetricsLog`).
"""

from __future__ import annotations

import gc
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from qorl.agents.base import Agent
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

#: Longest single blocking wait on the robot when the planner has nothing to do (s).
_IDLE_WAIT = 0.05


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


@dataclass(frozen=True)
class StepMetrics:
    """Timing of one interaction (times in seconds).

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


class LatencyHistogram:
    """Decision latencies in fixed log-spaced bins: percentiles to within 0.5 %, in
    constant memory (1 us to 100 s; values outside are clamped into the end bins)."""

    LOW = 1e-6
    HIGH = 100.0
    RATIO = 1.01

    def __init__(self) -> None:
        self._log_ratio = math.log(self.RATIO)
        n_bins = int(math.ceil(math.log(self.HIGH / self.LOW) / self._log_ratio)) + 1
        self.counts = np.zeros(n_bins, dtype=np.int64)
        self.count = 0
        self.max = 0.0

    def add(self, seconds: float) -> None:
        k = int(math.log(max(seconds, self.LOW) / self.LOW) / self._log_ratio)
        self.counts[min(k, self.counts.size - 1)] += 1
        self.count += 1
        self.max = max(self.max, seconds)

    def percentile(self, q: float) -> float | None:
        """The ``q``-th percentile (0..100) in seconds (bin centre), None if empty."""
        if self.count == 0:
            return None
        rank = max(1, int(math.ceil(q / 100.0 * self.count)))
        k = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min(self.LOW * self.RATIO ** (k + 0.5), self.max)


@dataclass
class RunSummary:
    """What a call to :meth:`RealTimeLearner.run` did (running totals: constant memory)."""

    interactions: int = 0
    total_interactions: int = 0
    episodes: int = 0
    targets: int = 0
    updates: int = 0
    backups: int = 0
    voided: int = 0
    resent: int = 0
    ignored: int = 0
    robot_restarts: int = 0
    bad_replies: int = 0
    #: backups done while actions ran (the sum over this run's interactions)
    action_backups: int = 0
    utilisation_sum: float = 0.0
    latency: LatencyHistogram = field(default_factory=LatencyHistogram)

    def percentile_latency(self, q: float) -> float | None:
        return self.latency.percentile(q)

    def describe(self) -> str:
        p50, p99 = self.percentile_latency(50), self.percentile_latency(99)
        lat = (
            "n/a"
            if p50 is None or p99 is None
            else f"p50 {p50 * 1e3:.3f} ms, p99 {p99 * 1e3:.3f} ms"
        )
        bpa = self.action_backups / self.interactions if self.interactions else 0.0
        util = self.utilisation_sum / self.interactions if self.interactions else 0.0
        return (
            f"{self.interactions} interactions this run ({self.total_interactions} in the log), "
            f"{self.episodes} episodes ended, {self.targets} reached the target; "
            f"decision latency {lat}; {bpa:.0f} backups/action, idle-time utilisation {util:.0%}; "
            f"{self.updates} value updates in total; {self.voided} voided intents; "
            f"{self.resent} requests re-sent, {self.ignored} late or duplicate replies ignored, "
            f"{self.bad_replies} bad replies dropped, {self.robot_restarts} robot restarts"
        )


class MetricsLog:
    """``DIR/metrics.jsonl``, one compact JSON object per interaction, rotated.

    When the file exceeds ``max_bytes`` it becomes ``metrics.jsonl.1`` (replacing the
    previous one) and a new file starts, so the metrics of a run of any length take at
    most about ``2 * max_bytes`` on disk. Metrics are best effort: if the file cannot
    be written (a full disk), one notice goes to ``say`` and writing stops; the
    experience log, which the run depends on, reports its own errors.
    """

    def __init__(
        self,
        directory: Path,
        *,
        max_bytes: int = 32 << 20,
        say: Callable[[str], None] | None = None,
    ) -> None:
        if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 1024:
            raise ValueError(f"max_bytes must be an int >= 1024, got {max_bytes!r}")
        self.path = Path(directory) / "metrics.jsonl"
        self.max_bytes = max_bytes
        self._say = say
        self._fh: TextIO | None = open(self.path, "a", encoding="utf-8")
        self._size = self._fh.tell()
        self.rotations = 0

    def write(self, line: str) -> None:
        fh = self._fh
        if fh is None:
            return
        try:
            fh.write(line)
            fh.write("\n")
            fh.flush()
            self._size += len(line) + 1
            if self._size >= self.max_bytes:
                fh.close()
                os.replace(self.path, self.path.with_name(self.path.name + ".1"))
                self._fh = open(self.path, "a", encoding="utf-8")
                self._size = 0
                self.rotations += 1
        except OSError as exc:
            self.close()
            if self._say is not None:
                self._say(
                    f"cannot write {self.path} any more ({exc.strerror or exc}); "
                    "metrics stopped, learning goes on"
                )

    def close(self) -> None:
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:
                pass
            self._fh = None

    def __enter__(self) -> MetricsLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RealTimeLearner:
    """Drive ``agent`` on ``robot`` in real time, logging every interaction to ``log``.

    Args:
        robot: an asynchronous :class:`~qorl.realtime.robot.Robot`.
        agent: a :class:`qorl.agents.base.Agent` (already rebuilt from the log if
            resuming, see :func:`resume_agent`).
        log: the run's :class:`~qorl.realtime.experience_log.ExperienceLog`.
        config: loop settings.
        on_step: called with each :class:`StepMetrics` (in the idle time).
        metrics_file: optional :class:`MetricsLog` (or text stream) receiving one JSON
            line per interaction.
        say: receives one-line notices (resend, voided step, new episode).
    """

    def __init__(
        self,
        robot: Robot,
        agent: Agent,
        log: ExperienceLog,
        config: RealTimeConfig,
        *,
        on_step: Callable[[StepMetrics], None] | None = None,
        metrics_file: MetricsLog | TextIO | None = None,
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
        self.on_step = on_step
        self.metrics_file = metrics_file
        self._say = say or (lambda text: None)
        self.summary = RunSummary()
        self._episode = -1
        self._robot_ctx: tuple[str, int] = ("", 0)

    # ------------------------------------------------------------------ idle time
    def _plan_until_result(self) -> tuple[StepResult, int, float]:
        """Plan in slices until the robot's result arrives; return (result, backups, planning s)."""
        robot, agent, slice_s = self.robot, self.agent, self.config.plan_slice
        cap = self.config.max_backups_per_action
        backups = 0
        planning = 0.0
        clock = time.perf_counter
        while True:
            result = robot.poll(0.0)
            if result is not None:
                return result, backups, planning
            budget = None if cap is None else cap - backups
            if budget is not None and budget <= 0:
                done = 0
            else:
                t0 = clock()
                done = agent.plan(max_updates=budget, deadline=t0 + slice_s)
                if done == 0:
                    # 0 can also mean "the deadline passed before the first chunk" (the
                    # process was preempted); one unbounded backup tells them apart
                    done = agent.plan(max_updates=1)
                planning += clock() - t0
                backups += done
            if done == 0:
                # Nothing to plan (queue empty or budget used) and no new work can appear
                # before the observation: block on the robot, which wakes the moment the
                # observation arrives (fewer wake-ups than polling in slices).
                result = robot.poll(_IDLE_WAIT)
                if result is not None:
                    return result, backups, planning

    def _plan_for(self, seconds: float) -> None:
        """Use ``seconds`` of waiting (a backoff) for planning, then sleep the rest."""
        end = time.perf_counter() + seconds
        while (now := time.perf_counter()) < end:
            if self.agent.plan(deadline=min(end, now + 0.01)) == 0:
                time.sleep(max(0.0, end - time.perf_counter()))
                return

    def _reset(self) -> int:
        self.robot.start_reset()
        result, backups, planning = self._plan_until_result()
        self.summary.backups += backups
        self._episode += 1
        self._robot_ctx = (result.boot, result.episode)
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
        summary = self.summary
        robot.run_id = log.run_id()
        state, resend, self._episode = self._reconcile()
        step = log.next_step()
        last_ckpt = max([c.step for c in log.checkpoints()], default=0)
        completed = log.count()
        failures = 0  # acts in a row the robot could not use
        prev_received: float | None = None
        prev: tuple[Any, ...] | None = (
            None  # the last interaction, turned into metrics in idle time
        )
        t_logged = t_observed = 0.0
        clock = time.perf_counter
        while completed < cfg.interactions:
            if resend is not None:
                step, action, state = resend.step, resend.a, resend.s
                resend = None
                prev_received = None
                t_acted = t_intent = clock()
            else:
                if state is None:
                    state = self._reset()
                    prev_received = None
                action = agent.act(state)
                t_acted = clock()
                log.begin_step(
                    step,
                    self._episode,
                    state,
                    action,
                    boot=self._robot_ctx[0],
                    robot_episode=self._robot_ctx[1],
                )
                t_intent = clock()
            robot.send_action(step, action)
            sent = clock()
            # ---- idle time: book-keeping first, then planning until the result ----
            if prev is not None:
                if prev_received is None:
                    timing: tuple[float | None, ...] = (None, None, None, None)
                else:
                    timing = (
                        sent - prev_received,
                        (t_logged - prev_received) + (t_intent - t_acted),
                        (t_observed - t_logged) + (t_acted - t_observed),
                        sent - t_intent,
                    )
                self._emit(self._metrics(prev, timing))
                prev = None
            if step % 500 == 0:
                log.maintain()  # WAL checkpoint (fsyncs), off the decision path
            if cfg.manage_gc and step % cfg.gc_every == 0:
                gc.collect()
            if step - last_ckpt >= cfg.checkpoint_every:
                log.save_checkpoint(agent, step, acted=True)  # observed < step, acted for step
                log.prune_checkpoints(cfg.keep_checkpoints)
                last_ckpt = step
            try:
                result, backups, planning = self._plan_until_result()
            except RobotNeedsReset as exc:
                failures += 1
                self._failed_act(step, exc, failures)
                state, prev_received = None, None
                continue
            # ---- the observation is here: commit, learn, decide (the latency path) ----
            log.complete_step(step, result.reward, result.obs, result.terminated, result.truncated)
            t_logged = clock()
            agent.observe(state, action, result.reward, result.obs, result.terminated)
            t_observed = clock()
            failures = 0
            prev_received = result.received
            self._robot_ctx = (result.boot, result.episode)
            completed += 1
            prev = (step, self._episode, backups, planning, result.received - sent, result)
            if result.terminated or result.truncated:
                summary.episodes += 1
                summary.targets += int(result.terminated and result.reward > 0)
                state = None
                prev_received = None
            else:
                state = result.obs
            step += 1
        if prev is not None:
            self._emit(self._metrics(prev, (None, None, None, None)))
        log.save_checkpoint(agent, step, acted=False)
        log.prune_checkpoints(cfg.keep_checkpoints)
        summary.total_interactions = log.count()
        summary.updates = int(agent.updates)
        summary.resent = int(getattr(robot, "resent", 0))
        summary.ignored = int(getattr(robot, "ignored", 0))
        summary.robot_restarts = int(getattr(robot, "restarts", 0))
        summary.bad_replies = int(getattr(robot, "bad_replies", 0))
        return summary

    def _metrics(self, prev: tuple[Any, ...], timing: tuple[float | None, ...]) -> StepMetrics:
        step, episode, backups, planning, action_s, result = prev
        latency, log_s, agent_s, send_s = timing
        m = StepMetrics(
            step=step,
            episode=episode,
            latency=latency,
            backups=backups,
            planning=planning,
            action=action_s,
            utilisation=planning / action_s if action_s > 0 else 0.0,
            delivery=None if result.robot_sent is None else result.received - result.robot_sent,
            updates=int(self.agent.updates),
            reward=result.reward,
            log_time=log_s,
            agent_time=agent_s,
            send_time=send_s,
        )
        summary = self.summary
        summary.interactions += 1
        summary.backups += backups
        summary.action_backups += backups
        summary.utilisation_sum += m.utilisation
        if latency is not None:
            summary.latency.add(latency)
        return m

    def _emit(self, metrics: StepMetrics) -> None:
        out = self.metrics_file
        if out is not None:
            line = json.dumps(
                {k: round(v, 9) if isinstance(v, float) else v for k, v in asdict(metrics).items()},
                separators=(",", ":"),
            )
            if isinstance(out, MetricsLog):
                out.write(line)
            else:
                out.write(line + "\n")
                out.flush()
        if self.on_step is not None:
            self.on_step(metrics)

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
