"""Type aliases shared across qorl (one module, as in Stable-Baselines3)."""

from __future__ import annotations

from typing import Any, TypeAlias, TypeVar

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
IntArray: TypeAlias = npt.NDArray[np.int64]
Int32Array: TypeAlias = npt.NDArray[np.int32]
BoolArray: TypeAlias = npt.NDArray[np.bool_]
UInt8Array: TypeAlias = npt.NDArray[np.uint8]

#: Anything a component accepts as a source of randomness: ``None`` (fresh entropy),
#: an ``int`` seed, a :class:`numpy.random.SeedSequence` or a ready
#: :class:`numpy.random.Generator`.
SeedLike: TypeAlias = "int | np.random.SeedSequence | np.random.Generator | None"


def as_generator(
    seed: int | np.random.SeedSequence | np.random.Generator | None,
) -> np.random.Generator:
    """Return a :class:`numpy.random.Generator` for ``seed`` (see :data:`SeedLike`)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and not isinstance(seed, (int, np.integer, np.random.SeedSequence)):
        raise ValueError(f"seed must be None, an int, a SeedSequence or a Generator, got {seed!r}")
    if isinstance(seed, (int, np.integer)) and seed < 0:
        raise ValueError(f"seed must be non-negative, got {seed!r}")
    return np.random.Generator(np.random.PCG64(seed))


_Array = TypeVar("_Array", bound="np.ndarray[Any, Any]")


def read_only(array: _Array) -> _Array:
    """A read-only view of ``array`` (how the model, planners and agents expose arrays)."""
    view = array.view()
    view.flags.writeable = False
    return view
