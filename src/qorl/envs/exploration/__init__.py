"""The classic tabular exploration benchmarks, as Gymnasium envs.

| id                     | env                                  | states | actions |
|------------------------|--------------------------------------|--------|---------|
| ``qorl/RiverSwim-v0``  | :class:`~.riverswim.RiverSwimEnv`    | 6      | 2       |
| ``qorl/SixArms-v0``    | :class:`~.sixarms.SixArmsEnv`        | 7      | 6       |
| ``qorl/ResetChain-v0`` | :class:`~.reset_chain.ResetChainEnv` | 50     | 2       |

All three are continuing tasks; the registered ids truncate after 5000 steps, the
length of Strehl & Littman's runs. The true model is ``env.unwrapped.mdp``
(:class:`~._tabular.TabularMDP`), its optimal gain :func:`~._tabular.optimal_gain`.
"""

from __future__ import annotations

from qorl.envs.exploration._tabular import TabularMDP, TabularMDPEnv, optimal_gain
from qorl.envs.exploration.reset_chain import ResetChainEnv, reset_chain_model
from qorl.envs.exploration.riverswim import RiverSwimEnv, riverswim_model
from qorl.envs.exploration.sixarms import SixArmsEnv, sixarms_model

__all__ = [
    "ResetChainEnv",
    "RiverSwimEnv",
    "SixArmsEnv",
    "TabularMDP",
    "TabularMDPEnv",
    "optimal_gain",
    "reset_chain_model",
    "riverswim_model",
    "sixarms_model",
]
