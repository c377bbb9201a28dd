"""The six tasks of the comparison, as data: envs, thresholds, budgets, evaluation grid.

* ``cupfinder``: ``qorl/CupFinder-v0`` (cap 500). Reached when the held-out mean
  actions-to-target of the behaviour policy is <= 2 x the scripted controller's mean;
  separately, the training criterion of ``qorl reproduce`` (K = 50, F = 2).
* ``taxi``: ``Taxi-v4`` (cap 200); ``frozenlake8x8``: ``FrozenLake8x8-v1``, slippery
  (cap 200); ``cliffwalking``: ``CliffWalking-v1`` (cap 500, added). Reached when the
  exact return of the greedy policy is >= R* - 5% abs(R*).
* ``mountaincar``: ``MountainCar-v0`` (cap 200), ``cartpole``: ``CartPole-v1`` (cap
  500). Reached when the mean return of the greedy policy over 10 held-out episodes
  is >= -110, resp. >= 475.

R* is the best exact return over the cap of a stationary policy found by solving the
true model ``env.unwrapped.P`` (:func:`optimal_return`). "Greedy" is argmax Q for
qorl and the textbook Q-learning, SB3's ``deterministic=True`` for DQN and PPO.

Budgets differ between methods (they are listed per task); every method is
evaluated on one shared grid of interaction counts per task (:meth:`Task.grid`,
8 points per decade), so curves and "interactions to threshold" are compared at
common interaction counts, and each method's final return is at its own budget.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from _peers.discretize import CARTPOLE_BOXES, Edges, discretized, uniform_edges

#: Held-out evaluation episode k is ``reset(seed=EVAL_SEED_BASE + k)``; training resets
#: are seeded with 32-bit values, so no evaluation seed equals a training seed (and on
#: CupFinder these are the 50 layouts of ``qorl reproduce``'s held-out evaluation).
EVAL_SEED_BASE = 2**32

#: Grid points per decade of interactions.
GRID_PER_DECADE = 8


@dataclass(frozen=True)
class Task:
    """One task: how to build its env, judge a policy, and how long each method trains."""

    name: str
    env_id: str
    kind: str
    """``"toy"`` (Discrete, true model), ``"box"`` (Box observations) or ``"cupfinder"``."""
    qorl_budget: int
    """Interactions of every qorl method."""
    peer_budget: int
    """Interactions of the textbook Q-learning, and of SB3 where the zoo gives none."""
    eval_episodes: int
    grid_start: int
    make_kwargs: dict[str, Any] = field(default_factory=dict)
    threshold: float | None = None
    """Fixed threshold (box tasks); toy tasks compute theirs, CupFinder from the scripted
    controller."""
    discretization: Edges | None = None
    """Per-dimension edges of the boxes for the tabular methods on a Box task."""

    def make(self, *, tabular: bool) -> gym.Env[Any, Any]:
        """The env; with ``tabular`` a Box task is discretized (raw otherwise)."""
        env = gym.make(self.env_id, **self.make_kwargs)
        if tabular and self.discretization is not None:
            env, _ = discretized(env, self.discretization)
        return env

    def discretizer_name(self) -> str | None:
        if self.discretization is None:
            return None
        return discretized(gym.make(self.env_id, **self.make_kwargs), self.discretization)[1]

    def eval_seeds(self) -> list[int]:
        return [EVAL_SEED_BASE + k for k in range(self.eval_episodes)]

    def grid(self, budget: int) -> list[int]:
        """Evaluation points up to ``budget`` (always including it): ``grid_start *
        10**(k/8)`` rounded, the same points for every method of the task."""
        points = []
        k = 0
        while True:
            x = int(round(self.grid_start * 10 ** (k / GRID_PER_DECADE)))
            if x >= budget:
                break
            points.append(x)
            k += 1
        return sorted(set(points)) + [int(budget)]


TASKS: dict[str, Task] = {
    t.name: t
    for t in (
        Task("cupfinder", "qorl/CupFinder-v0", "cupfinder", 30_000, 60_000, 50, 500),
        Task("taxi", "Taxi-v4", "toy", 50_000, 100_000, 20, 100),
        Task(
            "frozenlake8x8",
            "FrozenLake8x8-v1",
            "toy",
            100_000,
            100_000,
            20,
            100,
            make_kwargs={"is_slippery": True, "max_episode_steps": 200},
        ),
        Task(
            "cliffwalking",
            "CliffWalking-v1",
            "toy",
            10_000,
            50_000,
            20,
            100,
            make_kwargs={"max_episode_steps": 500},
        ),
        Task(
            "mountaincar",
            "MountainCar-v0",
            "box",
            100_000,
            200_000,
            10,
            1000,
            threshold=-110.0,
            # position, velocity: 20 equal bins each on the observation space's bounds
            discretization=uniform_edges((-1.2, -0.07), (0.6, 0.07), (20, 20)),
        ),
        Task(
            "cartpole",
            "CartPole-v1",
            "box",
            100_000,
            100_000,
            10,
            1000,
            threshold=475.0,
            # the 162 boxes of Michie & Chambers (1968)
            discretization=CARTPOLE_BOXES,
        ),
    )
}


# ------------------------------------------------------------------ thresholds
def _greedy(q: np.ndarray) -> np.ndarray:
    policy = np.zeros_like(q)
    policy[np.arange(q.shape[0]), np.argmax(q, axis=1)] = 1.0
    return policy


def optimal_return(env: gym.Env[Any, Any], horizon: int) -> dict[str, Any]:
    """Best exact return over ``horizon`` steps of a stationary policy, from the true model.

    Candidates: the optimal policies of the discounted problem for gamma in 0.9 ..
    0.99999 (policy iteration) and the first-stage policy of the undiscounted
    finite-horizon optimum; each is scored by :func:`qorl.evaluation.exact_return`.
    Also returns the finite-horizon optimum itself (non-stationary: an upper bound).
    """
    from qorl.evaluation import exact_return, model_arrays

    reward, cont, _, mu = model_arrays(env)
    n_s = mu.shape[0]
    candidates: dict[str, float] = {}
    for gamma in (0.9, 0.95, 0.99, 0.999, 0.9999, 0.99999):
        actions = np.zeros(n_s, dtype=np.int64)  # policy iteration, exact evaluation
        for _ in range(10_000):
            rows = np.arange(n_s)
            v = np.linalg.solve(np.eye(n_s) - gamma * cont[rows, actions], reward[rows, actions])
            q = reward + gamma * cont @ v
            better = q[rows, actions] < q.max(axis=1) - 1e-10
            if not better.any():
                break
            actions = np.where(better, np.argmax(q, axis=1), actions)
        candidates[f"policy iteration gamma={gamma}"] = exact_return(
            env, _greedy(q), horizon=horizon
        )
    v = np.zeros(mu.shape[0])
    for _ in range(horizon):
        q = reward + cont @ v
        v = q.max(axis=1)
    bound = float(mu @ v)
    candidates["finite-horizon first stage"] = exact_return(env, _greedy(q), horizon=horizon)
    best = max(candidates, key=lambda k: candidates[k])
    return {
        "optimal_return": candidates[best],
        "policy": best,
        "candidates": candidates,
        "nonstationary_bound": bound,
    }


def toy_threshold(optimal: float) -> float:
    """Within 5% of the optimal return: ``R* - 0.05 * abs(R*)``."""
    return optimal - 0.05 * abs(optimal)
