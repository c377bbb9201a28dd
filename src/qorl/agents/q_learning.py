"""Q-learning: the paper's model-free baseline (SPEC 2).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III-A;
Watkins (1989):

    Q(s, a) <- Q(s, a) + alpha_n [ r + gamma max_a' Q(s', a') - Q(s, a) ],

with no future value after a terminal s'. The paper's step is constant, alpha_n =
alpha. The library's default is the unbiased constant step of Sutton & Barto
(*Reinforcement Learning: An Introduction*, 2nd ed., 2018, exercise 2.7): at the n-th
update of (s, a), alpha_n = alpha / (1 - (1 - alpha)^n), so the first update replaces
Q(s, a) by its target (alpha_1 = 1) and alpha_n tends to alpha; Q no longer remembers
its initial value, which is then free to say only "untried" (optimism, as the
model-based agents' never-observed pairs).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from qorl._types import FloatArray, SeedLike, as_generator, read_only
from qorl._validation import (
    DEFAULT_GAMMA,
    check_budget,
    check_gamma,
    check_positive_int,
    check_q_init,
    check_real,
)
from qorl.agents import DEFAULT_ALPHA
from qorl.agents import _common as c
from qorl.agents.scale_free import (
    AUTO,
    Q_LEARNING_EPSILON_PER_SCALE,
    Q_LEARNING_TAU_PER_SCALE,
    Optimism,
    RewardScale,
    is_auto_q_init,
    load_scale_state,
)
from qorl.exploration import DEFAULT_NU
from qorl.shaping.potential import Potential

#: Q-learning's step-size schedules: ``"unbiased"`` alpha / (1 - (1 - alpha)^n) at the
#: n-th update of a pair (the default), ``"constant"`` alpha (the paper's).
ALPHA_SCHEDULES: tuple[str, ...] = ("unbiased", "constant")


class QLearningAgent(c.ExploringAgent):
    """Tabular Q-learning with directed (or Boltzmann) exploration.

    Parameters
    ----------
    n_states, n_actions:
        Sizes of the discrete spaces.
    alpha:
        Learning rate in (0, 1] (default :data:`qorl.agents.DEFAULT_ALPHA`, the
        paper's 0.3, the best in [0.1, 0.8]).
    alpha_schedule:
        ``"unbiased"`` (default): the n-th update of a pair uses
        alpha / (1 - (1 - alpha)^n), 1 at the first and tending to alpha (Sutton &
        Barto's unbiased constant step); ``"constant"``: alpha at every update (the
        paper's).
    gamma:
        Discount in [0, 1] (default :data:`qorl._validation.DEFAULT_GAMMA`, 0.99;
        :func:`qorl.make_agent` with an env uses 1 - 1/H for a time limit H).
    tau:
        Boltzmann temperature > 0, or ``"auto"`` (default):
        :data:`qorl.agents.scale_free.Q_LEARNING_TAU_PER_SCALE` times the reward
        scale S (inf while S = 0; see :mod:`qorl.agents.scale_free`). The paper
        experiment: 0.02.
    exploration:
        ``"directed"`` (default: Boltzmann over Q plus the recency/frequency bonus of
        the paper's PS+DE) or ``"boltzmann"`` (the paper's Q-learning).
    epsilon:
        Directed exploration's bonus scale >= 0, or ``"auto"`` (default):
        ``epsilon_per_scale`` times S; unused by Boltzmann.
    epsilon_per_scale:
        The factor of an ``"auto"`` epsilon, >= 0 (default
        :data:`qorl.agents.scale_free.Q_LEARNING_EPSILON_PER_SCALE`, 0.05); unused
        otherwise.
    nu:
        Directed exploration's stand-in for n = 0 (default
        :data:`qorl.exploration.DEFAULT_NU`, the paper's 0.1).
    potential:
        Optional shaping potential Phi (array or callable over states).
    q_init:
        Initial Q (scalar, per-state array or full table), or ``"auto"`` (default):
        every pair not yet updated is worth the optimistic value of the model-based
        agents, max(R_hi, r_mean / (1 - gamma)) in units of the rewards seen (see
        :mod:`qorl.agents.scale_free`), raised as rewards come in. The paper: 0.
    seed:
        Seed or Generator for the exploration's randomness.

    ``observe`` does one update and counts one value update; ``plan`` does nothing and
    returns 0. Why these defaults, measured against the paper's (``alpha_schedule=
    "constant", exploration="boltzmann", q_init=0``): docs/defaults.md.
    """

    tau_per_scale = Q_LEARNING_TAU_PER_SCALE

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        alpha: float = DEFAULT_ALPHA,
        alpha_schedule: str = "unbiased",
        gamma: float = DEFAULT_GAMMA,
        tau: float | str = AUTO,
        exploration: str = "directed",
        epsilon: float | str = AUTO,
        epsilon_per_scale: float = Q_LEARNING_EPSILON_PER_SCALE,
        nu: float = DEFAULT_NU,
        potential: Potential | None = None,
        q_init: float | npt.ArrayLike | str = AUTO,
        seed: SeedLike = None,
    ) -> None:
        self.n_states = check_positive_int("n_states", n_states)
        self.n_actions = check_positive_int("n_actions", n_actions)
        self.epsilon_per_scale = c.check_epsilon_per_scale(epsilon_per_scale)
        self.alpha = check_real("alpha", alpha, low=0.0, high=1.0, low_open=True)
        if alpha_schedule not in ALPHA_SCHEDULES:
            raise ValueError(
                f"alpha_schedule must be one of {ALPHA_SCHEDULES}, got {alpha_schedule!r}"
            )
        self.alpha_schedule = alpha_schedule
        self.gamma = check_gamma(gamma)
        optimism = is_auto_q_init(q_init)
        self.exploration_name = exploration
        #: Which settings follow the reward scale (``"auto"``).
        self.auto: dict[str, bool]
        self.explorer, auto = c.make_auto_exploration(
            exploration, self.n_states, self.n_actions, tau=tau, epsilon=epsilon, nu=nu
        )
        self.auto = {**auto, "q_init": optimism}
        self.shaping = c.make_shaping(potential, self.n_states, self.gamma)
        self.rng = as_generator(seed)
        #: The rewards' range, which the ``"auto"`` settings follow.
        self.reward_scale = RewardScale()
        self._q: FloatArray = check_q_init(
            0.0 if optimism else q_init, self.n_states, self.n_actions
        )
        self._q_view = read_only(self._q)
        self._updates = 0
        self._steps = 0
        #: Updates of each pair, kept when the step or the optimism needs them.
        self._pair_updates = np.zeros((self.n_states, self.n_actions), dtype=np.int64)
        self._optimism = Optimism(exact=True)
        self._untried = self.n_states * self.n_actions  # pairs never updated
        if optimism and self.shaping is not None:
            self._set_untried(0.0)

    @property
    def _counts_pairs(self) -> bool:
        return self.alpha_schedule == "unbiased" or self.auto["q_init"]

    def observe(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> None:
        """One Q-learning update (on the transformed reward if a potential is set)."""
        s, a, r, s2, term = self._experience(state, action, reward, next_state, terminated)
        step = self.alpha
        if self._counts_pairs:
            if self._pair_updates[s, a] == 0:
                self._untried -= 1
            self._pair_updates[s, a] += 1
            if self.alpha_schedule == "unbiased":
                step = unbiased_step(self.alpha, int(self._pair_updates[s, a]))
        target = r if term else r + self.gamma * float(self._q[s2].max())
        self._q[s, a] += step * (target - self._q[s, a])
        self._updates += 1

    @property
    def updates(self) -> int:
        """One per :meth:`observe`."""
        return self._updates

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        check_budget(max_updates, deadline)
        return 0

    def _set_untried(self, value: float) -> None:
        """Q of the pairs never updated: ``value`` (shaped: max(value, Phi(s)) - Phi(s))."""
        if self._untried == 0:
            return
        untried = self._pair_updates == 0
        values = np.broadcast_to(np.reshape(self._untried_values(value), (-1, 1)), self._q.shape)
        self._q[untried] = values[untried]

    @property
    def q(self) -> FloatArray:
        return self._q_view

    # ---------------------------------------------------------------- persistence
    def get_config(self) -> dict[str, Any]:
        config: dict[str, Any] = {
            "alpha": self.alpha,
            "alpha_schedule": self.alpha_schedule,
            "gamma": self.gamma,
            "exploration": self.exploration_name,
            **self.explorer.get_config(),
            "q_init": 0.0,  # the Q table itself is in the state
        }
        return c.mark_auto(config, self.auto, self.epsilon_per_scale)

    def state_dict(self) -> dict[str, np.ndarray]:
        state = {
            "q": self._q.copy(),
            "counters": np.array([self._updates, self._steps], dtype=np.int64),
            **c.with_prefix("explorer.", self.explorer.state_dict()),
            **self._potential_state(),
        }
        if self._counts_pairs:
            state["pair_updates"] = self._pair_updates.copy()
        return {**state, **self._scale_state()}

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        self._check_state(state)
        q = np.asarray(state["q"])
        counters = np.asarray(state["counters"])
        if (
            q.shape != self._q.shape
            or not np.isfinite(q).all()
            or counters.shape != (2,)
            or (counters < 0).any()
        ):
            raise ValueError("Q-learning state has the wrong shapes or non-finite values")
        pairs = np.zeros_like(self._pair_updates)
        if "pair_updates" in state:
            pairs = np.asarray(state["pair_updates"])
            if pairs.shape != self._q.shape or (pairs < 0).any():
                raise ValueError("Q-learning's pair_updates have the wrong shape or are < 0")
        scale, optimism = load_scale_state(state.get("reward_scale"), exact=True)
        self.explorer.load_state_dict(c.part("explorer.", state))  # checks, then loads
        self._q[:] = q
        self._pair_updates[:] = pairs
        self._untried = int((pairs == 0).sum())
        self._updates, self._steps = int(counters[0]), int(counters[1])
        self._load_scale(scale, optimism)

    def __repr__(self) -> str:
        return (
            f"QLearningAgent(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"alpha={self.alpha}, alpha_schedule={self.alpha_schedule!r}, "
            f"gamma={self.gamma}, explorer={self.explorer!r})"
        )


def unbiased_step(alpha: float, n: int) -> float:
    """alpha / (1 - (1 - alpha)^n), the step of the n-th update (n >= 1): 1 at n = 1,
    tending to alpha (Sutton & Barto 2018, exercise 2.7)."""
    if alpha >= 1.0:
        return 1.0
    return alpha / -math.expm1(n * math.log1p(-alpha))
