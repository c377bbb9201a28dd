"""qorl.evaluation: measuring policies, by running them and from a true model.

``monte_carlo`` (:func:`evaluate`, :class:`TablePolicy`, :class:`EvaluationSummary`:
frozen policies run for a number of episodes, one measurement for every caller) and
``exact`` (dynamic programming on a toy-text env's true model: :func:`exact_return`,
the optimal policies and returns). The public names of both are importable from
here, e.g. ``from qorl.evaluation import evaluate, exact_return``.
"""

from qorl.evaluation.exact import (
    GAMMA_GRID,
    StationaryOptimum,
    best_stationary_return,
    discounted_optimal_policy,
    exact_return,
    finite_horizon_optimum,
    has_model,
    model_arrays,
)
from qorl.evaluation.monte_carlo import (
    DEFAULT_MAX_STEPS,
    POLICIES,
    EvaluationEpisode,
    EvaluationSummary,
    Policy,
    TablePolicy,
    TableRollout,
    evaluate,
)

__all__ = [
    "DEFAULT_MAX_STEPS",
    "GAMMA_GRID",
    "POLICIES",
    "EvaluationEpisode",
    "EvaluationSummary",
    "Policy",
    "StationaryOptimum",
    "TablePolicy",
    "TableRollout",
    "best_stationary_return",
    "discounted_optimal_policy",
    "evaluate",
    "exact_return",
    "finite_horizon_optimum",
    "has_model",
    "model_arrays",
]
