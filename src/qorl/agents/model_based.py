"""Model-based agents: Dyna (VI), PS, PS+DE, PS+DE+TR (SPEC 3).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III and
Algorithm 1. A maximum-likelihood model learned from every experience, a planner on
it (value iteration or parallel anytime Prioritized Sweeping), Boltzmann or directed
exploration, and optionally the transformed (potential-shaped) reward.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from qorl._types import FloatArray, SeedLike, as_generator
from qorl._validation import DEFAULT_GAMMA, check_positive_int, check_q_init, check_theta
from qorl.agents import _common as c
from qorl.agents.scale_free import (
    AUTO,
    Optimism,
    RewardScale,
    auto_or,
    is_auto_q_init,
    load_scale_state,
)
from qorl.exploration import DEFAULT_NU, EPSILON_PER_SCALE, TAU_PER_SCALE
from qorl.model.tabular import TabularModel
from qorl.planning import THETA_PER_SCALE
from qorl.planning.base import Planner
from qorl.planning.registry import check_planner_name, make_planner
from qorl.shaping.potential import Potential


class ModelBasedAgent(c.ExploringAgent):
    """A learned :class:`~qorl.model.tabular.TabularModel` plus a planner and an explorer.

    Order of operations (Algorithm 1, and where this implementation differs)
    --------------------------------------------------------------------------
    * ``act(s)``: a = exploration(s, Q); the explorer records (s, a) (one time step
      for directed exploration's m and n); the planner promotes (s, a)
      (:meth:`~qorl.planning.base.Planner.promote`: PS puts it at the top of the queue,
      as in the paper; VI ignores it).
    * ``plan(...)``: backups until the budget / deadline / empty queue (VI: until a
      converged sweep).
    * ``observe(s, a, r, s', terminated)``: r is transformed to r + gamma Phi(s') -
      Phi(s) if a potential is set (Phi(terminal) = 0); the model is updated; the
      planner promotes (s, a) *again*. In the paper the model update comes
      after the planning loop and the only promotion of (s, a) happens before it, so
      the new experience would reach Q only when (s, a) is next chosen; promoting it
      after the update is what makes the new data be backed up first (in simulation
      the loop plans right after ``observe``).

    Parameters
    ----------
    n_states, n_actions:
        Sizes of the discrete spaces.
    planner:
        ``"ps"`` (Prioritized Sweeping) or ``"vi"`` (value iteration, the paper's Dyna):
        a name of :data:`qorl.planning.registry.PLANNERS`.
    exploration:
        ``"boltzmann"`` or ``"directed"`` (Q + epsilon sqrt(m/n), SPEC 3.3).
    gamma:
        Discount in [0, 1] (default :data:`qorl._validation.DEFAULT_GAMMA`, 0.99;
        :func:`qorl.make_agent` with an env uses 1 - 1/H for a time limit H).
    theta:
        Planner threshold >= 0, or ``"auto"`` (default):
        :data:`qorl.planning.THETA_PER_SCALE` times the reward scale S (see
        :mod:`qorl.agents.scale_free`). The paper: 1e-4.
    tau:
        Boltzmann temperature > 0, or ``"auto"`` (default):
        :data:`qorl.exploration.TAU_PER_SCALE` times S (inf while S = 0). The paper
        experiment: 0.02.
    epsilon:
        Directed exploration's bonus scale >= 0, or ``"auto"`` (default):
        ``epsilon_per_scale`` times S. The paper: 0.02.
    epsilon_per_scale:
        The factor of an ``"auto"`` epsilon, >= 0 (default
        :data:`qorl.exploration.EPSILON_PER_SCALE`, 0.04); unused otherwise.
    nu:
        Directed exploration's stand-in for n = 0 (default
        :data:`qorl.exploration.DEFAULT_NU`, the paper's 0.1).
    potential:
        Optional Phi (array over states or callable), tabulated once at construction.
    q_init:
        Initial Q (scalar, per-state array or full table), or ``"auto"`` (default):
        optimism about untried actions in units of the rewards seen, max(R_hi,
        r_mean / (1 - gamma)), raised as rewards come in (see
        :mod:`qorl.agents.scale_free`; with a potential, an untried pair's
        untransformed value is the larger of that and Phi(s)). A number: never-tried
        pairs keep it. With a potential, Q = 0 means the *untransformed* values start
        at Phi(s) (shaping is equivalent to initialising Q with Phi: Wiewiora 2003);
        ``q_init=-Phi`` undoes that. The paper: 0. See
        docs/investigations/transformed-reward-optimism.md.
    seed:
        Seed or Generator for the exploration's randomness.
    """

    tau_per_scale = TAU_PER_SCALE

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        planner: str = "ps",
        exploration: str = "boltzmann",
        gamma: float = DEFAULT_GAMMA,
        theta: float | str = AUTO,
        tau: float | str = AUTO,
        epsilon: float | str = AUTO,
        epsilon_per_scale: float = EPSILON_PER_SCALE,
        nu: float = DEFAULT_NU,
        potential: Potential | None = None,
        q_init: float | npt.ArrayLike | str = AUTO,
        seed: SeedLike = None,
    ) -> None:
        self.n_states = check_positive_int("n_states", n_states)
        self.n_actions = check_positive_int("n_actions", n_actions)
        self.epsilon_per_scale = c.check_epsilon_per_scale(epsilon_per_scale)
        check_planner_name(planner)
        self.explorer, auto = c.make_auto_exploration(
            exploration, self.n_states, self.n_actions, tau=tau, epsilon=epsilon, nu=nu
        )
        fixed_theta = auto_or("theta", theta, check_theta)
        optimism = is_auto_q_init(q_init)
        #: Which settings follow the reward scale (``"auto"``).
        self.auto: dict[str, bool] = {**auto, "theta": fixed_theta is None, "q_init": optimism}
        self.planner_name = planner
        self.exploration_name = exploration
        self.model = TabularModel(self.n_states, self.n_actions)
        initial = 0.0 if optimism else check_q_init(q_init, self.n_states, self.n_actions)
        self.planner: Planner = make_planner(
            planner, self.model, gamma, 0.0 if fixed_theta is None else fixed_theta, initial
        )
        self.gamma = self.planner.gamma
        self.shaping = c.make_shaping(potential, self.n_states, self.gamma)
        self.rng = as_generator(seed)
        self._steps = 0
        #: The rewards' range and mean, which the ``"auto"`` settings follow.
        self.reward_scale = RewardScale()
        self._optimism = Optimism()
        if optimism and self.shaping is not None:
            self._set_untried(0.0)

    def _recorded(self, s: int, a: int) -> None:
        self.planner.promote(s, a)

    def observe(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> None:
        """Add the (possibly transformed) experience to the model; the planner promotes (s, a)."""
        s, a, r, s2, term = self._experience(state, action, reward, next_state, terminated)
        self.model.update_unchecked(s, a, r, s2, term)  # checked once, in _experience
        self.planner.promote(s, a)

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        return self.planner.plan(max_updates=max_updates, deadline=deadline)

    # ------------------------------------------------------- scale-free settings
    def _rescale(self) -> None:
        super()._rescale()
        if self.auto["theta"]:
            self.planner.theta = self.reward_scale.per_scale(THETA_PER_SCALE)
        self.planner.set_reward_scale(self.reward_scale.scale)

    def _set_untried(self, value: float) -> None:
        """Q of never-tried pairs: ``value`` (shaped: max(value, Phi(s)) - Phi(s))."""
        self.planner.set_unobserved_q(self._untried_values(value))

    @property
    def q(self) -> FloatArray:
        return self.planner.q

    @property
    def updates(self) -> int:
        return self.planner.updates

    # ---------------------------------------------------------------- persistence
    def get_config(self) -> dict[str, Any]:
        config: dict[str, Any] = {
            "planner": self.planner_name,
            "exploration": self.exploration_name,
            "gamma": self.gamma,
            "theta": self.planner.theta,
            **self.explorer.get_config(),
            "q_init": 0.0,  # the Q table itself is in the state
        }
        return c.mark_auto(config, self.auto, self.epsilon_per_scale)

    def state_dict(self) -> dict[str, np.ndarray]:
        state: dict[str, np.ndarray] = {
            "counters": np.array([self._steps], dtype=np.int64),
            **c.with_prefix("model.", self.model.state_dict()),
            **c.with_prefix("planner.", self.planner.state_dict()),
            **c.with_prefix("explorer.", self.explorer.state_dict()),
            **self._potential_state(),
            **self._scale_state(),
        }
        return state

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output: a new model and planner are built and
        checked first, so on a ValueError this agent is unchanged."""
        self._check_state(state)
        counters = np.asarray(state["counters"])
        if counters.shape != (1,) or counters[0] < 0:
            raise ValueError(f"agent counters must be one step count >= 0, got {counters!r}")
        scale, optimism = load_scale_state(state.get("reward_scale"))
        model = TabularModel.from_state_dict(self.n_states, self.n_actions, c.part("model.", state))
        planner = make_planner(self.planner_name, model, self.planner.gamma, self.planner.theta)
        planner.load_state_dict(c.part("planner.", state))
        self.explorer.load_state_dict(c.part("explorer.", state))  # checks, then loads
        self.model, self.planner = model, planner
        self._steps = int(counters[0])
        self._load_scale(scale, optimism)

    def __repr__(self) -> str:
        return (
            f"ModelBasedAgent(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"planner={self.planner!r}, explorer={self.explorer!r}, "
            f"shaping={self.shaping is not None})"
        )
