"""The asynchronous robot interface, and CupFinder as an in-process simulated robot.

A real robot executes an action for about 0.4 s (the paper's figure) and then reports
what its sensors read. The learner must not block meanwhile: it plans in that idle
time. So the interface is split in two halves:

    robot.send_action(step, a)        # returns at once; the robot is now moving
    while (result := robot.poll(0)) is None:
        agent.plan(deadline=...)      # use the idle time
    result.obs, result.reward, result.terminated, result.truncated

Contract (every implementation: :class:`SimulatedRobot`, and
:class:`qorl.realtime.zmq_robot.RemoteRobot` over the wire protocol)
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
import secrets
import time
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from qorl.realtime.protocol import Observation, ProtocolError, Welcome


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


class RobotRefused(RobotError):
    """The robot refused a request; ``code`` is the protocol error code."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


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


class EnvRobot:
    """A Gymnasium env with discrete spaces, driven by protocol commands (no timing).

    The command semantics shared by :class:`SimulatedRobot` and the ``serve-sim``
    server: ``reset`` starts an episode (the first reset uses ``seed``, later ones
    continue the env's own generator unless a seed is given); ``act(step, action)``
    executes only when ``step`` is newer than the last executed step and an episode
    is active; the same step again returns the cached result (idempotent retry).
    Refusals raise :class:`~qorl.realtime.protocol.ProtocolError` with the code.

    Args:
        env: the environment (``Discrete`` observation and action spaces).
        seed: seed of the first reset (None: fresh entropy).
        name: the robot's name reported in ``welcome``.
        action_time: nominal wall time of one action, reported in ``welcome``.
    """

    def __init__(
        self,
        env: Any,
        *,
        seed: int | None = None,
        name: str = "cupfinder-sim",
        action_time: float = 0.4,
    ) -> None:
        n_obs = getattr(env.observation_space, "n", None)
        n_act = getattr(env.action_space, "n", None)
        if n_obs is None or n_act is None:
            raise ValueError(
                f"env must have Discrete observation and action spaces, got "
                f"{env.observation_space!r} and {env.action_space!r}"
            )
        if seed is not None and (not isinstance(seed, int) or seed < 0):
            raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
        self.env = env
        self.name = name
        self.n_observations = int(n_obs)
        self.n_actions = int(n_act)
        self.action_time = float(action_time)
        self.boot = secrets.token_hex(8)
        self._first_seed = seed
        self._reset_count = 0
        self.episode = -1
        self.episode_active = False
        self.obs: int | None = None
        self.last_step: int | None = None
        self.last_run: str | None = None
        self._last_action: int | None = None
        self._last_result: Observation | None = None

    def welcome(self, seq: int) -> Welcome:
        return Welcome(
            seq=seq,
            robot=self.name,
            boot=self.boot,
            n_observations=self.n_observations,
            n_actions=self.n_actions,
            action_time=self.action_time,
            last_run=self.last_run,
            last_step=self.last_step,
            episode=None if self.episode < 0 else self.episode,
            episode_active=self.episode_active,
            obs=self.obs,
        )

    def reset(self, seq: int, seed: int | None = None) -> Observation:
        if seed is None and self._reset_count == 0:
            seed = self._first_seed
        obs, _info = self.env.reset(seed=seed)
        self._reset_count += 1
        self.episode += 1
        self.episode_active = True
        self.obs = int(obs)
        return Observation(
            seq=seq,
            boot=self.boot,
            step=None,
            obs=self.obs,
            reward=0.0,
            terminated=False,
            truncated=False,
            episode=self.episode,
        )

    def check_act(self, step: int, action: int, run: str = "") -> Observation | None:
        """Return the cached result if ``(run, step)`` was already executed, None if it may run.

        Raises ProtocolError if the act is refused. Steps are compared only within one
        run: the first act of another run is never stale.
        """
        if not 0 <= action < self.n_actions:
            raise ProtocolError("bad_action", f"action {action} is outside 0..{self.n_actions - 1}")
        same_run = run == self.last_run
        if same_run and self.last_step is not None and step == self.last_step:
            if action != self._last_action:
                raise ProtocolError(
                    "step_conflict",
                    f"step {step} was executed with action {self._last_action}, not {action}",
                )
            return self._last_result
        if same_run and self.last_step is not None and step < self.last_step:
            raise ProtocolError(
                "stale_step", f"step {step} is older than the last executed step {self.last_step}"
            )
        if not self.episode_active:
            raise ProtocolError(
                "needs_reset",
                f"no episode in progress (robot boot {self.boot}, last step "
                f"{self.last_step}); send reset",
            )
        return None

    def act(self, seq: int, step: int, action: int, run: str = "") -> Observation:
        """Execute (or replay) interaction ``step`` of ``run``; see :meth:`check_act`."""
        cached = self.check_act(step, action, run)
        if cached is not None:
            return Observation(**{**cached.__dict__, "seq": seq})
        obs, reward, terminated, truncated, _info = self.env.step(action)
        self.obs = int(obs)
        self.last_step = step
        self.last_run = run
        self._last_action = action
        if terminated or truncated:
            self.episode_active = False
        self._last_result = Observation(
            seq=seq,
            boot=self.boot,
            step=step,
            obs=self.obs,
            reward=float(reward),
            terminated=bool(terminated),
            truncated=bool(truncated),
            episode=self.episode,
        )
        return self._last_result


def make_cupfinder(env_id: str = "qorl/CupFinder-v0") -> Any:
    """Create the CupFinder environment (or another registered discrete env)."""
    import gymnasium

    import qorl.envs  # noqa: F401 - registers qorl/CupFinder-v0

    return gymnasium.make(env_id)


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
        r = self._result
        return StepResult(
            obs=r.obs,
            reward=r.reward,
            terminated=r.terminated,
            truncated=r.truncated,
            step=r.step,
            episode=r.episode,
            received=time.perf_counter(),
            boot=r.boot,
        )

    def close(self) -> None:
        self._core.env.close()
