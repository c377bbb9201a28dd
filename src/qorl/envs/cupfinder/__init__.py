"""qorl.envs.cupfinder: the paper's robot task as the Gymnasium env ``qorl/CupFinder-v0``.

Parameters (:class:`CupFinderParams`), the observation encoding (:func:`encode`,
:func:`decode`, :func:`potential`, :func:`potential_table`), the env
(:class:`CupFinderEnv`), reference controllers and :func:`evaluate_policy`.
"""

from qorl.envs.cupfinder.controllers import RandomController, ScriptedController
from qorl.envs.cupfinder.env import CupFinderEnv
from qorl.envs.cupfinder.evaluation import EvaluationResult, evaluate_policy
from qorl.envs.cupfinder.layout import Layout, sample_layout
from qorl.envs.cupfinder.observation import (
    ACTION_NAMES,
    N_ACTIONS,
    N_STATES,
    NOT_SEEN,
    decode,
    encode,
    potential,
    potential_table,
)
from qorl.envs.cupfinder.params import CupFinderParams

__all__ = [
    "ACTION_NAMES",
    "N_ACTIONS",
    "N_STATES",
    "NOT_SEEN",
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
]
