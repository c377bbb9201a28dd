"""Box observations -> one Discrete state for the tabular methods (MountainCar, CartPole).

:func:`discretized` uses qorl's own wrapper, ``qorl.envs.discretize.discretize``, when
the installed qorl has it, and otherwise the stand-in :class:`EdgesDiscretizer`
below; its second result, recorded in every run, names the one used. Both cut
dimension ``i`` at increasing edges ``e_1 < ... < e_k`` into ``k + 1`` intervals
(a value ``x`` is in interval ``j`` = the number of edges ``<= x``; values beyond the
outer edges fall into the outer intervals) and number the boxes row-major (last
dimension fastest), so for the same edges they give the same states:

* MountainCar: 20 equal bins per dimension between the observation space's bounds
  (the edges of ``gymnasium.wrappers.DiscretizeObservation(env, bins=20)``);
* CartPole: the 162 boxes of Michie & Chambers (1968), *BOXES: an experiment in
  adaptive control*: cart position cut at +-0.8 m, cart velocity at +-0.5 m/s, pole
  angle at 0, +-1 and +-6 degrees, pole angular velocity at +-50 degrees/s.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

Edges = tuple[tuple[float, ...], ...]

CARTPOLE_BOXES: Edges = (
    (-0.8, 0.8),
    (-0.5, 0.5),
    tuple(math.radians(d) for d in (-6.0, -1.0, 0.0, 1.0, 6.0)),
    (math.radians(-50.0), math.radians(50.0)),
)


def uniform_edges(low: Sequence[float], high: Sequence[float], bins: Sequence[int]) -> Edges:
    """The inner edges of equal bins (``numpy.linspace``, as Gymnasium's wrapper)."""
    return tuple(
        tuple(float(e) for e in np.linspace(lo, hi, int(n) + 1)[1:-1])
        for lo, hi, n in zip(low, high, bins, strict=True)
    )


class EdgesDiscretizer(gym.ObservationWrapper[int, Any, np.ndarray]):
    """Boxes given by per-dimension edges (see the module docstring)."""

    def __init__(self, env: gym.Env[np.ndarray, Any], edges: Edges) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"EdgesDiscretizer needs a 1-D Box observation space, got {space!r}")
        if len(edges) != space.shape[0]:
            raise ValueError(f"edges must have {space.shape[0]} entries, got {len(edges)}")
        for i, cuts in enumerate(edges):
            if any(b <= a for a, b in zip(cuts, cuts[1:], strict=False)):
                raise ValueError(f"edges[{i}] must be strictly increasing, got {cuts!r}")
        self.edges = tuple(tuple(float(e) for e in cuts) for cuts in edges)
        self.bins = tuple(len(cuts) + 1 for cuts in self.edges)
        strides = [1] * len(self.bins)
        for i in range(len(self.bins) - 2, -1, -1):
            strides[i] = strides[i + 1] * self.bins[i + 1]
        self._strides = tuple(strides)
        self.observation_space = gym.spaces.Discrete(math.prod(self.bins))

    def observation(self, observation: np.ndarray) -> int:
        values = np.ravel(observation)
        return sum(
            bisect_right(cuts, float(x)) * stride
            for cuts, stride, x in zip(self.edges, self._strides, values, strict=True)
        )


def discretized(env: gym.Env[Any, Any], edges: Edges) -> tuple[gym.Env[Any, Any], str]:
    """``env`` with Discrete observations cut at ``edges``, and the discretizer's name."""
    try:
        from qorl.envs.discretize import discretize
    except ImportError:
        return EdgesDiscretizer(env, edges), "bench stand-in (_peers.discretize)"
    return discretize(env, [list(cuts) for cuts in edges]), "qorl.envs.discretize"
