"""Create the paper's five learners by name.

| method       | agent                                                    |
|--------------|----------------------------------------------------------|
| ``q``        | Q-learning (learning rate alpha), directed exploration   |
| ``dyna``     | model + value iteration, Boltzmann                       |
| ``ps``       | model + Prioritized Sweeping (threshold theta), Boltzmann|
| ``ps+de``    | PS + directed exploration (epsilon, nu)                  |
| ``ps+de+tr`` | PS+DE + transformed reward (needs ``potential``)         |
| ``ac-lambda``| beyond the paper: softmax actor-critic with eligibility  |
|              | traces, a stochastic policy for aliased observations     |
| ``rmax``     | PS with R-MAX's optimism planned through the model       |
| ``mbie-eb``  | PS with MBIE-EB's bonus inside every backup              |

The last three are not the paper's. ``rmax`` and ``mbie-eb`` plan optimism through the
model (``ModelBasedAgent(optimism=...)``, Boltzmann on the optimistic Q), for tasks whose
reward is far from the start (docs/exploration.md).

All share gamma and one Boltzmann temperature ``tau``. The paper's Q-learning used
Boltzmann exploration and a constant step (``exploration="boltzmann",
alpha_schedule="constant"``); the library's ``q`` explores as PS+DE does and uses
the unbiased constant step (docs/defaults.md measures both). The library's defaults are
scale-free (``"auto"``, :mod:`qorl.agents.scale_free`): tau, epsilon, theta and the
optimism about untried actions follow the range of the rewards seen, and gamma
follows the env's time limit H (1 - 1/H; :data:`qorl._validation.DEFAULT_GAMMA`,
0.99, without one). Their factors are defined once in their layers
(``qorl.exploration.TAU_PER_SCALE``, ``EPSILON_PER_SCALE``,
``qorl.planning.THETA_PER_SCALE``, ``qorl.agents.scale_free``); ``DEFAULT_NU`` and
``qorl.agents.DEFAULT_ALPHA`` are the paper's. The paper experiment passes its own
values explicitly (``qorl.experiments.config.PAPER_METHODS``); ``DEFAULT_TAU`` (the
paper experiment's 0.02, also importable from here) is what a strategy built on its
own uses. Why these choices, measured against the paper's values: docs/defaults.md.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from qorl._types import SeedLike
from qorl._validation import DEFAULT_GAMMA, check_discrete_env, check_gamma, time_limit
from qorl.agents.actor_critic import ActorCriticAgent
from qorl.agents.base import Agent
from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent
from qorl.agents.scale_free import AUTO, OPTIMISM_HORIZON, is_auto
from qorl.exploration import DEFAULT_TAU
from qorl.shaping.potential import Potential

__all__ = [
    "ALL_METHODS",
    "DEFAULT_TAU",
    "METHODS",
    "OPTIMISTIC_METHODS",
    "canonical_method",
    "gamma_for",
    "make_agent",
    "optimistic_gamma_for",
    "time_limit",
]

#: The methods of the paper, in the order of its Fig. 2 (each adds to the previous).
METHODS: tuple[str, ...] = ("q", "dyna", "ps", "ps+de", "ps+de+tr")
#: Optimism planned through the model (not the paper's methods).
OPTIMISTIC_METHODS: tuple[str, ...] = ("rmax", "mbie-eb")
#: Every method :func:`make_agent` builds: the paper's and those beyond it.
ALL_METHODS: tuple[str, ...] = (*METHODS, "ac-lambda", *OPTIMISTIC_METHODS)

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
    "ac-lambda": "ac-lambda",
    "actor-critic": "ac-lambda",
    "rmax": "rmax",
    "r-max": "rmax",
    "mbie-eb": "mbie-eb",
    "mbie": "mbie-eb",
}

#: The keyword arguments of :func:`make_agent` itself (every method).
_KEYWORDS = ("n_states", "n_actions", "env", "seed", "gamma", "tau", "potential")
#: Overrides passed on to the agent, per kind of method.
_Q_OVERRIDES = (
    "alpha",
    "alpha_schedule",
    "exploration",
    "epsilon",
    "epsilon_per_scale",
    "nu",
    "q_init",
)
_AC_OVERRIDES = ("lam", "alpha", "beta", "critic", "prior", "prior_tau", "prior_epsilon", "theta")
_MB_OVERRIDES = (
    "theta",
    "planner",
    "exploration",
    "epsilon",
    "epsilon_per_scale",
    "nu",
    "q_init",
)
_OPTIMISTIC_OVERRIDES = ("theta", "r_max", "known_count", "bonus_per_bound")


def canonical_method(method: str) -> str:
    """The canonical name (one of :data:`ALL_METHODS`) of ``method`` or an alias,
    case-insensitive."""
    if not isinstance(method, str) or method.strip().lower() not in _ALIASES:
        raise ValueError(
            f"method must be one of {', '.join(ALL_METHODS)} (or an alias such as "
            f"'q-learning'), got {method!r}"
        )
    return _ALIASES[method.strip().lower()]


def _sizes(
    n_states: int | None, n_actions: int | None, env: gym.Env[Any, Any] | None
) -> tuple[int, int]:
    """The agent's sizes: as given, or from ``env``'s Discrete spaces (then they must agree)."""
    if env is None:
        if n_states is None or n_actions is None:
            raise ValueError(
                "make_agent needs n_states and n_actions, or env= (an env with Discrete "
                f"spaces), got n_states={n_states!r}, n_actions={n_actions!r}"
            )
        return n_states, n_actions
    env_states, env_actions = check_discrete_env(env)
    for name, given, found, space in (
        ("n_states", n_states, env_states, "observation_space"),
        ("n_actions", n_actions, env_actions, "action_space"),
    ):
        if given is not None and given != found:
            raise ValueError(
                f"{name}={given!r} does not match the env's {space} "
                f"{getattr(env, space)!r} ({found})"
            )
    return env_states, env_actions


def gamma_for(env: gym.Env[Any, Any] | None) -> float:
    """The discount of ``gamma="auto"``: 1 - 1/H for an env with a time limit H (an
    effective horizon 1 / (1 - gamma) of H steps, so the discount does not cap what an
    episode can reach), else :data:`qorl._validation.DEFAULT_GAMMA` (0.99)."""
    limit = None if env is None else time_limit(env)
    return DEFAULT_GAMMA if limit is None else 1.0 - 1.0 / limit


def optimistic_gamma_for(env: gym.Env[Any, Any] | None) -> float:
    """The discount of ``gamma="auto"`` for ``rmax`` and ``mbie-eb``: 1 - 1/min(H,
    :data:`~qorl.agents.scale_free.OPTIMISM_HORIZON`) (0.99 without a time limit)."""
    limit = None if env is None else time_limit(env)
    horizon = OPTIMISM_HORIZON if limit is None else min(limit, OPTIMISM_HORIZON)
    return 1.0 - 1.0 / horizon


def reward_range_max(env: gym.Env[Any, Any] | None) -> float | None:
    """The upper end of ``env.reward_range`` if the env declares a finite one > 0."""
    high = getattr(getattr(env, "unwrapped", env), "reward_range", (None, None))[1]
    if isinstance(high, (int, float)) and 0.0 < float(high) < float("inf"):
        return float(high)
    return None


def make_agent(
    method: str,
    n_states: int | None = None,
    n_actions: int | None = None,
    *,
    env: gym.Env[Any, Any] | None = None,
    seed: SeedLike = None,
    gamma: float | str = AUTO,
    tau: float | str = AUTO,
    potential: Potential | None = None,
    **overrides: Any,
) -> Agent:
    """Create the learner ``method`` (see :data:`ALL_METHODS`) with the library's defaults.

    The defaults are scale-free and need no tuning for a task's reward unit or
    horizon (docs/defaults.md); every setting can also be given as a number (the
    paper experiment's: ``gamma=0.95, tau=0.02, theta=1e-4, epsilon=0.02, nu=0.1,
    q_init=0``, and ``alpha=0.3, alpha_schedule="constant", exploration="boltzmann"``
    for ``q``).

    Keyword arguments
    -----------------
    n_states, n_actions:
        Sizes of the discrete spaces. May be left out when ``env`` is given; if both
        are given they must agree.
    env:
        A Gymnasium env whose observation and action spaces are ``Discrete`` (starting
        at 0); the sizes are read from it. Anything else is a ValueError naming the
        space.
    seed:
        Seed or Generator of the agent's exploration.
    gamma:
        Discount in [0, 1], or ``"auto"`` (default, :func:`gamma_for`): 1 - 1/H for
        an env with a time limit H, else 0.99.
    tau:
        Boltzmann temperature > 0, or ``"auto"`` (default): a factor times the reward
        range seen so far (0.02 for the model-based methods, 0.005 for ``q``).
    potential:
        Phi over states: required by ``ps+de+tr``, refused by the other methods.
    lam, alpha, beta, critic, prior, prior_tau, prior_epsilon, theta (``ac-lambda``):
        The actor-critic's trace decay lambda, critic step, actor step, critic
        (``"td"`` or ``"model"``), whether the model's planned values are a prior in
        its logits, at which temperature and with which directed-exploration bonus
        per unit of reward scale, and the
        planner's threshold (:class:`~qorl.agents.actor_critic.ActorCriticAgent`;
        ``theta`` is a number there). Its policy is a softmax over its learned
        preferences and the prior, so ``tau`` is not used by ``ac-lambda`` (accepted,
        so that every method takes the same keywords).
    alpha:
        Q-learning's learning rate (``q`` only; default
        :data:`qorl.agents.DEFAULT_ALPHA`, 0.3).
    alpha_schedule:
        Q-learning's step (``q`` only): ``"unbiased"`` (default), alpha / (1 - (1 -
        alpha)^n) at a pair's n-th update, or ``"constant"`` (the paper's).
    theta:
        Planner threshold >= 0 (``dyna``, ``ps*``), or ``"auto"`` (default): 1e-4
        times the reward range.
    epsilon:
        Directed exploration's bonus scale >= 0, or ``"auto"`` (default):
        ``epsilon_per_scale`` times the reward range.
    epsilon_per_scale:
        The factor of an ``"auto"`` epsilon, >= 0 (default 0.04 for the model-based
        methods, :data:`~qorl.exploration.EPSILON_PER_SCALE`; 0.05 for ``q``).
    nu:
        Directed exploration's stand-in for n = 0 (default
        :data:`~qorl.exploration.DEFAULT_NU`, 0.1).
    q_init:
        Initial Q (number, per-state or full array), or ``"auto"`` (default):
        optimism about untried actions in units of the rewards seen (every method).
    planner, exploration:
        Build a variant: ``planner`` ``"ps"`` or ``"vi"`` (``dyna``, ``ps*``),
        ``exploration`` ``"boltzmann"`` or ``"directed"`` (the default of ``q``,
        ``ps+de`` and ``ps+de+tr``).

    Every default lives once, in its layer; this function passes on only what is
    given. Unknown names or keywords raise ValueError (listing the accepted ones).
    """
    name = canonical_method(method)
    optimistic = name in OPTIMISTIC_METHODS
    allowed = {"q": _Q_OVERRIDES, "ac-lambda": _AC_OVERRIDES}.get(
        name, _OPTIMISTIC_OVERRIDES if optimistic else _MB_OVERRIDES
    )
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        accepted = ", ".join(("method", *_KEYWORDS, *allowed))
        raise ValueError(
            f"unknown keyword(s) {', '.join(map(repr, unknown))} for method {name!r}; "
            f"make_agent accepts: {accepted}"
        )
    n_states, n_actions = _sizes(n_states, n_actions, env)
    if name == "ps+de+tr" and potential is None:
        raise ValueError(
            "method 'ps+de+tr' needs a potential (the transformed reward's Phi), got None"
        )
    if name != "ps+de+tr" and potential is not None:
        raise ValueError(f"potential is only used by method 'ps+de+tr', got it for {name!r}")
    if is_auto(gamma):
        gamma = optimistic_gamma_for(env) if optimistic else gamma_for(env)
    elif isinstance(gamma, str):
        raise ValueError(f"gamma must be a number in [0, 1] or 'auto', got {gamma!r}")
    gamma = check_gamma(gamma)
    if name == "ac-lambda":
        return ActorCriticAgent(n_states, n_actions, gamma=gamma, seed=seed, **overrides)
    if name == "q":
        return QLearningAgent(n_states, n_actions, gamma=gamma, tau=tau, seed=seed, **overrides)
    if optimistic:
        if is_auto(overrides.get("r_max", AUTO)) and reward_range_max(env) is not None:
            overrides["r_max"] = reward_range_max(env)
        return ModelBasedAgent(
            n_states, n_actions, planner="ps", exploration="boltzmann", optimism=name,
            gamma=gamma, tau=tau, seed=seed, **overrides,
        )  # fmt: skip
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
