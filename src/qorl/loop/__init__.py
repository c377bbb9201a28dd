"""The loop core: one step vocabulary, one per-step core, one callback protocol.

``steps.py``     Transition, EpisodeRecord, LoopState, StepMetrics, Callback
``core.py``      LoopCore: Algorithm 1's order (act, execute, observe, plan, hooks), once;
                 the Executor protocol (a Gymnasium env, or a robot link); plan_until
``callbacks.py`` RunSummary, MetricsLog (metrics.jsonl), ProgressDisplay: usable in both loops

The simulated loop (:mod:`qorl.training`) and the real-time learner
(:mod:`qorl.realtime.learner`) are thin drivers around :class:`~qorl.loop.core.LoopCore`.
This package imports only the base modules and the agent contract
(:mod:`qorl.agents.base`).
"""

from qorl.loop.core import Executor, LoopCore, Outcome, plan_until
from qorl.loop.steps import Callback, EpisodeRecord, LoopState, StepMetrics, Transition

__all__ = [
    "Callback",
    "EpisodeRecord",
    "Executor",
    "LoopCore",
    "LoopState",
    "Outcome",
    "StepMetrics",
    "Transition",
    "plan_until",
]
