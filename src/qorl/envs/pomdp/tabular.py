"""A small POMDP given by its tables, as a Gymnasium env that emits the aliased observation.

The classic benchmarks of learning without state estimation (Littman, Cassandra &
Kaelbling 1995; Loch & Singh 1998) are finite POMDPs: hidden states ``s``, actions
``a``, a transition table ``T[s, a, s']``, a reward on entering ``s'`` and a
deterministic observation ``o(s')`` that several states share. :class:`TabularPOMDPEnv`
steps such a model and shows the agent only ``o(s)``; the hidden state is in
``info["state"]`` (for tests and diagnosis, never for the agent).

Because the model is known, the value of any *memoryless* policy (a table
``pi(a | o)``, the same in every state that looks alike) is computed exactly
(:meth:`TabularPOMDPEnv.policy_value`): the hidden-state chain under ``pi`` is the
Markov chain ``P_pi[s, s'] = sum_a pi(a | o(s)) T[s, a, s']``, so

    V_pi = (I - gamma P_pi^cont)^-1 r_pi,   J(pi) = mu . V_pi,

with ``r_pi[s] = sum_a pi(a | o(s)) sum_s' T[s, a, s'] R[s']``, ``P^cont`` the
transitions into non-terminal states and ``mu`` the start distribution. ``J`` is the
expected discounted return from the start, the quantity the agents' discount
``gamma`` makes them maximise; :meth:`policy_gradient` gives its exact gradient with
respect to softmax logits (the policy-gradient theorem for memoryless policies,
Jaakkola, Singh & Jordan 1995: ``dJ/dtheta[o, a] = sum_{s: o(s) = o} d(s) pi(a | o)
(Q(s, a) - V(s))`` with ``d`` the discounted occupancy of the hidden states).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from qorl._types import FloatArray, IntArray


class TabularPOMDPEnv(gym.Env[int, int]):
    """A finite POMDP with a deterministic observation of each hidden state.

    Parameters
    ----------
    transitions:
        ``T[s, a, s']``, each ``T[s, a]`` a distribution over next states.
    rewards:
        ``R[s']``, the reward on entering ``s'``.
    terminal:
        Boolean per state: entering it ends the episode (``terminated``).
    observations:
        ``o(s)`` per state, integers ``0 .. n_observations - 1`` (terminal states may
        share an observation with anything; they are never acted in).
    start:
        The start distribution ``mu`` over states (zero on terminal states).
    gamma:
        The discount of :meth:`policy_value` (the benchmark's objective).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's convention)

    def __init__(
        self,
        transitions: npt.ArrayLike,
        rewards: npt.ArrayLike,
        terminal: npt.ArrayLike,
        observations: npt.ArrayLike,
        start: npt.ArrayLike,
        gamma: float,
    ) -> None:
        self.T: FloatArray = np.asarray(transitions, dtype=np.float64)
        self.R: FloatArray = np.asarray(rewards, dtype=np.float64)
        self.terminal = np.asarray(terminal, dtype=bool)
        self.obs: IntArray = np.asarray(observations, dtype=np.int64)
        self.mu: FloatArray = np.asarray(start, dtype=np.float64)
        self.gamma = float(gamma)
        n, m, n2 = self.T.shape
        if n != n2 or self.R.shape != (n,) or self.terminal.shape != (n,) or self.obs.shape != (n,):
            raise ValueError("transitions, rewards, terminal and observations disagree in size")
        if not np.allclose(self.T.sum(axis=2), 1.0) or (self.T < 0).any():
            raise ValueError("every T[s, a] must be a probability distribution")
        if not np.isclose(self.mu.sum(), 1.0) or (self.mu[self.terminal] > 0).any():
            raise ValueError("start must be a distribution over non-terminal states")
        self.n_hidden, self.n_actions = n, m
        self.n_observations = int(self.obs.max()) + 1
        self.observation_space = gym.spaces.Discrete(self.n_observations)  # type: ignore[assignment]
        self.action_space = gym.spaces.Discrete(m)  # type: ignore[assignment]
        self._cum_T = np.cumsum(self.T, axis=2)
        self._cum_mu = np.cumsum(self.mu)
        self._state = 0

    def _draw(self, cumulative: FloatArray) -> int:
        u = float(self.np_random.random()) * float(cumulative[-1])
        return min(int(np.searchsorted(cumulative, u, side="right")), len(cumulative) - 1)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._state = self._draw(self._cum_mu)
        return int(self.obs[self._state]), {"state": self._state}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise ValueError(f"action must be in 0..{self.n_actions - 1}, got {action!r}")
        s2 = self._draw(self._cum_T[self._state, a])
        self._state = s2
        done = bool(self.terminal[s2])
        info: dict[str, Any] = {"state": s2}
        if done:
            info["is_success"] = bool(self.R[s2] > 0)
        return int(self.obs[s2]), float(self.R[s2]), done, False, info

    # ------------------------------------------------------------ exact evaluation
    def _check_policy(self, policy: npt.ArrayLike) -> FloatArray:
        pi = np.asarray(policy, dtype=np.float64)
        if pi.shape != (self.n_observations, self.n_actions):
            raise ValueError(
                f"a memoryless policy is a ({self.n_observations}, {self.n_actions}) table, "
                f"got shape {pi.shape}"
            )
        if (pi < 0).any() or not np.allclose(pi.sum(axis=1), 1.0):
            raise ValueError("every row of the policy must be a probability distribution")
        return pi

    def _solve(self, pi: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(V per state, Q per state and action, discounted occupancy d) of ``pi``."""
        cont = self.T * (~self.terminal)[None, None, :]
        expected_r = self.T @ self.R  # (s, a)
        per_state = pi[self.obs]  # (s, a): pi(a | o(s))
        live = ~self.terminal
        p_pi = np.einsum("sa,sat->st", per_state, cont)
        r_pi = (per_state * expected_r).sum(axis=1)
        eye = np.eye(self.n_hidden)
        a_mat = eye - self.gamma * p_pi
        a_mat[~live] = eye[~live]  # terminal states have no value and no future
        r_pi = np.where(live, r_pi, 0.0)
        v = np.linalg.solve(a_mat, r_pi)
        q = expected_r + self.gamma * cont @ v
        d = np.linalg.solve(a_mat.T, self.mu)
        return v, q, d

    def policy_value(self, policy: npt.ArrayLike) -> float:
        """J(pi) = mu . V_pi, the exact expected discounted return of the memoryless
        ``policy`` (an ``(n_observations, n_actions)`` table of probabilities)."""
        v, _, _ = self._solve(self._check_policy(policy))
        return float(self.mu @ v)

    def policy_gradient(self, policy: npt.ArrayLike) -> tuple[float, FloatArray]:
        """(J(pi), dJ/dtheta) for softmax logits theta with ``pi = softmax(theta)``:
        ``dJ/dtheta[o, a] = sum_{s: o(s) = o} d(s) pi(a | o) (Q(s, a) - V(s))``."""
        pi = self._check_policy(policy)
        v, q, d = self._solve(pi)
        live = ~self.terminal
        adv = (q - v[:, None]) * pi[self.obs] * np.where(live, d, 0.0)[:, None]
        grad = np.zeros_like(pi)
        np.add.at(grad, self.obs, adv)
        return float(self.mu @ v), grad

    def acting_observations(self) -> IntArray:
        """The observations of non-terminal states: where a policy's choice matters."""
        return np.unique(self.obs[~self.terminal])
