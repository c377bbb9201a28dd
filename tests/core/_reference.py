"""Independent dense reference implementations for the core tests (plain numpy)."""

from __future__ import annotations

import numpy as np


def dense_model(
    n_states: int, n_actions: int, experiences: list[tuple[int, int, float, int, bool]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(P_nonterminal[s, a, s'] probabilities, R[s, a] expected reward, n[s, a] counts)."""
    counts = np.zeros((n_states, n_actions, n_states))
    reward_sum = np.zeros((n_states, n_actions))
    n = np.zeros((n_states, n_actions))
    for s, a, r, s2, term in experiences:
        n[s, a] += 1
        reward_sum[s, a] += r
        if not term:
            counts[s, a, s2] += 1
    safe = np.maximum(n, 1)
    return counts / safe[:, :, None], reward_sum / safe, n


def naive_value_iteration(
    p: np.ndarray,
    r: np.ndarray,
    n: np.ndarray,
    gamma: float,
    tol: float = 1e-13,
    max_iter: int = 100_000,
) -> np.ndarray:
    """Jacobi value iteration to the fixed point; unobserved pairs (n = 0) stay 0."""
    q = np.zeros_like(r)
    observed = n > 0
    for _ in range(max_iter):
        v = q.max(axis=1)
        q_new = np.where(observed, r + gamma * (p @ v), 0.0)
        if np.abs(q_new - q).max() < tol:
            return q_new
        q = q_new
    return q
