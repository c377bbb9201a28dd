"""Q-learning: the paper's model-free baseline (SPEC 2).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III-A;
Watkins (1989):

    Q(s, a) <- Q(s, a) + alpha [ r + gamma max_a' Q(s', a') - Q(s, a) ],

with no future value after a terminal s'.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from qorl._types import FloatArray, SeedLike, as_generator, read_only
from qorl._validation import (
    DEFAULT_GAMMA,
    check_budget,
    check_experience,
    check_gamma,
    check_index,
    check_positive_int,
    check_q_init,
    check_real,
)
from qorl.agents import DEFAULT_ALPHA
from qorl.agents import _common as c
from qorl.agents.base import Agent
from qorl.agents.scale_free import AUTO, Q_LEARNING_TAU_PER_SCALE, RewardScale, is_auto_q_init
from qorl.exploration import DEFAULT_NU
from qorl.shaping.potential import Potential


class QLearningAgent(Agent):
    """Tabular Q-learning with Boltzmann (or directed) exploration.

    Parameters
    ----------
    n_states, n_actions:
        Sizes of the discrete spaces.
    alpha:
        Learning rate in (0, 1] (default :data:`qorl.agents.DEFAULT_ALPHA`, the
        paper's 0.3, the best in [0.1, 0.8]).
    gamma:
        Discount in [0, 1] (default :data:`qorl._validation.DEFAULT_GAMMA`, 0.99;
        :func:`qorl.make_agent` with an env uses 1 - 1/H for a time limit H).
    tau:
        Boltzmann temperature > 0, or ``"auto"`` (default):
        :data:`qorl.agents.scale_free.Q_LEARNING_TAU_PER_SCALE` times the reward
        scale S (inf while S = 0; see :mod:`qorl.agents.scale_free`). The paper
        experiment: 0.02.
    exploration:
        ``"boltzmann"`` (the paper's Q-learning) or ``"directed"``.
    epsilon:
        Directed exploration's bonus scale >= 0, or ``"auto"`` (default):
        :data:`qorl.exploration.EPSILON_PER_SCALE` times S; unused by Boltzmann.
    nu:
        Directed exploration's stand-in for n = 0 (default
        :data:`qorl.exploration.DEFAULT_NU`, the paper's 0.1).
    potential:
        Optional shaping potential Phi (array or callable over states).
    q_init:
        Initial Q (scalar, per-state array or full table), or ``"auto"`` (default),
        which is 0: optimism did not help Q-learning on the tasks of
        docs/defaults.md.
    seed:
        Seed or Generator for the exploration's randomness.

    Q starts at ``q_init`` (0 by default). ``observe`` does one update and counts one value update;
    ``plan`` does nothing and returns 0.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        alpha: float = DEFAULT_ALPHA,
        gamma: float = DEFAULT_GAMMA,
        tau: float | str = AUTO,
        exploration: str = "boltzmann",
        epsilon: float | str = AUTO,
        nu: float = DEFAULT_NU,
        potential: Potential | None = None,
        q_init: float | npt.ArrayLike | str = AUTO,
        seed: SeedLike = None,
    ) -> None:
        self.n_states = check_positive_int("n_states", n_states)
        self.n_actions = check_positive_int("n_actions", n_actions)
        self.alpha = check_real("alpha", alpha, low=0.0, high=1.0, low_open=True)
        self.gamma = check_gamma(gamma)
        auto_init = is_auto_q_init(q_init)  # Q-learning's "auto" is 0: no optimism
        self.exploration_name = exploration
        #: Which settings follow the reward scale (``"auto"``).
        self.auto: dict[str, bool]
        self.explorer, self.auto = c.make_auto_exploration(
            exploration, self.n_states, self.n_actions, tau=tau, epsilon=epsilon, nu=nu
        )
        self.shaping = c.make_shaping(potential, self.n_states, self.gamma)
        self.rng = as_generator(seed)
        #: The rewards' range, which the ``"auto"`` settings follow.
        self.reward_scale = RewardScale()
        self._q: FloatArray = check_q_init(
            0.0 if auto_init else q_init, self.n_states, self.n_actions
        )
        self._q_view = read_only(self._q)
        self._updates = 0
        self._steps = 0

    def act(self, state: int) -> int:
        s = check_index("state", state, self.n_states)
        a = self.explorer.select(self._q[s], s, self.rng)
        self._record(s, a)
        return a

    def record_action(self, state: int, action: int) -> None:
        self._record(
            check_index("state", state, self.n_states),
            check_index("action", action, self.n_actions),
        )

    def _record(self, s: int, a: int) -> None:
        self.explorer.record(s, a)
        self._steps += 1

    def action_probabilities(self) -> FloatArray:
        return self.explorer.probabilities(self._q)

    def greedy_action(self, state: int) -> int:
        return c.greedy(self._q[check_index("state", state, self.n_states)])

    def observe(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> None:
        """One Q-learning update (on the transformed reward if a potential is set)."""
        s, a, r, s2, term = check_experience(
            self.n_states, self.n_actions, state, action, reward, next_state, terminated
        )
        if any(self.auto.values()) and self.reward_scale.see(r):
            self._rescale()
        if self.shaping is not None:
            r = self.shaping.transform(r, s, s2, term)
        target = r if term else r + self.gamma * float(self._q[s2].max())
        self._q[s, a] += self.alpha * (target - self._q[s, a])
        self._updates += 1

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        check_budget(max_updates, deadline)
        return 0

    def _rescale(self) -> None:
        c.rescale_explorer(self.explorer, self.reward_scale, self.auto, Q_LEARNING_TAU_PER_SCALE)

    @property
    def q(self) -> FloatArray:
        return self._q_view

    @property
    def updates(self) -> int:
        return self._updates

    @property
    def steps(self) -> int:
        return self._steps

    # ---------------------------------------------------------------- persistence
    def get_config(self) -> dict[str, Any]:
        config: dict[str, Any] = {
            "alpha": self.alpha,
            "gamma": self.gamma,
            "exploration": self.exploration_name,
            **self.explorer.get_config(),
            "q_init": 0.0,  # the Q table itself is in the state
        }
        config.update({name: AUTO for name, auto in self.auto.items() if auto and name in config})
        return config

    def state_dict(self) -> dict[str, np.ndarray]:
        state = {
            "q": self._q.copy(),
            "counters": np.array([self._updates, self._steps], dtype=np.int64),
            **c.with_prefix("explorer.", self.explorer.state_dict()),
        }
        if self.shaping is not None:
            assert self.shaping.table is not None
            state["potential"] = self.shaping.table.copy()
        if any(self.auto.values()):
            state["reward_scale"] = self.reward_scale.state()
        return state

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        c.check_keys(state, self.state_dict())
        c.check_potential(self.shaping, state)
        q = np.asarray(state["q"])
        counters = np.asarray(state["counters"])
        if (
            q.shape != self._q.shape
            or not np.isfinite(q).all()
            or counters.shape != (2,)
            or (counters < 0).any()
        ):
            raise ValueError("Q-learning state has the wrong shapes or non-finite values")
        scale = RewardScale()
        if "reward_scale" in state:
            scale.load(np.asarray(state["reward_scale"]))
        self.explorer.load_state_dict(c.part("explorer.", state))  # checks, then loads
        self._q[:] = q
        self._updates, self._steps = int(counters[0]), int(counters[1])
        self.reward_scale = scale
        if any(self.auto.values()):
            self._rescale()

    def __repr__(self) -> str:
        return (
            f"QLearningAgent(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"alpha={self.alpha}, "
            f"gamma={self.gamma}, explorer={self.explorer!r})"
        )
