"""Every input check of qorl's public API, in one place.

Public functions and constructors call these before they hand anything to a numba
kernel (kernels trust their input). Each check returns the value normalised (a
plain ``int``, ``float`` or a contiguous array) or raises a one-line ``ValueError``
that names the parameter and the bad value, so nothing is ever half-updated.

This is a base module: it imports nothing of qorl but :mod:`qorl._types`, so every
layer may use it (see ``docs/architecture.md``).
"""

from __future__ import annotations

import math
from typing import Any, TypeGuard

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from qorl._types import BoolArray, FloatArray, IntArray

#: The discount used wherever none is given and no horizon is known: planners,
#: shaping and agents (0.99, an effective horizon 1 / (1 - gamma) of 100 steps, as
#: deep-RL libraries default to). :func:`qorl.make_agent` with an env that has a time
#: limit H uses 1 - 1/H instead; the paper's 0.95 (a horizon of 20) caps long tasks
#: (docs/defaults.md, "The discount"). It lives in this base module because planning
#: and shaping both need it and neither layer may import the other.
DEFAULT_GAMMA: float = 0.99

#: Largest accepted |reward| (and |potential|, |q_init|). With every reward, every
#: potential value and the initial Q within 1e100, a shaped reward is within 3e100,
#: so |Q| stays below 3e100 times the effective horizon: min(1 / (1 - gamma), the
#: number of backups). 1 / (1 - gamma) <= 1e16 for any float64 gamma < 1, and the
#: sums the model keeps (n(s, a) rewards, n(s, a) successor values) stay below
#: 1e140 for any count a computer can reach, far from the float64 limit 1.8e308. A
#: larger reward (1e308) is refused: it would make Q infinite or NaN after a few
#: backups. The bound is generous; real rewards are many orders of magnitude smaller.
MAX_ABS_REWARD: float = 1e100

#: Stand-in for "no limit" on the number of backups of a ``plan`` call.
UNLIMITED = 2**62

_REAL = (int, float, np.integer, np.floating)


def show(value: object) -> str:
    """repr of a value, with numpy scalars shown as plain Python numbers."""
    return repr(value.item()) if isinstance(value, np.generic) else repr(value)


def _is_real(value: object) -> TypeGuard[int | float | np.integer[Any] | np.floating[Any]]:
    """A real number, and not a bool (``True`` is an int to Python, not a number here)."""
    return isinstance(value, _REAL) and not isinstance(value, (bool, np.bool_))


def _is_integer(value: object) -> TypeGuard[int | np.integer[Any]]:
    """An integer, and not a bool."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


# ------------------------------------------------------------------- integers
def check_positive_int(name: str, value: object) -> int:
    """``value`` as an int if it is an integer >= 1 (a size or a count)."""
    if not _is_integer(value) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {show(value)}")
    return int(value)


def check_nonnegative_int(name: str, value: object) -> int:
    """``value`` as an int if it is an integer >= 0."""
    if not _is_integer(value) or value < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {show(value)}")
    return int(value)


def check_index(name: str, value: object, size: int) -> int:
    """``value`` as an int if it is an integer in ``[0, size)`` (a state or an action)."""
    if not _is_integer(value) or not 0 <= value < size:
        raise ValueError(f"{name} must be an integer in [0, {size}), got {show(value)}")
    return int(value)


def check_bool(name: str, value: object) -> bool:
    """``value`` as a bool if it is a Python or numpy bool (not 0/1, not None)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a bool, got {show(value)}")
    return bool(value)


# ------------------------------------------------------------------ real numbers
def _bound(x: float) -> str:
    return f"{x:g}"


def _describe(
    name: str, low: float, high: float, low_open: bool, high_open: bool, finite: bool
) -> str:
    if math.isfinite(high) and low == -high and not (low_open or high_open):
        return f"a finite number with |{name}| <= {_bound(high)}"
    if math.isfinite(low) and math.isfinite(high):
        return (
            f"a number in {'(' if low_open else '['}{_bound(low)}, {_bound(high)}"
            f"{')' if high_open else ']'}"
        )
    kind = "a finite number" if finite else "a number"
    if math.isfinite(low):
        return f"{kind} {'>' if low_open else '>='} {_bound(low)}"
    if math.isfinite(high):
        return f"{kind} {'<' if high_open else '<='} {_bound(high)}"
    return "a finite real number" if finite else "a real number"


def check_real(
    name: str,
    value: object,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
    high_open: bool = False,
    finite: bool = False,
) -> float:
    """``value`` as a float if it is a real number (not a bool, not NaN) in the interval
    from ``low`` to ``high`` (closed ends unless ``*_open``), and finite if ``finite``.

    The message says what was expected, e.g. "gamma must be a number in [0, 1], got 1.5".
    """
    ok = _is_real(value)
    x = math.nan
    if _is_real(value):
        try:
            x = float(value)
        except OverflowError:  # a Python int beyond float64
            x = math.inf if value > 0 else -math.inf
        ok = (
            not math.isnan(x)
            and (x > low if low_open else x >= low)
            and (x < high if high_open else x <= high)
            and (math.isfinite(x) or not finite)
        )
    if not ok:
        expected = _describe(name, low, high, low_open, high_open, finite)
        raise ValueError(f"{name} must be {expected}, got {show(value)}")
    return x


def check_gamma(gamma: object) -> float:
    """The discount gamma as a float if it lies in [0, 1]."""
    return check_real("gamma", gamma, low=0.0, high=1.0)


def check_theta(theta: object) -> float:
    """A planner threshold theta as a float if it is finite and >= 0."""
    return check_real("theta", theta, low=0.0, finite=True)


def check_tau(tau: object) -> float:
    """A Boltzmann temperature as a float if it is > 0 (inf allowed: uniform)."""
    return check_real("tau", tau, low=0.0, low_open=True)


def check_reward(value: object, name: str = "reward") -> float:
    """A reward as a float if it is a finite real number with |value| <= MAX_ABS_REWARD."""
    return check_real(name, value, low=-MAX_ABS_REWARD, high=MAX_ABS_REWARD, finite=True)


# --------------------------------------------------------------------- arrays
def check_index_array(name: str, values: npt.ArrayLike, size: int) -> IntArray:
    """A 1-D integer array with every entry in ``[0, size)``, as int64."""
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if arr.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.dtype.kind not in "iu":
        raise ValueError(f"{name} must be an integer array, got dtype {arr.dtype}")
    bad = (arr < 0) | (arr >= size)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} must be in [0, {size}), got {name}[{i}] = {arr[i].item()!r}")
    return arr.astype(np.int64)


def check_bounded_array(
    name: str, values: npt.ArrayLike, *, what: str = "real numbers", dtype_kinds: str = "iuf"
) -> FloatArray:
    """A float64 array (any shape) of finite values with |value| <= MAX_ABS_REWARD.

    The message names the first offending entry, e.g. "reward must be finite, got
    reward[3] = inf".
    """
    arr = np.asarray(values)
    if arr.size and arr.dtype.kind not in dtype_kinds:
        raise ValueError(f"{name} must be an array of {what}, got dtype {arr.dtype}")
    out = np.ascontiguousarray(arr, dtype=np.float64)
    for bad, problem in (
        (~np.isfinite(out), "must be finite"),
        (np.abs(out) > MAX_ABS_REWARD, f"must lie within +-{MAX_ABS_REWARD:g} (MAX_ABS_REWARD)"),
    ):
        if bad.any():
            i = np.unravel_index(int(np.flatnonzero(bad)[0]), out.shape)
            index = ", ".join(str(int(j)) for j in i)
            raise ValueError(f"{name} {problem}, got {name}[{index}] = {out[i].item()!r}")
    return out


def check_bool_array(name: str, values: npt.ArrayLike) -> BoolArray:
    """A bool array (any shape)."""
    arr = np.asarray(values)
    if arr.size and arr.dtype != np.bool_:
        raise ValueError(f"{name} must be a bool array, got dtype {arr.dtype}")
    return arr.astype(np.bool_)


def check_q_row(q_row: object) -> FloatArray:
    """A non-empty 1-D float64 array of finite Q values (one state's row)."""
    arr = np.asarray(q_row, dtype=np.float64)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"q_row must be a non-empty 1-D array, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"q_row must be finite, got {arr!r}")
    return arr


def check_q_table(q: object, shape: tuple[int, int] | None = None) -> FloatArray:
    """A non-empty 2-D float64 array of finite Q values (of ``shape`` if given)."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(
            f"q must be a non-empty (n_states, n_actions) array, got shape {arr.shape}"
        )
    if shape is not None and arr.shape != shape:
        raise ValueError(f"q must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("q must be finite everywhere")
    return np.ascontiguousarray(arr)


def check_q_init(q_init: object, n_states: int, n_actions: int) -> FloatArray:
    """The initial Q table (a new array) from ``q_init``: a scalar, a per-state
    ``(n_states,)`` array (every action of s starts at ``q_init[s]``) or a full
    ``(n_states, n_actions)`` array, finite and within MAX_ABS_REWARD.

    Q of a pair that was never tried keeps this value (a planner backs up only observed
    pairs), so ``q_init`` sets how optimistic an agent is about untried actions.
    """
    if isinstance(q_init, (bool, np.bool_)):
        raise ValueError(f"q_init must be a finite number or an array of them, got {q_init!r}")
    try:
        arr = np.asarray(q_init, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"q_init must be a finite number or an array of them, got {q_init!r}"
        ) from None
    if arr.ndim == 0:
        arr = np.full((n_states, n_actions), float(arr))
    elif arr.shape == (n_states,):
        arr = np.repeat(arr[:, None], n_actions, axis=1)
    elif arr.shape != (n_states, n_actions):
        raise ValueError(
            f"q_init must be a scalar or of shape ({n_states},) or ({n_states}, {n_actions}), "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"q_init must be finite, got {q_init!r}")
    if not np.all(np.abs(arr) <= MAX_ABS_REWARD):
        raise ValueError(
            f"q_init must lie within +-{MAX_ABS_REWARD:g} (MAX_ABS_REWARD), got {q_init!r}"
        )
    return np.ascontiguousarray(arr, dtype=np.float64).copy()


# ----------------------------------------------------------- calls and records
def check_budget(max_updates: object, deadline: object) -> tuple[int, float | None]:
    """The arguments of ``plan``: ``(budget, deadline)``, budget UNLIMITED for None."""
    if max_updates is None:
        budget = UNLIMITED
    elif not _is_integer(max_updates) or max_updates < 0:
        raise ValueError(f"max_updates must be None or an integer >= 0, got {show(max_updates)}")
    else:
        budget = int(max_updates)
    if deadline is None:
        return budget, None
    if not _is_real(deadline) or math.isnan(float(deadline)):
        raise ValueError(
            f"deadline must be None or a time.perf_counter() value, got {show(deadline)}"
        )
    return budget, float(deadline)


def check_experience(
    n_states: int,
    n_actions: int,
    state: object,
    action: object,
    reward: object,
    next_state: object,
    terminated: object,
    terminated_name: str = "terminated",
) -> tuple[int, int, float, int, bool]:
    """One experience ``(s, a, r, s', terminated)``, validated and normalised."""
    s = check_index("state", state, n_states)
    a = check_index("action", action, n_actions)
    r = check_reward(reward)
    s2 = check_index("next_state", next_state, n_states)
    return s, a, r, s2, check_bool(terminated_name, terminated)


# ------------------------------------------------------------- spaces and envs
def check_discrete_space(name: str, space: object) -> int:
    """The size n of ``space`` if it is ``gymnasium.spaces.Discrete(n)`` starting at 0."""
    shown = " ".join(repr(space).split())  # one line, whatever the space's repr
    if not isinstance(space, gym.spaces.Discrete):
        raise ValueError(f"{name} must be gymnasium.spaces.Discrete, got {shown}")
    if int(space.start) != 0:
        raise ValueError(f"{name} must be a Discrete space starting at 0, got {shown}")
    return int(space.n)


def check_discrete_env(env: gym.Env[Any, Any]) -> tuple[int, int]:
    """Return ``(n_states, n_actions)`` if both spaces are ``Discrete`` starting at 0.

    Raises ValueError naming the offending space otherwise.
    """
    return (
        check_discrete_space("observation_space", getattr(env, "observation_space", None)),
        check_discrete_space("action_space", getattr(env, "action_space", None)),
    )


def time_limit(env: gym.Env[Any, Any]) -> int | None:
    """The env's time limit: the tightest ``TimeLimit`` in its wrapper chain, else its
    spec's ``max_episode_steps``, else None."""
    limits = []
    inner: Any = env
    while isinstance(inner, gym.Wrapper):
        if isinstance(inner, gym.wrappers.TimeLimit):
            limits.append(int(inner._max_episode_steps))
        inner = inner.env
    spec_limit = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    if not limits and spec_limit is not None:
        limits.append(int(spec_limit))
    return min(limits) if limits else None
