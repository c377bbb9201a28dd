"""Create the paper's five learners by name, with the paper's parameters as defaults.

| method       | agent                                                    |
|--------------|----------------------------------------------------------|
| ``q``        | Q-learning, alpha = 0.3, Boltzmann                       |
| ``dyna``     | model + value iteration, Boltzmann                       |
| ``ps``       | model + Prioritized Sweeping (theta = 1e-4), Boltzmann   |
| ``ps+de``    | PS + directed exploration (epsilon = 0.02, nu = 0.1)     |
| ``ps+de+tr`` | PS+DE + transformed reward (needs ``potential``)         |

All use gamma = 0.95 and the same Boltzmann temperature ``tau``.
"""

from __future__ import annotations

from typing import Any

from qorl._types import SeedLike
from qorl.agents.base import Agent
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent
from qorl.shaping.potential import Potential

#: The methods of the paper, in the order of its Fig. 2 (each adds to the previous).
METHODS: tuple[str, ...] = ("q", "dyna", "ps", "ps+de", "ps+de+tr")

#: Boltzmann temperature shared by all methods (the paper gives none). 0.02 comes
#: from a sweep on CupFinder, ``qorl sweep --grid tau=0.01,0.02,0.03,0.05,0.1
#: --runs 5 --interactions 20000``, with the rule fixed beforehand: the most
#: training episodes completed, averaged over the five methods. 0.01 (151.2) and
#: 0.02 (148.3) tied within noise, and larger values were clearly worse (0.05: 126.9,
#: 0.1: 118.7). The tie-break, chosen after seeing the numbers, was the
#: training-curve criterion, met in 23 of 25 runs at 0.02 against 16 at 0.01. The
#: sweep is in docs/experiments.md, "Choosing tau".
DEFAULT_TAU: float = 0.02

_ALIASES: dict[str, str] = {
    "q": "q",
    "q-learning": "q",
    "qlearning": "q",
    "q_learning": "q",
    "dyna": "dyna",
    "vi": "dyna",
    "dyna-vi": "dyna",
    "ps": "ps",
    "prioritized-sweeping": "ps",
    "prioritized_sweeping": "ps",
    "ps+de": "ps+de",
    "ps-de": "ps+de",
    "ps+de+tr": "ps+de+tr",
    "ps-de-tr": "ps+de+tr",
}

_Q_OVERRIDES = {"alpha", "exploration", "epsilon", "nu", "q_init"}
_MB_OVERRIDES = {"theta", "epsilon", "nu", "planner", "exploration", "q_init"}


def canonical_method(method: str) -> str:
    """The canonical name (one of :data:`METHODS`) of ``method`` or an alias, case-insensitive."""
    if not isinstance(method, str) or method.strip().lower() not in _ALIASES:
        raise ValueError(
            f"method must be one of {', '.join(METHODS)} (or an alias such as "
            f"'q-learning'), got {method!r}"
        )
    return _ALIASES[method.strip().lower()]


def make_agent(
    method: str,
    n_states: int,
    n_actions: int,
    *,
    seed: SeedLike = None,
    gamma: float = 0.95,
    tau: float = DEFAULT_TAU,
    potential: Potential | None = None,
    **overrides: Any,
) -> Agent:
    """Create the learner ``method`` (see :data:`METHODS`) with the paper's defaults.

    ``overrides`` may set ``alpha`` (q), ``theta`` (dyna, ps*), ``epsilon`` and ``nu``
    (directed exploration), ``q_init`` (initial Q, default 0), or ``planner`` /
    ``exploration`` to build a variant.
    ``potential`` (Phi over states) is required by ``ps+de+tr`` and refused by the
    other methods. Unknown names or overrides raise ValueError.
    """
    name = canonical_method(method)
    allowed = _Q_OVERRIDES if name == "q" else _MB_OVERRIDES
    unknown = sorted(set(overrides) - allowed)
    if unknown:
        raise ValueError(
            f"unknown override(s) {unknown} for method {name!r}; allowed: {sorted(allowed)}"
        )
    if name == "ps+de+tr" and potential is None:
        raise ValueError(
            "method 'ps+de+tr' needs a potential (the transformed reward's Phi), got None"
        )
    if name != "ps+de+tr" and potential is not None:
        raise ValueError(f"potential is only used by method 'ps+de+tr', got it for {name!r}")
    if name == "q":
        return QLearningAgent(n_states, n_actions, gamma=gamma, tau=tau, seed=seed, **overrides)
    settings: dict[str, Any] = {
        "dyna": {"planner": "vi", "exploration": "boltzmann"},
        "ps": {"planner": "ps", "exploration": "boltzmann"},
        "ps+de": {"planner": "ps", "exploration": "directed"},
        "ps+de+tr": {"planner": "ps", "exploration": "directed"},
    }[name]
    settings.update(overrides)
    return ModelBasedAgent(
        n_states, n_actions, gamma=gamma, tau=tau, potential=potential, seed=seed, **settings
    )
