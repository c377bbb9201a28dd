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
from qorl._validation import (
    DEFAULT_GAMMA,
    check_gamma,
    check_positive_int,
    check_q_init,
    check_real,
    check_theta,
)
from qorl.agents import _common as c
from qorl.agents.scale_free import (
    AUTO,
    MBIE_BONUS_PER_BOUND,
    PLANNED_OPTIMISM,
    RMAX_KNOWN_COUNT,
    Optimism,
    RewardScale,
    auto_or,
    is_auto,
    is_auto_q_init,
    load_scale_state,
    reward_bound,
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
    optimism:
        Optimism planned through the model (PS only): ``"none"`` (default, the paper's
        agents), ``"rmax"`` or ``"mbie-eb"``. With a per-step reward bound B (below):
        ``"rmax"`` (Brafman & Tennenholtz 2002) keeps every pair seen fewer than
        ``known_count`` times at B / (1 - gamma) and never backs it up; ``"mbie-eb"``
        (Strehl & Littman 2008) adds beta / sqrt(n(s, a)), beta = ``bonus_per_bound``
        * B, to every backup of (s, a), and values untried pairs at (B + beta) /
        (1 - gamma), the largest value any pair can reach. Prioritized Sweeping
        carries both to every state that leads to such pairs. tau and theta
        ``"auto"`` are then in units of B (never infinite), and ``q_init`` must be
        ``"auto"``. Needs gamma < 1.
    r_max:
        The reward bound's floor: B = max(r_max, the reward range S seen), 1 while
        both are 0; ``"auto"`` (default): the rewards seen only
        (:func:`qorl.agents.scale_free.reward_bound`). :func:`qorl.make_agent` passes
        ``env.reward_range``'s upper end when the env declares a finite one.
    known_count:
        R-MAX's m (default :data:`qorl.agents.scale_free.RMAX_KNOWN_COUNT`).
    bonus_per_bound:
        MBIE-EB's beta / B (default :data:`qorl.agents.scale_free.MBIE_BONUS_PER_BOUND`).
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
        optimism: str = "none",
        r_max: float | str = AUTO,
        known_count: int = RMAX_KNOWN_COUNT,
        bonus_per_bound: float = MBIE_BONUS_PER_BOUND,
    ) -> None:
        self._check_optimism(optimism, planner, q_init, gamma)
        self.optimism = optimism
        self.r_max = auto_or("r_max", r_max, lambda v: check_real("r_max", v, low=0.0, finite=True))
        self.known_count = check_positive_int("known_count", known_count)
        self.bonus_per_bound = check_real("bonus_per_bound", bonus_per_bound, low=0.0, finite=True)
        self.n_states = check_positive_int("n_states", n_states)
        self.n_actions = check_positive_int("n_actions", n_actions)
        self.epsilon_per_scale = c.check_epsilon_per_scale(epsilon_per_scale)
        check_planner_name(planner)
        self.explorer, auto = c.make_auto_exploration(
            exploration, self.n_states, self.n_actions, tau=tau, epsilon=epsilon, nu=nu
        )
        fixed_theta = auto_or("theta", theta, check_theta)
        auto_initial = is_auto_q_init(q_init)
        auto_q = auto_initial and optimism == "none"
        #: Which settings follow the reward scale (``"auto"``; "optimism": the bound B
        #: of planned optimism, which replaces the untried pairs' "auto" value).
        self.auto: dict[str, bool] = {**auto, "theta": fixed_theta is None, "q_init": auto_q}
        if optimism != "none":
            self.auto["optimism"] = True
        self.planner_name = planner
        self.exploration_name = exploration
        self.model = TabularModel(self.n_states, self.n_actions)
        initial = (
            0.0 if is_auto_q_init(q_init) else check_q_init(q_init, self.n_states, self.n_actions)
        )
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
        self._restoring = False
        if auto_q and self.shaping is not None:
            self._set_untried(0.0)
        #: The unit of an explicit q_init (max |q_init|; 0 for "auto"): an "auto" tau
        #: uses it while no reward has set the scale, so a given optimistic q_init
        #: steers the choices from the first step instead of a uniform one.
        self._q_init_unit = 0.0 if auto_initial else float(np.abs(initial).max())
        self._tau_from_q_init()
        if self.optimism != "none":
            self._plan_optimism(rescaled=True)

    @staticmethod
    def _check_optimism(optimism: str, planner: str, q_init: object, gamma: float) -> None:
        if optimism not in PLANNED_OPTIMISM:
            raise ValueError(f"optimism must be one of {PLANNED_OPTIMISM}, got {optimism!r}")
        if optimism == "none":
            return
        if planner != "ps":
            raise ValueError(f"optimism={optimism!r} needs planner='ps', got {planner!r}")
        if not is_auto(q_init):
            raise ValueError(
                f"optimism={optimism!r} sets the untried values: q_init must be 'auto', "
                f"got {q_init!r}"
            )
        if not check_gamma(gamma) < 1.0:
            raise ValueError(f"optimism={optimism!r} needs gamma < 1, got {gamma!r}")

    def _recorded(self, s: int, a: int) -> None:
        self.planner.promote(s, a)

    def observe(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> None:
        """Add the (possibly transformed) experience to the model; the planner promotes (s, a)."""
        s, a, r, s2, term = self._experience(state, action, reward, next_state, terminated)
        self.model.update_unchecked(s, a, r, s2, term)  # checked once, in _experience
        if self.optimism == "mbie-eb":
            bonus = self._beta() / np.sqrt(self.model.visits(s, a))
            self.planner.set_bonus(s, a, bonus)
        self.planner.promote(s, a)

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        return self.planner.plan(max_updates=max_updates, deadline=deadline)

    # ------------------------------------------------------- scale-free settings
    def _rescale(self) -> None:
        super()._rescale()
        if self.auto["theta"]:
            self.planner.theta = self.reward_scale.per_scale(THETA_PER_SCALE)
        self.planner.set_reward_scale(self.reward_scale.scale)
        self._tau_from_q_init()
        if self.optimism != "none":
            self._plan_optimism(rescaled=True)

    def _tau_from_q_init(self) -> None:
        """While S = 0, an "auto" tau in units of an explicit q_init (if it is not 0)."""
        if self.auto["tau"] and self.reward_scale.scale == 0.0 and self._q_init_unit > 0.0:
            self.explorer.tau = TAU_PER_SCALE * self._q_init_unit  # type: ignore[attr-defined]

    # ------------------------------------------------------ planned optimism
    def _bound(self) -> float:
        return reward_bound(self.reward_scale, self.r_max)

    def _beta(self) -> float:
        return self.bonus_per_bound * self._bound() if self.optimism == "mbie-eb" else 0.0

    def _plan_optimism(self, *, rescaled: bool) -> None:
        """Give the planner the optimism of the current bound B: R-MAX's m, MBIE-EB's
        bonus of every observed pair, tau and theta ``"auto"`` in units of B, and (if
        ``rescaled``: at construction, or B may have grown) the untried (R-MAX:
        unknown) pairs' value, which re-queues every observed pair; not while a saved
        state is restored, whose Q table and queue already hold it."""
        planner = self.planner
        bound, beta = self._bound(), self._beta()
        if self.optimism == "rmax":
            planner.min_count = self.known_count
        else:
            m = self.model.view()
            for sa in m.observed[: m.n_observed]:
                s, a = divmod(int(sa), self.n_actions)
                planner.set_bonus(s, a, beta / np.sqrt(m.sa_count[sa]))
        if self.auto["tau"] and hasattr(self.explorer, "tau"):
            self.explorer.tau = TAU_PER_SCALE * bound
        if self.auto["theta"]:
            planner.theta = THETA_PER_SCALE * bound
        if rescaled and not self._restoring:
            self._set_untried((bound + beta) / (1.0 - self.gamma))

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
        config = c.mark_auto(config, self.auto, self.epsilon_per_scale)
        if self.optimism != "none":
            config.update(
                optimism=self.optimism,
                q_init=AUTO,
                r_max=AUTO if self.r_max is None else self.r_max,
                known_count=self.known_count,
                bonus_per_bound=self.bonus_per_bound,
            )
        return config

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
        if self.optimism != "none":
            self.reward_scale = scale
            self._plan_optimism(rescaled=False)  # the untried values are in the Q table
        self._restoring = True  # the loaded Q table and queue hold the optimism
        try:
            self._load_scale(scale, optimism)
        finally:
            self._restoring = False

    def __repr__(self) -> str:
        return (
            f"ModelBasedAgent(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"planner={self.planner!r}, explorer={self.explorer!r}, "
            f"shaping={self.shaping is not None})"
        )
