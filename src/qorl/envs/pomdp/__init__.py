"""Classic small POMDPs whose observation aliases the state, as Gymnasium envs.

Benchmarks of learning memoryless policies (Loch & Singh, ICML 1998): each env shows
the agent only an aliased observation and knows its own model, so the exact value of
any memoryless policy is computed (:meth:`TabularPOMDPEnv.policy_value`). Registered
by :func:`qorl.envs.register_envs` as ``qorl/FourByThree-v0`` and
``qorl/CheeseMaze-v0`` (time limit 100 steps each). ``bench/pomdp.py`` compares the
learners with the best memoryless policy of each.
"""

from __future__ import annotations

from qorl.envs.pomdp.cheese_maze import CheeseMazeEnv
from qorl.envs.pomdp.four_by_three import FourByThreeEnv
from qorl.envs.pomdp.tabular import TabularPOMDPEnv

__all__ = ["CheeseMazeEnv", "FourByThreeEnv", "TabularPOMDPEnv"]
