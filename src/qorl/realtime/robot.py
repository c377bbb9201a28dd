"""The asynchronous robot interface: the contract every robot the learner drives keeps.

A real robot executes an action for about 0.4 s (the paper's figure) and then reports
what its sensors read. The learner must not block meanwhile: it plans in that idle
time. So the interface is split in two halves:

    robot.send_action(step, a)        # returns at once; the robot is now moving
    while (result := robot.poll(0)) is None:
        agent.plan(deadline=...)      # use the idle time
    result.obs, result.reward, result.terminated, result.truncated

Contract (every implementation: :class:`qorl.realtime.simulated_robot.SimulatedRobot`
in-process, and :class:`qorl.realtime.zmq_robot.RemoteRobot` over the wire protocol)
----------------------------------------------------------------------------------
* ``n_observations`` / ``n_actions`` / ``action_time``: sizes and the nominal wall
  time of one action (seconds).
* ``status()``: the robot's :class:`~qorl.realtime.protocol.Welcome` (last executed
  step, whether an episode is active, current observation).
* ``start_reset(seed=None)``: ask for a new episode; its first observation is then
  returned by ``poll`` as a :class:`StepResult` with ``step=None``.
* ``send_action(step, action)``: start executing ``action`` as interaction ``step``
  (the global, never reused index of a completed interaction). At most one request
  is outstanding; sending another first raises :class:`RobotError`.
* ``poll(timeout=0.0)``: the outstanding request's result if it is ready within
  ``timeout`` seconds, else ``None``. Failures of the outstanding request raise
  :class:`RobotError` subclasses: :class:`RobotNeedsReset` (the robot has no episode
  for this act, e.g. it restarted), :class:`RobotTimeout` (no answer after all
  retries), :class:`RobotRefused` (any other refusal, with the protocol ``code``).
* Idempotency: re-sending ``send_action`` with a step the robot already executed
  returns that step's result without moving again.
* ``close()`` releases resources; robots are context managers.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from qorl.realtime.protocol import CodedError, Observation, Welcome


class RobotError(RuntimeError):
    """A robot request failed (the message names the robot, step and reason)."""


class RobotTimeout(RobotError):
    """The robot did not answer in time, even after the configured retries."""


class RobotNeedsReset(RobotError):
    """The robot has no episode in progress for this act (it restarted or the episode ended)."""


class RobotBootChanged(RobotError):
    """The robot answered an act under another boot id than the episode's: not usable."""


class RobotUnusable(RobotError):
    """The robot cannot keep an episode going: acts keep failing right after resets."""


class RobotRefused(CodedError, RobotError):
    """The robot refused a request; ``code`` is the protocol error code."""


@dataclass(frozen=True)
class StepResult:
    """What the robot reports after an action (or a reset: ``step is None``).

    ``received`` is the learner's ``time.perf_counter()`` when the result became
    available to it; ``robot_sent`` the robot's clock when it sent the result (same
    host only; None if unknown); ``boot`` the robot process's id and ``episode`` the
    robot's own episode index (the learner logs them to reconcile after a crash).
    """

    obs: int
    reward: float
    terminated: bool
    truncated: bool
    step: int | None
    episode: int
    received: float
    robot_sent: float | None = None
    boot: str = ""
    #: the observation's optional ``extras`` (:mod:`qorl.realtime.extras`), never learned from
    extras: dict[str, Any] | None = None

    @classmethod
    def of(cls, reply: Observation, *, robot_sent: float | None = None) -> StepResult:
        """The result reported by the observation ``reply``, received now."""
        return cls(
            reply.obs,
            reply.reward,
            reply.terminated,
            reply.truncated,
            reply.step,
            reply.episode,
            time.perf_counter(),
            robot_sent,
            reply.boot,
            reply.extras,
        )


class Robot(abc.ABC):
    """Abstract asynchronous robot (see the module docstring for the contract)."""

    n_observations: int
    n_actions: int
    action_time: float
    #: The learner's run id, sent with every act (part of the idempotency key).
    run_id: str = ""

    @abc.abstractmethod
    def status(self) -> Welcome: ...

    @abc.abstractmethod
    def start_reset(self, seed: int | None = None) -> None: ...

    @abc.abstractmethod
    def send_action(self, step: int, action: int) -> None: ...

    @abc.abstractmethod
    def poll(self, timeout: float = 0.0) -> StepResult | None: ...

    @property
    @abc.abstractmethod
    def pending(self) -> bool:
        """Whether a request is outstanding (sent, result not yet returned by ``poll``)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (default: nothing)."""

    def wait(self, timeout: float | None = None) -> StepResult:
        """Block until the outstanding request's result arrives (``timeout`` seconds max)."""
        end = None if timeout is None else time.perf_counter() + timeout
        while True:
            remaining = 0.05 if end is None else max(0.0, min(0.05, end - time.perf_counter()))
            result = self.poll(remaining)
            if result is not None:
                return result
            if end is not None and time.perf_counter() >= end:
                raise RobotTimeout(f"no result from the robot within {timeout} s")

    def reset(self, seed: int | None = None, timeout: float | None = None) -> StepResult:
        """Start a new episode and wait for its first observation."""
        self.start_reset(seed)
        return self.wait(timeout)

    def __enter__(self) -> Robot:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
