"""Q-learning: the paper's model-free baseline (SPEC 2).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III-A;
Watkins (1989):

    Q(s, a) <- Q(s, a) + alpha [ r + gamma max_a' Q(s', a') - Q(s, a) ],

with no future value after a terminal s'.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from qorl._types import FloatArray, SeedLike, as_generator, read_only
from qorl.agents import _common as c
from qorl.agents.base import Agent
from qorl.model.tabular import check_index
from qorl.planning._common import check_budget, check_gamma, initial_q
from qorl.shaping.potential import Potential


class QLearningAgent(Agent):
    """Tabular Q-learning with Boltzmann (or directed) exploration.

    Parameters
    ----------
    n_states, n_actions:
        Sizes of the discrete spaces.
    alpha:
        Learning rate in (0, 1] (paper: 0.3, the best in [0.1, 0.8]).
    gamma:
        Discount in [0, 1] (paper: 0.95).
    tau:
        Boltzmann temperature > 0; None: :data:`qorl.agents.registry.DEFAULT_TAU`.
    exploration:
        ``"boltzmann"`` (the paper's Q-learning) or ``"directed"``.
    epsilon, nu:
        Directed-exploration parameters (paper: 0.02, 0.1); unused by Boltzmann.
    potential:
        Optional shaping potential Phi (array or callable over states).
    q_init:
        Initial Q (scalar, per-state array or full table; default 0).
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
        alpha: float = 0.3,
        gamma: float = 0.95,
        tau: float | None = None,
        exploration: str = "boltzmann",
        epsilon: float = 0.02,
        nu: float = 0.1,
        potential: Potential | None = None,
        q_init: float | npt.ArrayLike = 0.0,
        seed: SeedLike = None,
    ) -> None:
        self.n_states = c.check_size("n_states", n_states)
        self.n_actions = c.check_size("n_actions", n_actions)
        if (
            isinstance(alpha, bool)
            or not isinstance(alpha, (int, float, np.integer, np.floating))
            or not 0.0 < float(alpha) <= 1.0
        ):
            raise ValueError(f"alpha must be a number in (0, 1], got {alpha!r}")
        self.alpha = float(alpha)
        self.gamma = check_gamma(gamma)
        self.exploration_name = exploration
        self.explorer = c.make_exploration(
            exploration,
            self.n_states,
            self.n_actions,
            tau=c.resolve_tau(tau),
            epsilon=epsilon,
            nu=nu,
        )
        self.shaping = c.make_shaping(potential, self.n_states, self.gamma)
        self.rng = as_generator(seed)
        self._q: FloatArray = initial_q(q_init, self.n_states, self.n_actions)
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
        s, a, r, s2, term = c.check_experience(
            self.n_states, self.n_actions, state, action, reward, next_state, terminated
        )
        if self.shaping is not None:
            r = self.shaping.transform(r, s, s2, term)
        target = r if term else r + self.gamma * float(self._q[s2].max())
        self._q[s, a] += self.alpha * (target - self._q[s, a])
        self._updates += 1

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        check_budget(max_updates, deadline)
        return 0

    @property
    def q(self) -> FloatArray:
        return read_only(self._q)

    @property
    def updates(self) -> int:
        return self._updates

    @property
    def steps(self) -> int:
        return self._steps

    def save(self, path: str | Path) -> None:
        from qorl.agents.persistence import save_agent

        save_agent(self, path)

    # --------------------------------------------------------- persistence hooks
    def _config(self) -> dict[str, Any]:
        tau = self.explorer.tau
        cfg: dict[str, Any] = {
            "alpha": self.alpha,
            "gamma": self.gamma,
            "tau": tau,
            "exploration": self.exploration_name,
        }
        if self.exploration_name == "directed":
            cfg.update(epsilon=self.explorer.epsilon, nu=self.explorer.nu)  # type: ignore[union-attr]
        return cfg

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays = {
            "q": self._q.copy(),
            "counters": np.array([self._updates, self._steps], dtype=np.int64),
        }
        arrays.update({f"explorer.{k}": v for k, v in self.explorer.state_dict().items()})
        if self.shaping is not None:
            assert self.shaping.table is not None
            arrays["potential"] = self.shaping.table.copy()
        return arrays

    def _restore(self, arrays: dict[str, np.ndarray]) -> None:
        q = arrays["q"]
        counters = arrays["counters"]
        if (
            q.shape != self._q.shape
            or not np.isfinite(q).all()
            or counters.shape != (2,)
            or (counters < 0).any()
        ):
            raise ValueError("Q-learning state has the wrong shapes or non-finite values")
        self._q[:] = q
        self._updates, self._steps = int(counters[0]), int(counters[1])
        self.explorer.load_state_dict(
            {k[9:]: v for k, v in arrays.items() if k.startswith("explorer.")}
        )

    def __repr__(self) -> str:
        return (
            f"QLearningAgent(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"alpha={self.alpha}, "
            f"gamma={self.gamma}, explorer={self.explorer!r})"
        )
