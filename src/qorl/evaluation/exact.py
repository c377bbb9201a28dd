"""Exact dynamic programming on a toy-text env's true model: returns and optimal policies.

For environments that expose their true model the way Gymnasium's toy-text envs do
(``env.unwrapped.P[s][a]`` a list of ``(probability, next_state, reward, terminated)``,
and ``env.unwrapped.initial_state_distrib``):

* :func:`exact_return` gives the expected undiscounted return of a stationary policy
  over a horizon of H steps by dynamic programming, V_0 = 0,
  V_k = r_pi + P_pi^cont V_{k-1}, return = mu . V_H (what
  :func:`qorl.evaluation.monte_carlo.evaluate` reports beside its Monte-Carlo mean);
* :func:`discounted_optimal_policy` (policy iteration), :func:`finite_horizon_optimum`
  (backward induction, an upper bound for every stationary policy) and
  :func:`best_stationary_return` (the best gamma-optimal policy over the horizon) say
  what is attainable.

Nothing here runs an episode or draws a random number.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from qorl._types import FloatArray, IntArray
from qorl._validation import check_positive_int


def has_model(env: gym.Env[Any, Any]) -> bool:
    """True if ``env.unwrapped`` exposes ``P`` and ``initial_state_distrib`` (toy-text)."""
    inner = env.unwrapped
    return isinstance(getattr(inner, "P", None), dict) and hasattr(inner, "initial_state_distrib")


def model_arrays(env: gym.Env[Any, Any]) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The true model of a toy-text env as dense arrays.

    Returns ``(reward, cont, terminal_prob, mu)``: ``reward[s, a]`` the expected
    immediate reward, ``cont[s, a, s']`` the probability of moving to s' *without*
    terminating, ``terminal_prob[s, a]`` the probability of terminating, ``mu`` the
    initial state distribution.
    """
    if not has_model(env):
        raise ValueError(
            "the env exposes no model (env.unwrapped.P and initial_state_distrib, as "
            "Gymnasium's toy-text envs)"
        )
    inner: Any = env.unwrapped  # a toy-text env: P and initial_state_distrib (checked above)
    transitions: dict[int, dict[int, list[tuple[float, int, float, bool]]]] = inner.P
    mu = np.asarray(inner.initial_state_distrib, dtype=np.float64)
    n_s = mu.shape[0]
    n_a = len(transitions[0])
    reward = np.zeros((n_s, n_a))
    cont = np.zeros((n_s, n_a, n_s))
    term = np.zeros((n_s, n_a))
    for s in range(n_s):
        for a in range(n_a):
            for p, s2, r, done in transitions[s][a]:
                reward[s, a] += p * r
                if done:
                    term[s, a] += p
                else:
                    cont[s, a, int(s2)] += p
    return reward, cont, term, mu


def exact_return(env: gym.Env[Any, Any], probabilities: FloatArray, *, horizon: int) -> float:
    """Expected undiscounted return of a stationary policy over ``horizon`` steps.

    ``probabilities[s, a]`` = pi(a | s). Finite-horizon policy evaluation on the env's
    true model (see the module docstring); raises ValueError if the env exposes none.
    """
    h = check_positive_int("horizon", horizon)
    reward, cont, _, mu = model_arrays(env)
    pi = np.asarray(probabilities, dtype=np.float64)
    if pi.shape != reward.shape:
        raise ValueError(f"probabilities must have shape {reward.shape}, got {pi.shape}")
    r_pi = np.einsum("sa,sa->s", pi, reward)
    p_pi = np.einsum("sa,sat->st", pi, cont)
    v = np.zeros(mu.shape[0])
    for _ in range(h):
        v = r_pi + p_pi @ v
    value = float(mu @ v)
    if not math.isfinite(value):
        raise ValueError("the exact return is not finite")
    return value


# ------------------------------------------------------------- optimal policies
def discounted_optimal_policy(env: gym.Env[Any, Any], gamma: float) -> IntArray:
    """A gamma-optimal deterministic stationary policy of the env's true model.

    Policy iteration with exact evaluation, V = (I - gamma P_pi)^-1 r_pi (a linear
    solve, so gamma may be close to 1), switching an action only for a gain above
    1e-12 relative; at the end each state takes the lowest-index action whose
    Q(s, a) is within that tolerance of the best (as agents break ties).
    """
    if not isinstance(gamma, (int, float)) or not 0.0 <= float(gamma) < 1.0:
        raise ValueError(f"gamma must be a number in [0, 1), got {gamma!r}")
    reward, cont, _, _ = model_arrays(env)
    n_s = reward.shape[0]
    rows = np.arange(n_s)
    policy = np.zeros(n_s, dtype=np.int64)
    eye = np.eye(n_s)
    q = reward
    for _ in range(10 * n_s * reward.shape[1] + 10):
        v = np.linalg.solve(eye - gamma * cont[rows, policy], reward[rows, policy])
        q = reward + gamma * (cont @ v)
        best = q.max(axis=1)
        tol = 1e-12 * np.maximum(1.0, np.abs(best))
        improve = q[rows, policy] < best - tol
        if not improve.any():
            break
        policy[improve] = np.argmax(q[improve], axis=1)
    best = q.max(axis=1)
    tol = 1e-12 * np.maximum(1.0, np.abs(best))
    return np.argmax(q >= (best - tol)[:, None], axis=1).astype(np.int64)


def finite_horizon_optimum(env: gym.Env[Any, Any], *, horizon: int) -> float:
    """The best expected undiscounted return over ``horizon`` steps of *any* policy
    (non-stationary: the action may depend on the steps left), by backward induction
    V_k = max_a (r + P^cont V_{k-1}); an upper bound for every stationary policy."""
    h = check_positive_int("horizon", horizon)
    reward, cont, _, mu = model_arrays(env)
    v = np.zeros(mu.shape[0])
    for _ in range(h):
        v = (reward + cont @ v).max(axis=1)
    return float(mu @ v)


#: The discount factors :func:`best_stationary_return` tries: 1 - 10^-k for k from 1
#: to 5 in steps of 1/4 (0.9 ... 0.99999), plus the paper's 0.95.
GAMMA_GRID: tuple[float, ...] = tuple(
    sorted({0.95, *(round(1.0 - 10.0 ** (-k / 4), 12) for k in range(4, 21))})
)


@dataclass(frozen=True)
class StationaryOptimum:
    """What :func:`best_stationary_return` found."""

    value: float
    """The best exact horizon-H return among the gamma-optimal policies tried."""
    gamma: float
    """The discount factor of the policy that attains it (the smallest, if several)."""
    policy: IntArray
    """That policy (an action per state)."""
    per_gamma: dict[float, float]
    """The exact horizon-H return of the gamma-optimal policy for each gamma tried."""


def best_stationary_return(
    env: gym.Env[Any, Any], *, horizon: int, gammas: Sequence[float] = GAMMA_GRID
) -> StationaryOptimum:
    """The best horizon-``horizon`` return among gamma-optimal deterministic policies.

    For each gamma, :func:`discounted_optimal_policy`; its exact undiscounted return
    over the horizon (:func:`exact_return`); the best of them. A practical definition
    of "the optimal stationary policy's return" on a toy-text task: the best
    stationary policy over a finite horizon is not a dynamic-programming problem, and
    :func:`finite_horizon_optimum` bounds it from above.
    """
    h = check_positive_int("horizon", horizon)
    reward, _, _, _ = model_arrays(env)
    n_a = reward.shape[1]
    per_gamma: dict[float, float] = {}
    best: tuple[float, float, IntArray] | None = None
    for gamma in gammas:
        policy = discounted_optimal_policy(env, gamma)
        value = exact_return(env, np.eye(n_a)[policy], horizon=h)
        per_gamma[float(gamma)] = value
        if best is None or value > best[0] + 1e-12 * max(1.0, abs(best[0])):
            best = (value, float(gamma), policy)
    if best is None:
        raise ValueError("gammas must not be empty")
    return StationaryOptimum(best[0], best[1], best[2], per_gamma)
