"""Continuous sensors as discrete states: per-dimension cuts, one integer per box.

A tabular learner needs one integer state per observation. For a ``Box`` observation
whose every dimension has finite bounds and should be cut into equal bins,
Gymnasium's own :class:`gymnasium.wrappers.DiscretizeObservation` does the job
(Gymnasium >= 1.2.1) and :func:`discretize` uses it. What it lacks, added here:

* **Edges per dimension** (the "boxes" of Michie & Chambers, 1968, *BOXES: an
  experiment in adaptive control*; the state aggregation of the quasi-online paper):
  dimension ``i`` is cut at the increasing values ``edges[i] = (e_1, ..., e_k)`` into
  ``k + 1`` intervals ``(-inf, e_1), [e_1, e_2), ..., [e_k, +inf)``. A reading outside
  the edges falls into the first or the last interval (clipping), so unbounded
  dimensions such as CartPole's velocities need no bounds, only cuts.
* **A plain encoder**, :class:`BoxEncoder`, whose :meth:`~BoxEncoder.encode` uses no
  Gymnasium and no numpy (a few comparisons per dimension), for a real robot's side of
  the wire protocol (``examples/robot_template.py``).

The index of a box is row-major over the dimensions (the first dimension varies
slowest), as in ``numpy.ravel_multi_index`` and Gymnasium's wrapper, so that
``BoxEncoder.uniform(low, high, bins)`` gives exactly Gymnasium's indices.

Example (CartPole's 162 boxes, :data:`CARTPOLE_BOXES`)::

    env = discretize(gym.make("CartPole-v1"), CARTPOLE_BOXES)
    env.observation_space          # Discrete(162)
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

#: The 162 boxes of Michie & Chambers (1968) for the cart-pole, in CartPole-v1's units
#: (metres, m/s, radians, rad/s): cart position cut at +-0.8 m (3 boxes), cart velocity
#: at +-0.5 m/s (3), pole angle at 0, +-1 and +-6 degrees (6), pole angular velocity
#: at +-50 degrees/s (3). The outer limits (2.4 m, 12 degrees) end CartPole-v1's
#: episodes, so the outer boxes are open-ended.
CARTPOLE_BOXES: tuple[tuple[float, ...], ...] = (
    (-0.8, 0.8),
    (-0.5, 0.5),
    tuple(math.radians(d) for d in (-6.0, -1.0, 0.0, 1.0, 6.0)),
    (math.radians(-50.0), math.radians(50.0)),
)

#: What :func:`discretize` accepts per dimension: a number of equal bins between the
#: dimension's finite bounds, or a sequence of increasing edges.
DimensionSpec = int | Sequence[float]


def _uniform_edges(low: Any, high: Any, bins: Any, dim: int) -> list[float]:
    """The inner edges of ``bins`` equal bins on ``[low, high]``, as Gymnasium's wrapper."""
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise ValueError(f"bins[{dim}] must be a positive integer, got {bins!r}")
    if not (np.isfinite(low) and np.isfinite(high) and low < high):
        raise ValueError(
            f"dimension {dim} needs finite bounds low < high for equal bins, got "
            f"[{low}, {high}]; give its edges instead"
        )
    return [float(e) for e in np.linspace(low, high, int(bins) + 1)[1:-1]]


class BoxEncoder:
    """Maps a real vector to one integer: the box it falls into.

    Parameters
    ----------
    edges:
        One sequence of strictly increasing, finite cut points per dimension
        (possibly empty: that dimension is ignored, one box). Dimension ``i`` gets
        ``len(edges[i]) + 1`` boxes; a value ``x`` lies in box ``j`` = the number of
        edges ``<= x`` (values below the first edge: box 0; above the last: the last
        box).

    Attributes
    ----------
    bins: tuple of boxes per dimension; ``n_states`` = their product.
    """

    def __init__(self, edges: Sequence[Sequence[float]]) -> None:
        if isinstance(edges, (str, bytes)) or not isinstance(edges, Sequence) or not edges:
            raise ValueError(
                f"edges must be a non-empty sequence of per-dimension edges, got {edges!r}"
            )
        cuts: list[tuple[float, ...]] = []
        for i, dim in enumerate(edges):
            try:
                values = tuple(float(e) for e in dim)
            except (TypeError, ValueError):
                raise ValueError(f"edges[{i}] must be a sequence of numbers, got {dim!r}") from None
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"edges[{i}] must be finite, got {values!r}")
            if any(b <= a for a, b in zip(values, values[1:], strict=False)):
                raise ValueError(f"edges[{i}] must be strictly increasing, got {values!r}")
            cuts.append(values)
        self.edges: tuple[tuple[float, ...], ...] = tuple(cuts)
        self.bins: tuple[int, ...] = tuple(len(c) + 1 for c in cuts)
        self.n_states: int = math.prod(self.bins)
        # strides of the row-major index: the last dimension varies fastest
        strides = [1] * len(self.bins)
        for i in range(len(self.bins) - 2, -1, -1):
            strides[i] = strides[i + 1] * self.bins[i + 1]
        self._strides = tuple(strides)
        self._plan = tuple(zip(self.edges, self._strides, strict=True))

    @classmethod
    def uniform(cls, low: Any, high: Any, bins: int | Sequence[int]) -> BoxEncoder:
        """Equal bins between finite bounds, with Gymnasium's edges (``linspace``).

        Gives the same index as ``gymnasium.wrappers.DiscretizeObservation`` for every
        observation, including those outside ``[low, high]`` (clipped).
        """
        lo = np.ravel(np.asarray(low))
        hi = np.ravel(np.asarray(high))
        if lo.shape != hi.shape or lo.size == 0:
            raise ValueError(f"low and high must have the same non-empty shape, got {lo} and {hi}")
        counts = [bins] * lo.size if isinstance(bins, (int, np.integer)) else list(bins)
        if len(counts) != lo.size:
            raise ValueError(f"bins must give one count per dimension ({lo.size}), got {bins!r}")
        return cls([_uniform_edges(lo[i], hi[i], n, i) for i, n in enumerate(counts)])

    @property
    def n_dims(self) -> int:
        return len(self.bins)

    def encode(self, observation: Sequence[float] | Any) -> int:
        """The index ``0 .. n_states-1`` of the box holding ``observation``.

        Accepts any sequence of ``n_dims`` numbers (a list, a tuple, a 1-D numpy array).
        Raises ValueError for a wrong length or a NaN.
        """
        if len(observation) != len(self._plan):
            raise ValueError(
                f"observation must have {len(self._plan)} values, got {len(observation)}"
            )
        index = 0
        for x, (cuts, stride) in zip(observation, self._plan, strict=True):
            value = float(x)
            if value != value:
                raise ValueError(f"observation contains NaN: {list(observation)!r}")
            index += bisect_right(cuts, value) * stride
        return index

    def boxes(self, index: int) -> tuple[int, ...]:
        """The per-dimension box numbers of ``index`` (inverse of the flattening)."""
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
            raise ValueError(f"index must be an integer, got {index!r}")
        if not 0 <= index < self.n_states:
            raise ValueError(f"index must lie in [0, {self.n_states}), got {index}")
        return tuple(int(index) // s % b for s, b in zip(self._strides, self.bins, strict=True))

    def bounds(self, index: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(lower, upper) corners of box ``index``; outer boxes extend to -inf / +inf."""
        lows, highs = [], []
        for j, cuts in zip(self.boxes(index), self.edges, strict=True):
            lows.append(cuts[j - 1] if j > 0 else -math.inf)
            highs.append(cuts[j] if j < len(cuts) else math.inf)
        return tuple(lows), tuple(highs)

    def center(self, index: int) -> tuple[float, ...]:
        """A representative point of box ``index``: the middle of each interval, or the
        outer edge itself for an open-ended interval (``encode(center(i)) == i``)."""
        point = []
        for lo, hi in zip(*self.bounds(index), strict=True):
            if math.isinf(lo) and math.isinf(hi):
                point.append(0.0)
            elif math.isinf(lo):
                point.append(hi - max(1.0, abs(hi)))
            elif math.isinf(hi):
                point.append(lo)
            else:
                point.append(0.5 * (lo + hi))
        return tuple(point)

    def __repr__(self) -> str:
        return f"BoxEncoder(bins={self.bins}, n_states={self.n_states})"


class BoxesObservation(gym.ObservationWrapper[Any, Any, Any]):
    """A Gymnasium wrapper: ``Box`` observations -> ``Discrete(encoder.n_states)``.

    Parameters
    ----------
    env:
        An env whose observation space is a ``Box`` with ``encoder.n_dims`` values.
    encoder:
        The :class:`BoxEncoder` (or per-dimension edges to build one).
    """

    def __init__(
        self, env: gym.Env[Any, Any], encoder: BoxEncoder | Sequence[Sequence[float]]
    ) -> None:
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(f"observation_space must be gymnasium.spaces.Box, got {space!r}")
        super().__init__(env)
        self.encoder = encoder if isinstance(encoder, BoxEncoder) else BoxEncoder(encoder)
        size = int(np.prod(space.shape))
        if size != self.encoder.n_dims:
            raise ValueError(
                f"the encoder has {self.encoder.n_dims} dimensions but the observation space "
                f"{space!r} has {size}"
            )
        self.observation_space = gym.spaces.Discrete(self.encoder.n_states)

    def observation(self, observation: Any) -> int:
        return self.encoder.encode(np.ravel(observation).tolist())


def discretize(
    env: gym.Env[Any, Any], spec: int | Sequence[DimensionSpec] | None = None
) -> gym.Env[Any, Any]:
    """``env`` with a ``Discrete`` observation space, ready for a tabular agent.

    ``spec`` says how to cut each dimension of a ``Box`` observation:

    * an integer ``n``: ``n`` equal bins on every dimension, all of which must have
      finite bounds: Gymnasium's ``DiscretizeObservation(env, bins=n)``;
    * a sequence with one entry per dimension, each a number of equal bins (that
      dimension's bounds must be finite) or a sequence of edges (see
      :class:`BoxEncoder`); all-integer entries also go to Gymnasium's wrapper,
      anything else to :class:`BoxesObservation`.

    An env whose observations are already ``Discrete`` is returned unchanged (then
    ``spec`` must be None). Any other observation space, or a ``Box`` without ``spec``,
    raises ValueError naming the space.
    """
    space = env.observation_space
    if isinstance(space, gym.spaces.Discrete):
        if spec is not None:
            raise ValueError(f"the observations are already discrete ({space!r}); drop the bins")
        return env
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(
            f"cannot discretize observation space {space!r}: only Box (continuous) and "
            "Discrete observations are supported"
        )
    if spec is None:
        raise ValueError(
            f"observation space {space!r} is continuous: give bins or edges per dimension"
        )
    low = np.ravel(space.low)
    high = np.ravel(space.high)
    n_dims = int(low.size)
    if isinstance(spec, bool):
        raise ValueError(f"spec must be an integer or one entry per dimension, got {spec!r}")
    dims: list[DimensionSpec] = (
        [int(spec)] * n_dims if isinstance(spec, (int, np.integer)) else list(spec)
    )
    if len(dims) != n_dims:
        raise ValueError(
            f"spec must have one entry per dimension of {space!r} ({n_dims}), got {len(dims)}"
        )
    edges: list[list[float]] = []
    counts: list[int] = []
    for i, dim in enumerate(dims):
        if isinstance(dim, (int, np.integer)) and not isinstance(dim, bool):
            counts.append(int(dim))
            edges.append(_uniform_edges(low[i], high[i], dim, i))
        elif isinstance(dim, Sequence) and not isinstance(dim, (str, bytes)):
            edges.append([float(e) for e in dim])
        else:
            raise ValueError(
                f"spec[{i}] must be a number of bins or a sequence of edges, got {dim!r}"
            )
    if len(counts) == n_dims:
        return gym.wrappers.DiscretizeObservation(env, bins=tuple(counts))
    return BoxesObservation(env, BoxEncoder(edges))
