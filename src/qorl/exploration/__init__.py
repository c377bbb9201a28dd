"""qorl.exploration: action selection (Boltzmann, directed exploration, epsilon-greedy).

Every strategy implements :class:`qorl.exploration.base.Exploration`, the type agents
hold. The exploration layer's defaults live here, once; the strategies, the agents
and :func:`qorl.make_agent` take them from this module.

Two kinds of default: the absolute values a strategy built on its own uses (the
paper experiment's, ``DEFAULT_*``), and the factors of the reward scale S that the
agents' scale-free ``"auto"`` settings use (``*_PER_SCALE``, see
:mod:`qorl.agents.scale_free` and docs/defaults.md).
"""

#: Temperature of the agents' ``tau="auto"`` (model-based agents): tau = 0.02 S, the
#: paper experiment's 0.02 expressed in units of the reward range S. Measured against
#: the paper's absolute value in docs/defaults.md.
TAU_PER_SCALE: float = 0.02

#: Directed exploration's bonus of the model-based agents' ``epsilon="auto"``:
#: epsilon = 0.04 S (the paper's absolute 0.02 was chosen for CupFinder). qorl 0.2.0
#: and 0.3.0 used 0.05 S (best of 0.02, 0.05 and 0.1 S on the tasks of
#: docs/defaults.md); 0.04 S reached more of FrozenLake 8x8, MountainCar and CartPole
#: on 20 held-out seeds (docs/investigations/defaults/epsilon_sweep.py). An agent's
#: ``epsilon_per_scale`` overrides it and is saved with the agent.
EPSILON_PER_SCALE: float = 0.04

#: Boltzmann temperature of a strategy built on its own, and the paper experiment's
#: (the paper gives none). 0.02 comes
#: from a sweep on CupFinder, ``qorl sweep --grid tau=0.01,0.02,0.03,0.05,0.1
#: --runs 5 --interactions 20000``, with the rule fixed beforehand: the most
#: training episodes completed, averaged over the five methods. 0.01 (151.2) and
#: 0.02 (148.3) tied within noise, and larger values were clearly worse (0.05: 126.9,
#: 0.1: 118.7). The tie-break, chosen after seeing the numbers, was the
#: training-curve criterion, met in 23 of 25 runs at 0.02 against 16 at 0.01. The
#: sweep is in docs/experiments.md, "Choosing tau".
DEFAULT_TAU: float = 0.02

#: Directed exploration's bonus scale epsilon (paper: 0.02).
DEFAULT_EPSILON: float = 0.02

#: Directed exploration's stand-in nu for n(s, a) = 0 (paper: 0.1).
DEFAULT_NU: float = 0.1
