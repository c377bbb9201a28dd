"""The shared shell of the exploration benchmarks: a finite MDP given by its arrays.

Each benchmark file defines its true model as a pure function (``*_model()`` ->
:class:`TabularMDP`) and a thin :class:`TabularMDPEnv` subclass; this module samples
it. The true model stays readable (``env.unwrapped.mdp``) so that a benchmark can
compute the optimum exactly (``qorl.evaluation``-free: see ``optimal_gain``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from qorl._types import FloatArray


@dataclass(frozen=True)
class TabularMDP:
    """A finite MDP: ``transitions[s, a, s']`` = P(s' | s, a), ``rewards[s, a, s']`` the
    reward of that transition, ``start[s]`` the start distribution."""

    transitions: FloatArray
    rewards: FloatArray
    start: FloatArray

    @property
    def n_states(self) -> int:
        return int(self.transitions.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.transitions.shape[1])

    def expected_rewards(self) -> FloatArray:
        """r(s, a) = sum_s' P(s' | s, a) r(s, a, s')."""
        return np.asarray(np.einsum("ijk,ijk->ij", self.transitions, self.rewards))


def check_mdp(mdp: TabularMDP) -> TabularMDP:
    """``mdp`` if its arrays fit together and are distributions, else ValueError."""
    p, r, d = mdp.transitions, mdp.rewards, mdp.start
    if p.ndim != 3 or p.shape[0] != p.shape[2] or r.shape != p.shape or d.shape != p.shape[:1]:
        raise ValueError(
            f"an MDP needs transitions (S, A, S), rewards (S, A, S) and start (S,), got "
            f"{p.shape}, {r.shape}, {d.shape}"
        )
    if not (np.all(p >= 0) and np.allclose(p.sum(axis=2), 1.0) and np.isclose(d.sum(), 1.0)):
        raise ValueError("every P(. | s, a) and the start distribution must sum to 1")
    return mdp


def optimal_gain(mdp: TabularMDP, *, tol: float = 1e-9, max_sweeps: int = 1_000_000) -> float:
    """The optimal long-run average reward per step (the gain) of a unichain ``mdp``.

    Relative value iteration on the aperiodic transform P' = (P + I) / 2, which has the
    same stationary distributions (so the same gain) and converges for periodic chains
    too (Puterman 1994, Sec. 8.5.5); the gain of P is that of P'. Rewards of P' are the
    expected rewards of P, earned every step of P', so the gain is unchanged.
    """
    p = 0.5 * (mdp.transitions + np.eye(mdp.n_states)[:, None, :])
    r = mdp.expected_rewards()
    h = np.zeros(mdp.n_states)
    for _ in range(max_sweeps):
        q = r + p @ h
        v = q.max(axis=1)
        diff = v - h
        if float(diff.max() - diff.min()) <= tol * max(1.0, float(np.abs(r).max())):
            return float(0.5 * (diff.max() + diff.min()))
        h = v - v[0]
    raise ValueError(f"relative value iteration did not converge in {max_sweeps} sweeps")


class TabularMDPEnv(gym.Env[int, int]):
    """A Gymnasium env that samples :attr:`mdp` with ``self.np_random`` (continuing: it
    never terminates; the registered ids add the time limit of the benchmarks' runs)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, mdp: TabularMDP) -> None:
        self.mdp = check_mdp(mdp)
        self.observation_space = spaces.Discrete(mdp.n_states)  # type: ignore[assignment]
        self.action_space = spaces.Discrete(mdp.n_actions)  # type: ignore[assignment]
        r = mdp.rewards[mdp.transitions > 0]
        self.reward_range = (float(min(0.0, r.min())), float(max(0.0, r.max())))
        self._cumulative = np.cumsum(mdp.transitions, axis=2)
        self._state = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._state = int(self.np_random.choice(self.mdp.n_states, p=self.mdp.start))
        return self._state, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        if not self.action_space.contains(action):
            raise ValueError(f"action must be in {self.action_space}, got {action!r}")
        s, a = self._state, int(action)
        cumulative = self._cumulative[s, a]
        s2 = int(np.searchsorted(cumulative, self.np_random.random() * cumulative[-1], "right"))
        s2 = min(s2, self.mdp.n_states - 1)
        self._state = s2
        return s2, float(self.mdp.rewards[s, a, s2]), False, False, {}
