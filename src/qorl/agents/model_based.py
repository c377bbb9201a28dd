"""Model-based agents: Dyna (VI), PS, PS+DE, PS+DE+TR (SPEC 3).

Paper: "Quasi-online reinforcement learning for robots" (ICRA 2006), Sec. III and
Algorithm 1. A maximum-likelihood model learned from every experience, a planner on
it (value iteration or parallel anytime Prioritized Sweeping), Boltzmann or directed
exploration, and optionally the transformed (potential-shaped) reward.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from qorl._types import FloatArray, SeedLike, as_generator
from qorl.agents import _common as c
from qorl.agents.base import Agent
from qorl.model.tabular import TabularModel, check_index
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.planning.value_iteration import ValueIteration
from qorl.shaping.potential import Potential

#: Planners the agent can be built with.
PLANNERS = ("vi", "ps")


class ModelBasedAgent(Agent):
    """A learned :class:`~qorl.model.tabular.TabularModel` plus a planner and an explorer.

    Order of operations (Algorithm 1, and where this implementation differs)
    --------------------------------------------------------------------------
    * ``act(s)``: a = exploration(s, Q); the explorer records (s, a) (one time step
      for directed exploration's m and n); with PS, (s, a) is promoted to the top of
      the queue, as in the paper.
    * ``plan(...)``: backups until the budget / deadline / empty queue (VI: until a
      converged sweep).
    * ``observe(s, a, r, s', terminated)``: r is transformed to r + gamma Phi(s') -
      Phi(s) if a potential is set (Phi(terminal) = 0); the model is updated; with PS,
      (s, a) is promoted to the top *again*. In the paper the model update comes
      after the planning loop and the only promotion of (s, a) happens before it, so
      the new experience would reach Q only when (s, a) is next chosen; promoting it
      after the update is what makes the new data be backed up first (in simulation
      the loop plans right after ``observe``).

    Parameters
    ----------
    n_states, n_actions:
        Sizes of the discrete spaces.
    planner:
        ``"ps"`` (Prioritized Sweeping) or ``"vi"`` (value iteration, the paper's Dyna).
    exploration:
        ``"boltzmann"`` or ``"directed"`` (Q + epsilon sqrt(m/n), SPEC 3.3).
    gamma:
        Discount in [0, 1] (paper: 0.95).
    theta:
        Planner threshold >= 0 (paper: 1e-4).
    tau:
        Boltzmann temperature > 0; None: :data:`qorl.agents.registry.DEFAULT_TAU`.
    epsilon, nu:
        Directed exploration (paper: 0.02, 0.1).
    potential:
        Optional Phi (array over states or callable), tabulated once at construction.
    q_init:
        Initial Q (scalar, per-state array or full table; default 0). Never-tried
        pairs keep it, so it sets the optimism about untried actions. With a
        potential, Q = 0 means the *untransformed* values start at Phi(s) (shaping is
        equivalent to initialising Q with Phi: Wiewiora 2003); ``q_init=-Phi`` undoes
        that. See docs/investigations/transformed-reward-optimism.md.
    seed:
        Seed or Generator for the exploration's randomness.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        planner: str = "ps",
        exploration: str = "boltzmann",
        gamma: float = 0.95,
        theta: float = 1e-4,
        tau: float | None = None,
        epsilon: float = 0.02,
        nu: float = 0.1,
        potential: Potential | None = None,
        q_init: float | npt.ArrayLike = 0.0,
        seed: SeedLike = None,
    ) -> None:
        self.n_states = c.check_size("n_states", n_states)
        self.n_actions = c.check_size("n_actions", n_actions)
        if planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
        self.planner_name = planner
        self.exploration_name = exploration
        self.model = TabularModel(self.n_states, self.n_actions)
        self.planner: PrioritizedSweeping | ValueIteration
        if planner == "ps":
            self.planner = PrioritizedSweeping(self.model, gamma, theta, q_init)
        else:
            self.planner = ValueIteration(self.model, gamma, theta, q_init)
        self.gamma = self.planner.gamma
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
        self._steps = 0

    def act(self, state: int) -> int:
        s = check_index("state", state, self.n_states)
        a = self.explorer.select(self.planner._q[s], s, self.rng)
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
        if isinstance(self.planner, PrioritizedSweeping):
            self.planner.promote(s, a)

    def action_probabilities(self) -> FloatArray:
        return self.explorer.probabilities(self.planner.q)

    def greedy_action(self, state: int) -> int:
        return c.greedy(self.planner._q[check_index("state", state, self.n_states)])

    def observe(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> None:
        """Add the (possibly transformed) experience to the model; PS promotes (s, a)."""
        s, a, r, s2, term = c.check_experience(
            self.n_states, self.n_actions, state, action, reward, next_state, terminated
        )
        if self.shaping is not None:
            r = self.shaping.transform(r, s, s2, term)
        self.model.update(s, a, r, s2, term)
        if isinstance(self.planner, PrioritizedSweeping):
            self.planner.promote(s, a)

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        return self.planner.plan(max_updates=max_updates, deadline=deadline)

    @property
    def q(self) -> FloatArray:
        return self.planner.q

    @property
    def updates(self) -> int:
        return self.planner.updates

    @property
    def steps(self) -> int:
        return self._steps

    def save(self, path: str | Path) -> None:
        from qorl.agents.persistence import save_agent

        save_agent(self, path)

    # --------------------------------------------------------- persistence hooks
    def _config(self) -> dict[str, Any]:
        cfg: dict[str, Any] = {
            "planner": self.planner_name,
            "exploration": self.exploration_name,
            "gamma": self.gamma,
            "theta": self.planner.theta,
            "tau": self.explorer.tau,
        }
        if self.exploration_name == "directed":
            cfg.update(epsilon=self.explorer.epsilon, nu=self.explorer.nu)  # type: ignore[union-attr]
        return cfg

    def _arrays(self) -> dict[str, np.ndarray]:
        arrays: dict[str, np.ndarray] = {"counters": np.array([self._steps], dtype=np.int64)}
        arrays.update({f"model.{k}": v for k, v in self.model.state_dict().items()})
        arrays.update({f"planner.{k}": v for k, v in self.planner.state_dict().items()})
        arrays.update({f"explorer.{k}": v for k, v in self.explorer.state_dict().items()})
        if self.shaping is not None:
            assert self.shaping.table is not None
            arrays["potential"] = self.shaping.table.copy()
        return arrays

    def _restore(self, arrays: dict[str, np.ndarray]) -> None:
        def part(prefix: str) -> dict[str, np.ndarray]:
            return {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}

        self.model = TabularModel.from_state_dict(self.n_states, self.n_actions, part("model."))
        self.planner.model = self.model
        self.planner.load_state_dict(part("planner."))
        self.explorer.load_state_dict(part("explorer."))
        counters = arrays["counters"]
        if counters.shape != (1,) or counters[0] < 0:
            raise ValueError(f"agent counters must be one step count >= 0, got {counters!r}")
        self._steps = int(counters[0])

    def __repr__(self) -> str:
        return (
            f"ModelBasedAgent(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"planner={self.planner!r}, explorer={self.explorer!r}, "
            f"shaping={self.shaping is not None})"
        )
