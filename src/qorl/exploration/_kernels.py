"""numba kernels for action selection (no input checking here)."""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def scaled_gap(value: float, m: float, tau: float) -> float:
    """(value - m) / tau for value <= m, also when value - m overflows to -inf.

    Then value and m are huge with opposite signs, and value / tau - m / tau is exact
    enough and never NaN (tau = inf gives 0: the uniform distribution).
    """
    d = value - m
    if d > -math.inf:
        return d / tau
    return value / tau - m / tau


@numba.njit(cache=True, inline="always")
def largest(values: np.ndarray) -> float:
    """max(values) of a non-empty array."""
    m = values[0]
    for i in range(1, values.shape[0]):
        if values[i] > m:
            m = values[i]
    return m


@numba.njit(cache=True)
def boltzmann_into(values: np.ndarray, tau: float, out: np.ndarray) -> None:
    """out[a] = exp((values[a] - max) / tau) / sum: the max is subtracted first, so the
    largest weight is exactly 1 and nothing overflows for any tau > 0 or value scale."""
    m = largest(values)
    total = 0.0
    for i in range(values.shape[0]):
        w = math.exp(scaled_gap(values[i], m, tau))
        out[i] = w
        total += w
    for i in range(values.shape[0]):
        out[i] /= total


@numba.njit(cache=True)
def boltzmann_sample(values: np.ndarray, tau: float, u: float) -> int:
    """Draw an index with probability proportional to exp(values / tau), u ~ U[0, 1)."""
    m = largest(values)
    total = 0.0
    for i in range(values.shape[0]):
        total += math.exp(scaled_gap(values[i], m, tau))
    target = u * total
    acc = 0.0
    last = 0
    for i in range(values.shape[0]):
        w = math.exp(scaled_gap(values[i], m, tau))
        if w > 0.0:
            last = i
            acc += w
            if target < acc:
                return i
    return last


@numba.njit(cache=True)
def directed_values(
    q_row: np.ndarray,
    counts: np.ndarray,
    last_tried: np.ndarray,
    step: int,
    epsilon: float,
    nu: float,
    out: np.ndarray,
) -> None:
    """out[a] = Q(s,a) + epsilon * sqrt(m(s,a) / n(s,a)), n = 0 replaced by nu.

    ``last_tried[a]`` is the step at which a was last tried in s, or -1 if never; then
    m = ``step`` (steps since the start of the run), else m = step - last_tried[a].
    """
    for a in range(q_row.shape[0]):
        m = step if last_tried[a] < 0 else step - last_tried[a]
        n = nu if counts[a] == 0 else float(counts[a])
        out[a] = q_row[a] + epsilon * math.sqrt(m / n)


@numba.njit(cache=True)
def boltzmann_table(q: np.ndarray, tau: float, out: np.ndarray) -> None:
    """out[s] = the Boltzmann distribution over q[s] for every row s (see boltzmann_into)."""
    for s in range(q.shape[0]):
        boltzmann_into(q[s], tau, out[s])


@numba.njit(cache=True)
def directed_table(
    q: np.ndarray,
    counts: np.ndarray,
    last_tried: np.ndarray,
    step: int,
    epsilon: float,
    nu: float,
    tau: float,
    out: np.ndarray,
) -> None:
    """out[s] = the Boltzmann distribution over Q_E(s, .) for every row s."""
    buf = np.empty(q.shape[1])
    for s in range(q.shape[0]):
        directed_values(q[s], counts[s], last_tried[s], step, epsilon, nu, buf)
        boltzmann_into(buf, tau, out[s])
