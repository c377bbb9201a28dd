"""TensorBoard scalars from either loop: one callback for :func:`qorl.training.train`
and for the real-time learner, written with tensorboardX (the optional extra
``qorl[tensorboard]``).

Why tensorboardX: it writes TensorBoard's event files with numpy and protobuf only
(no TensorFlow, no PyTorch), it is small and maintained, and its ``SummaryWriter`` has
the same ``add_scalar`` API as ``torch.utils.tensorboard``. TensorBoard's own
framework-free ``tensorboard.summary.Writer`` is marked experimental and comes with
the whole TensorBoard server. Nothing in the core imports this module.

Tags written by :class:`TensorBoardCallback` (x axis: the loop's interaction count):

* ``episode/return``, ``episode/length``: each finished episode's sum of the env's
  rewards and its number of actions;
* ``train/value_updates``: the agent's cumulative value updates, every ``log_every``
  interactions; ``train/updates_per_step`` and ``train/planning_ms_per_step``: the
  mean value updates and wall-clock milliseconds of ``plan`` per interaction over
  those ``log_every`` interactions;
* ``eval/mean_return``, ``eval/std_return``, ``eval/mean_length``,
  ``eval/success_rate``, ``eval/exact_return``: a :func:`qorl.evaluate` summary, every
  ``eval_every`` interactions on ``eval_env`` or through
  :meth:`~TensorBoardCallback.log_evaluation` (a value the env cannot give, such as a
  success rate without ``is_success``, is left out).

In the real-time learner (``qorl learn --tensorboard DIR``), where each transition
carries its :class:`~qorl.loop.steps.StepMetrics`, the same callback writes
``episode/*``, ``train/value_updates``, ``realtime/latency_ms``,
``realtime/backups_per_action``, ``realtime/planning_ms`` and
``realtime/idle_utilisation`` for every interaction instead of the ``train/*`` windows
(x axis: the log's step index, from 0).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym

from qorl.agents.base import Agent
from qorl.evaluation import EvaluationSummary, evaluate
from qorl.loop.steps import Callback, EpisodeRecord, LoopState, Transition

#: How to install what this module needs.
INSTALL_HINT = "pip install 'qorl[tensorboard]'"


class MissingExtraError(ImportError):
    """The optional package behind TensorBoard logging (tensorboardX) is not installed."""


def summary_writer(log_dir: str | Path) -> Any:
    """A ``tensorboardX.SummaryWriter`` writing event files into ``log_dir``.

    Raises :class:`MissingExtraError` (one line) when tensorboardX is not installed.
    """
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        raise MissingExtraError(
            f"TensorBoard logging needs the optional package tensorboardX: {INSTALL_HINT}"
        ) from None
    Path(log_dir).mkdir(parents=True, exist_ok=True)
    return SummaryWriter(logdir=str(log_dir))


def require_writer() -> None:
    """Raise :class:`MissingExtraError` now if TensorBoard logging cannot work."""
    try:
        import tensorboardX  # noqa: F401
    except ImportError:
        raise MissingExtraError(
            f"TensorBoard logging needs the optional package tensorboardX: {INSTALL_HINT}"
        ) from None


def _check_every(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return value


class TensorBoardCallback(Callback):
    """A callback of either loop that writes TensorBoard scalars (see the module docstring).

    Parameters
    ----------
    log_dir:
        Folder of the event file (created if needed); one folder per run.
    log_every:
        Interactions per window of the ``train/*`` scalars (default 100; simulation).
    eval_env, eval_every, eval_episodes, eval_seed:
        With an ``eval_env`` (a separate env: evaluating on the training env would
        interrupt its episode) and ``eval_every > 0``, the greedy policy is evaluated
        with ``qorl.evaluate(agent, eval_env, episodes=eval_episodes, seed=eval_seed)``
        every ``eval_every`` interactions and written as ``eval/*``. The evaluation's
        time is callback time: it does not count in the episodes' ``wall_seconds``.

    Use it as a context manager, or call :meth:`close` at the end.
    """

    def __init__(
        self,
        log_dir: str | Path,
        *,
        log_every: int = 100,
        eval_env: gym.Env[Any, Any] | None = None,
        eval_every: int = 0,
        eval_episodes: int = 10,
        eval_seed: int = 0,
    ) -> None:
        self.log_every = _check_every("log_every", log_every, 1)
        self.eval_every = _check_every("eval_every", eval_every, 0)
        self.eval_episodes = _check_every("eval_episodes", eval_episodes, 1)
        self.eval_seed = _check_every("eval_seed", eval_seed, 0)
        if self.eval_every and eval_env is None:
            raise ValueError("eval_every > 0 needs an eval_env (a separate env to evaluate on)")
        self.eval_env = eval_env
        self._window_updates = 0
        self._window_seconds = 0.0
        self._window_steps = 0
        self._last_x: int | None = None
        self.log_dir = Path(log_dir)
        self.writer: Any = summary_writer(self.log_dir)

    # ------------------------------------------------------------------ hooks
    def on_step(self, agent: Agent, transition: Transition) -> bool | None:
        m = transition.metrics
        if m is not None:  # real time: every interaction, at the log's step index
            self._last_x = m.step
            self.log_scalars(
                {
                    "train/value_updates": m.updates,
                    "realtime/latency_ms": None if m.latency is None else 1e3 * m.latency,
                    "realtime/backups_per_action": m.backups,
                    "realtime/planning_ms": 1e3 * m.planning,
                    "realtime/idle_utilisation": m.utilisation,
                },
                m.step,
            )
            return None
        t = self._last_x = transition.interaction
        self._window_updates += transition.value_updates
        self._window_seconds += transition.planning_seconds
        self._window_steps += 1
        if t % self.log_every == 0:
            self._flush_window(agent, t)
        if self.eval_every and t % self.eval_every == 0 and self.eval_env is not None:
            summary = evaluate(
                agent, self.eval_env, episodes=self.eval_episodes, seed=self.eval_seed
            )
            self.log_evaluation(summary, t)
        return None

    def on_episode(self, agent: Agent, record: EpisodeRecord) -> bool | None:
        """Each finished episode's return and length, at its last step."""
        self.log_scalars(
            {"episode/return": record.total_reward, "episode/length": record.actions},
            record.interactions if self._last_x is None else self._last_x,
        )
        return None

    def on_training_end(self, agent: Agent, state: LoopState) -> None:
        if self._window_steps:
            self._flush_window(agent, state.interactions)
        self.flush()

    def _flush_window(self, agent: Agent, step: int) -> None:
        n = self._window_steps
        self.log_scalars(
            {
                "train/value_updates": agent.updates,
                "train/updates_per_step": self._window_updates / n,
                "train/planning_ms_per_step": 1e3 * self._window_seconds / n,
            },
            step,
        )
        self._window_updates, self._window_seconds, self._window_steps = 0, 0.0, 0

    # ------------------------------------------------------------------ writing
    def log_scalars(self, values: Mapping[str, float | int | None], step: int) -> None:
        """Write each value that is not None under its tag at ``step``."""
        for tag, value in values.items():
            if value is not None:
                self.writer.add_scalar(tag, float(value), int(step))

    def log_evaluation(self, summary: EvaluationSummary, step: int, prefix: str = "eval") -> None:
        """Write a :func:`qorl.evaluate` summary as ``prefix/mean_return`` etc."""
        self.log_scalars(
            {
                f"{prefix}/mean_return": summary.mean_return,
                f"{prefix}/std_return": summary.std_return,
                f"{prefix}/mean_length": summary.mean_length,
                f"{prefix}/success_rate": summary.success_rate,
                f"{prefix}/exact_return": summary.exact_return,
            },
            step,
        )

    def flush(self) -> None:
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        """Flush and close the event file (idempotent)."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None

    def __enter__(self) -> TensorBoardCallback:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
