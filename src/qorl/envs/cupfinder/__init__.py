"""qorl.envs.cupfinder: the paper's robot task as the Gymnasium env ``qorl/CupFinder-v0``.

Parameters (:class:`CupFinderParams`), the observation codec (:mod:`.codec`:
:func:`encode`, :func:`decode`, :func:`potential`, :func:`potential_table`,
:class:`TaskSpec` / :func:`task_spec`), the env
(:class:`CupFinderEnv`), reference controllers and :func:`evaluate_policy`.
"""

from qorl.envs.cupfinder.codec import (
    ACTION_NAMES,
    N_ACTIONS,
    N_STATES,
    NOT_SEEN,
    TaskSpec,
    decode,
    encode,
    potential,
    potential_table,
    task_spec,
)
from qorl.envs.cupfinder.controllers import RandomController, ScriptedController
from qorl.envs.cupfinder.env import CupFinderEnv
from qorl.envs.cupfinder.evaluation import EvaluationResult, evaluate_policy
from qorl.envs.cupfinder.layout import Layout, sample_layout
from qorl.envs.cupfinder.params import CupFinderParams

__all__ = [
    "ACTION_NAMES",
    "N_ACTIONS",
    "N_STATES",
    "NOT_SEEN",
    "TaskSpec",
    "CupFinderEnv",
    "CupFinderParams",
    "EvaluationResult",
    "Layout",
    "RandomController",
    "ScriptedController",
    "decode",
    "encode",
    "evaluate_policy",
    "potential",
    "potential_table",
    "sample_layout",
    "task_spec",
]
