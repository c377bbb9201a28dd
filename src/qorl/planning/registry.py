"""Planners by name: what :class:`qorl.agents.model_based.ModelBasedAgent` builds.

``make_planner("ps", model, gamma, theta, q_init)`` builds a
:class:`~qorl.planning.prioritized_sweeping.PrioritizedSweeping`, ``"vi"`` a
:class:`~qorl.planning.value_iteration.ValueIteration`. A new planner (one whose
backups carry an exploration bonus, say) is a :class:`~qorl.planning.base.Planner`
with the same constructor signature, listed in :data:`PLANNERS`; agents build it by
its name and never test its class.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy.typing as npt

from qorl.model.tabular import TabularModel
from qorl.planning import DEFAULT_Q_INIT
from qorl.planning.base import Planner
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.planning.value_iteration import ValueIteration

#: How a planner is built: ``(model, gamma, theta, q_init) -> Planner``.
PlannerFactory = Callable[[TabularModel, float, float, "float | npt.ArrayLike"], Planner]

#: The planners by name, in the order the agents list them.
PLANNERS: dict[str, PlannerFactory] = {"vi": ValueIteration, "ps": PrioritizedSweeping}


def check_planner_name(name: object) -> str:
    """``name`` if it names a planner of :data:`PLANNERS`, else a ValueError."""
    if not isinstance(name, str) or name not in PLANNERS:
        raise ValueError(f"planner must be one of {tuple(PLANNERS)}, got {name!r}")
    return name


def make_planner(
    name: str,
    model: TabularModel,
    gamma: float,
    theta: float,
    q_init: float | npt.ArrayLike = DEFAULT_Q_INIT,
) -> Planner:
    """The planner called ``name`` on ``model`` (ValueError for an unknown name)."""
    return PLANNERS[check_planner_name(name)](model, gamma, theta, q_init)
