"""The bench's stand-in discretizer: a Box observation -> one Discrete state.

Used for the qorl methods and the textbook Q-learning on MountainCar and CartPole
until qorl ships its own wrapper (:func:`discretized` is the one place to switch, and
its second result, recorded in every run, names the discretizer). It is a uniform grid:
per dimension ``bins[i]`` equal cells between ``low[i]`` and ``high[i]``, values
outside clipped into the first or last cell, and the cell indices combined in C
order (last dimension fastest), as :class:`gymnasium.wrappers.DiscretizeObservation`
does (which cannot take CartPole's infinite bounds, hence explicit ones here).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np


class GridDiscretizer(gym.ObservationWrapper[int, Any, np.ndarray]):
    """Uniform grid over ``[low, high]`` with ``bins`` cells per dimension."""

    def __init__(
        self,
        env: gym.Env[np.ndarray, Any],
        low: Sequence[float],
        high: Sequence[float],
        bins: Sequence[int],
    ) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"GridDiscretizer needs a 1-D Box observation space, got {space!r}")
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.bins = np.asarray(bins, dtype=np.int64)
        dims = space.shape[0]
        if not (self.low.shape == self.high.shape == self.bins.shape == (dims,)):
            raise ValueError(f"low, high and bins must each have {dims} entries")
        if not (np.isfinite(self.low).all() and np.isfinite(self.high).all()):
            raise ValueError("low and high must be finite")
        if (self.high <= self.low).any() or (self.bins < 1).any():
            raise ValueError("need high > low and bins >= 1 in every dimension")
        self._width = (self.high - self.low) / self.bins
        self._strides = np.ones(dims, dtype=np.int64)
        for i in range(dims - 2, -1, -1):
            self._strides[i] = self._strides[i + 1] * self.bins[i + 1]
        self.observation_space = gym.spaces.Discrete(int(np.prod(self.bins)))  # type: ignore[assignment]

    def cell(self, observation: np.ndarray) -> np.ndarray:
        """Cell index per dimension."""
        raw = np.floor((np.asarray(observation, dtype=np.float64) - self.low) / self._width)
        return np.clip(raw, 0, self.bins - 1).astype(np.int64)

    def observation(self, observation: np.ndarray) -> int:
        return int(self.cell(observation) @ self._strides)


def discretized(
    env: gym.Env[Any, Any], low: Sequence[float], high: Sequence[float], bins: Sequence[int]
) -> tuple[gym.Env[Any, Any], str]:
    """``env`` with Discrete observations, and the name of the discretizer used."""
    return GridDiscretizer(env, low, high, bins), "bench stand-in (_peers.discretize)"
