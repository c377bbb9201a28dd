"""The benchmark tasks, their exact evaluation from the true model, and the optimum.

Tasks (name -> Gymnasium env with its time limit H):

* ``taxi``    Taxi-v4, H = 200
* ``cliff``   CliffWalking-v1, H = 500 (the registry sets no limit)
* ``fl4``     FrozenLake-v1 4x4, slippery, H = 100
* ``fl8``     FrozenLake-v1 8x8, slippery, H = 200
* ``mcar``    MountainCar-v0 (H = 200), observations discretized (see ``MCAR_BINS``)
* ``cpole``   CartPole-v1 (H = 500), observations discretized (see ``CPOLE_EDGES``)

``NAME@x100`` / ``NAME@x0.01`` multiply every reward by 100 / 0.01.

Exact evaluation (toy-text tasks, which expose the true model ``env.unwrapped.P``)
---------------------------------------------------------------------------------
For a stationary deterministic policy pi the expected undiscounted return over the
time limit H from the initial state distribution d0 is

    V_0 = 0,  V_k(s) = sum_s' p(s'|s,pi(s)) [ r(s,pi(s),s') + (1 - term) V_{k-1}(s') ],
    J(pi) = d0 . V_H,

i.e. finite-horizon dynamic programming over the env's time limit (a truncation
after H actions ends the return; a terminal transition contributes its reward only).

"Optimal" is J* = max over stationary deterministic policies of J(pi). It is found as
the best of (a) the gamma-optimal policies for a grid of gammas up to 1 - 1e-9 and
the stationary versions of every stage policy of the non-stationary H-step optimum,
then (b) a coordinate ascent from that best policy (change one state's action at a
time while J strictly increases). (b) gives a local optimum, so the non-stationary
H-step optimum V*_H (backward induction, an upper bound for every stationary policy)
is reported beside it.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

HERE = Path(__file__).resolve().parent

TOY = ("taxi", "cliff", "fl4", "fl8")
CONTROL = ("mcar", "cpole")

#: Interactions per task (the benchmark's budgets).
BUDGET = {"taxi": 20_000, "cliff": 5_000, "fl4": 20_000, "fl8": 100_000,
          "mcar": 50_000, "cpole": 50_000, "cup": 30_000}


def split_name(task: str) -> tuple[str, float]:
    """'fl4@x100' -> ('fl4', 100.0)."""
    if "@x" in task:
        base, factor = task.split("@x")
        return base, float(factor)
    return task, 1.0


# ----------------------------------------------------------------- discretizers
#: MountainCar: uniform bins on the finite bounds (position [-1.2, 0.6], velocity
#: [-0.07, 0.07]); (n_position_bins, n_velocity_bins).
MCAR_BINS = (20, 20)

#: CartPole: interior bin edges per dimension (x, x_dot, theta, theta_dot); values
#: beyond the outer edges fall into the outer bins (clipping). BOXES-like (Michie &
#: Chambers 1968 use x: +-0.8, x_dot: +-0.5, theta: 0, +-1 deg, +-6 deg, theta_dot:
#: +-50 deg/s: 3 x 3 x 6 x 3 = 162 boxes).
_DEG = np.pi / 180.0
CPOLE_LAYOUTS: dict[str, tuple[tuple[float, ...], ...]] = {
    "boxes": (
        (-0.8, 0.8),
        (-0.5, 0.5),
        (-6 * _DEG, -1 * _DEG, 0.0, 1 * _DEG, 6 * _DEG),
        (-50 * _DEG, 50 * _DEG),
    ),
    "mid": (
        (-0.8, 0.8),
        (-0.5, 0.5),
        (-6 * _DEG, -3 * _DEG, -1 * _DEG, 0.0, 1 * _DEG, 3 * _DEG, 6 * _DEG),
        (-50 * _DEG, -15 * _DEG, 0.0, 15 * _DEG, 50 * _DEG),
    ),
    "fine": (
        (-1.6, -0.8, 0.0, 0.8, 1.6),
        (-1.0, -0.5, 0.0, 0.5, 1.0),
        (-6 * _DEG, -3 * _DEG, -1 * _DEG, 0.0, 1 * _DEG, 3 * _DEG, 6 * _DEG),
        (-100 * _DEG, -50 * _DEG, -15 * _DEG, 0.0, 15 * _DEG, 50 * _DEG, 100 * _DEG),
    ),
}


class EdgesDiscretizer(gym.ObservationWrapper[int, Any, np.ndarray]):
    """Box observation -> one Discrete index from per-dimension interior edges.

    Dimension i has len(edges[i]) + 1 bins; ``np.searchsorted(edges, x, 'right')``
    puts x in its bin, so values beyond the outer edges are clipped to the outer bins.
    """

    def __init__(self, env: gym.Env[np.ndarray, Any], edges: tuple[tuple[float, ...], ...]):
        super().__init__(env)
        self.edges = [np.asarray(e, dtype=np.float64) for e in edges]
        self.sizes = [e.size + 1 for e in self.edges]
        self.observation_space = gym.spaces.Discrete(int(np.prod(self.sizes)))

    def observation(self, observation: np.ndarray) -> int:
        idx = 0
        for e, n, x in zip(self.edges, self.sizes, observation, strict=True):
            idx = idx * n + int(np.searchsorted(e, float(x), side="right"))
        return idx


def uniform_edges(low: float, high: float, n: int) -> tuple[float, ...]:
    return tuple(float(x) for x in np.linspace(low, high, n + 1)[1:-1])


def make_env(task: str, cpole_layout: str = "boxes", mcar_bins: tuple[int, int] = MCAR_BINS,
             ) -> gym.Env[Any, Any]:
    base, factor = split_name(task)
    env: gym.Env[Any, Any]
    if base == "taxi":
        env = gym.make("Taxi-v4")
    elif base == "cliff":
        env = gym.make("CliffWalking-v1", max_episode_steps=500)
    elif base == "fl4":
        env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    elif base == "fl8":
        env = gym.make("FrozenLake8x8-v1", is_slippery=True)
    elif base == "mcar":
        env = EdgesDiscretizer(
            gym.make("MountainCar-v0"),
            (uniform_edges(-1.2, 0.6, mcar_bins[0]), uniform_edges(-0.07, 0.07, mcar_bins[1])),
        )
    elif base == "cpole":
        env = EdgesDiscretizer(gym.make("CartPole-v1"), CPOLE_LAYOUTS[cpole_layout])
    else:
        raise ValueError(f"unknown task {task!r}")
    if factor != 1.0:
        env = gym.wrappers.TransformReward(env, lambda r: factor * r)
    return env


def horizon(task: str) -> int:
    return {"taxi": 200, "cliff": 500, "fl4": 100, "fl8": 200, "mcar": 200, "cpole": 500,
            "cup": 500}[split_name(task)[0]]


# ------------------------------------------------------------- the true model
class TrueModel:
    """Dense arrays of ``env.unwrapped.P``: T[s, a, s'] (continuing mass only), R[s, a]."""

    def __init__(self, task: str) -> None:
        base, factor = split_name(task)
        env = make_env(base)
        P = env.unwrapped.P  # type: ignore[attr-defined]
        n_s, n_a = env.observation_space.n, env.action_space.n  # type: ignore[attr-defined]
        self.T = np.zeros((n_s, n_a, n_s))
        self.R = np.zeros((n_s, n_a))
        for s in range(n_s):
            for a in range(n_a):
                for p, s2, r, term in P[s][a]:
                    self.R[s, a] += p * r * factor
                    if not term:
                        self.T[s, a, s2] += p
        self.d0 = np.asarray(env.unwrapped.initial_state_distrib, dtype=np.float64)  # type: ignore[attr-defined]
        self.H = horizon(task)
        self.n_states, self.n_actions = n_s, n_a

    def policy_return(self, pi: np.ndarray, H: int | None = None) -> float:
        """Exact H-step expected return of the stationary policy pi from d0."""
        H = self.H if H is None else H
        idx = np.arange(self.n_states)
        T, R = self.T[idx, pi], self.R[idx, pi]
        v = np.zeros(self.n_states)
        for _ in range(H):
            v = R + T @ v
        return float(self.d0 @ v)

    def horizon_optimum(self) -> tuple[float, list[np.ndarray]]:
        """Non-stationary H-step optimum d0 . V*_H and the stage policies."""
        v = np.zeros(self.n_states)
        stages = []
        for _ in range(self.H):
            q = self.R + self.T @ v
            stages.append(q.argmax(axis=1))
            v = q.max(axis=1)
        return float(self.d0 @ v), stages

    def gamma_optimal(self, gamma: float, tol: float = 1e-12) -> np.ndarray:
        """The gamma-optimal stationary policy (value iteration; ties to the lowest index)."""
        q = np.zeros((self.n_states, self.n_actions))
        if gamma >= 1.0:
            raise ValueError("gamma < 1 needed")
        for _ in range(10_000_000):
            q_new = self.R + gamma * self.T @ q.max(axis=1)
            diff = np.abs(q_new - q).max()
            q = q_new
            if diff < tol * max(1.0, np.abs(q).max()):
                break
        # ties within 1e-9 relative go to the lowest index
        best = q.max(axis=1, keepdims=True)
        near = q >= best - 1e-9 * max(1.0, float(np.abs(q).max()))
        return near.argmax(axis=1)


GAMMAS = (0.9, 0.95, 0.99, 0.995, 0.998, 0.999, 0.9999)


def compute_optimum(task: str) -> dict[str, Any]:
    m = TrueModel(task)
    upper, stages = m.horizon_optimum()
    cands: dict[str, np.ndarray] = {}
    for g in GAMMAS + (1 - 1e-6, 1 - 1e-9):
        cands[f"gamma={g}"] = m.gamma_optimal(g)
    for k in (0, m.H // 4, m.H // 2, m.H - 1):
        cands[f"stage{k}"] = stages[k]
    scores = {k: m.policy_return(p) for k, p in cands.items()}
    start = max(scores, key=lambda k: scores[k])
    pi = cands[start].copy()
    best = scores[start]
    improved = True
    passes = 0
    while improved and passes < 50:
        improved = False
        passes += 1
        for s in range(m.n_states):
            for a in range(m.n_actions):
                if a == pi[s]:
                    continue
                old = pi[s]
                pi[s] = a
                j = m.policy_return(pi)
                if j > best + 1e-12 * max(1.0, abs(best)):
                    best, improved = j, True
                else:
                    pi[s] = old
    gamma_table = {str(g): scores[f"gamma={g}"] for g in GAMMAS}
    return {
        "task": task,
        "H": m.H,
        "optimum_stationary": best,
        "optimum_policy": pi.tolist(),
        "start_candidate": start,
        "coordinate_ascent_passes": passes,
        "upper_bound_nonstationary": upper,
        "gamma_optimal_returns": gamma_table,
        "gamma_1-1e-6": scores[f"gamma={1 - 1e-6}"],
        "gamma_1-1e-9": scores[f"gamma={1 - 1e-9}"],
        "uniform_random": _uniform_return(m),
    }


def _uniform_return(m: TrueModel) -> float:
    T, R = m.T.mean(axis=1), m.R.mean(axis=1)
    v = np.zeros(m.n_states)
    for _ in range(m.H):
        v = R + T @ v
    return float(m.d0 @ v)


@functools.cache
def optimum(task: str) -> float:
    """J* of a toy-text task (from optimal.json, written by optimal.py)."""
    base, factor = split_name(task)
    data = json.loads((HERE / "optimal.json").read_text())
    return float(data[base]["optimum_stationary"]) * factor


def reached(j: float, j_star: float, frac: float = 0.95) -> bool:
    """'95% of optimal': J >= J* - (1 - frac) |J*| (for J* < 0: cost at most 5% above)."""
    return j >= j_star - (1.0 - frac) * abs(j_star)
