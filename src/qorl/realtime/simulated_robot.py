"""``SimulatedRobot``: a discrete Gymnasium env (default CupFinder) as an in-process robot.

It keeps the contract of :class:`qorl.realtime.robot.Robot` with the command semantics
of the robot side (:class:`qorl.realtime.robot_server.EnvRobot`) and the timing of a
real robot, without a second process or a socket: what the learner's tests and
examples use when the wire is not what they are about.
"""

from __future__ import annotations

import time
from typing import Any

from qorl.realtime.protocol import Observation, ProtocolError, Welcome
from qorl.realtime.robot import Robot, RobotError, RobotNeedsReset, RobotRefused, StepResult
from qorl.realtime.robot_server import EnvRobot, make_cupfinder


class SimulatedRobot(Robot):
    """CupFinder (or any discrete Gymnasium env) in-process, as an asynchronous robot.

    ``send_action`` computes the step at once but releases the result only after
    ``action_time / time_scale`` seconds of wall time, so the learner sees the same
    timing as with a real robot, without a second process. ``reset`` is immediate.

    Args:
        env: an env instance, or a registered id (default ``qorl/CupFinder-v0``).
        action_time: wall time of one action in seconds (paper: about 0.4).
        time_scale: divides ``action_time`` (e.g. 40 -> 10 ms per action for tests).
        seed: seed of the first reset.
    """

    def __init__(
        self,
        env: Any = "qorl/CupFinder-v0",
        *,
        action_time: float = 0.4,
        time_scale: float = 1.0,
        seed: int | None = None,
    ) -> None:
        if not (isinstance(action_time, (int, float)) and action_time >= 0):
            raise ValueError(f"action_time must be a number >= 0, got {action_time!r}")
        if not (isinstance(time_scale, (int, float)) and time_scale > 0):
            raise ValueError(f"time_scale must be a number > 0, got {time_scale!r}")
        if isinstance(env, str):
            env = make_cupfinder(env)
        self._core = EnvRobot(env, seed=seed, action_time=float(action_time))
        self.n_observations = self._core.n_observations
        self.n_actions = self._core.n_actions
        self.action_time = float(action_time)
        self.delay = float(action_time) / float(time_scale)
        self._result: Observation | None = None
        self._due = 0.0
        self._error: ProtocolError | None = None
        self._outstanding = False

    @property
    def pending(self) -> bool:
        return self._outstanding

    def status(self) -> Welcome:
        return self._core.welcome(0)

    def _require_idle(self) -> None:
        if self._outstanding:
            raise RobotError("a request is still outstanding; poll its result first")

    def start_reset(self, seed: int | None = None) -> None:
        self._require_idle()
        self._outstanding = True
        self._error = None
        self._result = self._core.reset(0, seed)
        self._due = time.perf_counter()

    def send_action(self, step: int, action: int) -> None:
        self._require_idle()
        self._outstanding = True
        self._error = None
        self._due = time.perf_counter()
        try:
            cached = self._core.check_act(step, action, self.run_id)
            if cached is None:
                self._result = self._core.act(0, step, action, self.run_id)
                self._due += self.delay
            else:
                self._result = cached
        except ProtocolError as exc:
            self._error = exc

    def poll(self, timeout: float = 0.0) -> StepResult | None:
        if not self._outstanding:
            raise RobotError("poll() without an outstanding request")
        now = time.perf_counter()
        if now < self._due:
            if timeout <= 0 or now + timeout < self._due:
                if timeout > 0:
                    time.sleep(timeout)
                return None
            time.sleep(self._due - now)
        self._outstanding = False
        if self._error is not None:
            err, self._error = self._error, None
            if err.code == "needs_reset":
                raise RobotNeedsReset(str(err))
            raise RobotRefused(err.code, str(err))
        assert self._result is not None
        return StepResult.of(self._result)

    def close(self) -> None:
        self._core.env.close()
