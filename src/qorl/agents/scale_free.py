"""Scale-free settings: temperature, bonus, threshold and optimism in units of the rewards.

The paper's values (tau = 0.02, epsilon = 0.02, theta = 1e-4, Q = 0 for untried pairs)
are absolute: they were chosen for CupFinder's rewards, and on rewards of order 1 a
temperature of 0.02 is greedy (``boltzmann_probabilities([0, -1], 0.02)`` gives
``[1, 1.9e-22]``). An agent built with ``"auto"`` for a setting (the default of
:func:`qorl.make_agent` and of the agent classes) expresses it in units of the
reward scale it has seen so far:

* R_lo = min(0, rewards seen), R_hi = max(0, rewards seen), S = R_hi - R_lo. Zero is
  included because an episode's end is an absorbing state of reward 0, so 0 is
  always an attainable per-step reward. The rewards are the task's own, before any
  transformation by a potential.
* tau = c_tau S (:data:`qorl.exploration.TAU_PER_SCALE`, Q-learning
  :data:`Q_LEARNING_TAU_PER_SCALE`), epsilon = c_eps S
  (:data:`qorl.exploration.EPSILON_PER_SCALE`), theta = c_theta S
  (:data:`qorl.planning.THETA_PER_SCALE`). Before the first non-zero reward S = 0:
  Q is identically 0, every action is as good as any other, so tau = inf (uniform
  choice) and theta = 0.
* Optimism (``q_init="auto"``, every agent): every never-tried pair has
  Q = max(R_hi, r_mean / (1 - gamma)) with r_mean the mean reward seen so far (0
  included in the max): an untried action is assumed to be worth the best single
  reward seen, or the average reward forever, whichever is larger. With a potential
  Phi the value is shifted by -Phi(s), as the transformed values are. It is
  re-applied when the range changes or the value moves by more than 10%
  (:class:`Optimism`). Q-learning's default step size (``alpha_schedule="unbiased"``)
  replaces that value at a pair's first update, as the model-based agents' model does.

Multiplying every reward by c > 0 multiplies S, tau, epsilon, theta, the optimistic
value and every Q by c, so every choice the agent makes (Boltzmann over Q / tau,
priorities against theta) is unchanged: the agent is invariant to the reward unit.
The measured comparison with the paper's values is in ``docs/defaults.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np

from qorl._validation import MAX_ABS_REWARD

#: The value that asks for a scale-free setting.
AUTO: Literal["auto"] = "auto"

#: Q-learning's temperature per unit of reward scale. Lower than the model-based
#: agents' (:data:`qorl.exploration.TAU_PER_SCALE`): Q-learning's values grow only as
#: fast as its updates, so its differences between actions stay small for long.
Q_LEARNING_TAU_PER_SCALE: float = 0.005

#: Q-learning's directed-exploration bonus per unit of reward scale: 0.05, the factor
#: its defaults were chosen with (docs/investigations/defaults/q_followup.py).
Q_LEARNING_EPSILON_PER_SCALE: float = 0.05

#: The optimistic value is re-applied when it leaves [v / 1.1, 1.1 v] of the value
#: applied last (re-applying re-queues every observed pair).
OPTIMISM_TOLERANCE: float = 1.1


#: Optimism planned through the model (the methods ``rmax`` and ``mbie-eb``; "none":
#: the paper's agents, whose optimism is the untried pairs' initial Q only).
PLANNED_OPTIMISM: tuple[str, ...] = ("none", "rmax", "mbie-eb")

#: R-MAX's m: a pair seen fewer times is "unknown" and worth the value bound
#: (Brafman & Tennenholtz 2002). Chosen by the rule in docs/defaults.md.
RMAX_KNOWN_COUNT: int = 2

#: MBIE-EB's beta per unit of the reward bound B: every backup of (s, a) adds
#: beta / sqrt(n(s, a)) with beta = MBIE_BONUS_PER_BOUND * B (Strehl & Littman 2008).
#: Chosen by the rule in docs/defaults.md.
MBIE_BONUS_PER_BOUND: float = 1.0

#: The effective horizon 1 / (1 - gamma) of the planned-optimism methods is at most this
#: many steps (``gamma="auto"``: 1 - 1 / min(H, OPTIMISM_HORIZON)): optimism about a pair
#: is worth B / (1 - gamma), and a longer horizon makes every pair worth visiting for
#: longer than a 5000-step run or a 500-step episode can afford.
OPTIMISM_HORIZON: int = 100


def reward_bound(scale: RewardScale, r_max: float | None) -> float:
    """B, the per-step reward bound of planned optimism: the larger of the range S seen
    and a given ``r_max`` (from the user or ``env.reward_range``); 1 while both are 0.

    The unit 1 is arbitrary and harmless: while every reward seen is 0, multiplying
    the rewards by c changes nothing the agent has seen, and the first non-zero reward
    replaces it."""
    bound = max(scale.scale, 0.0 if r_max is None else r_max)
    return bound if bound > 0.0 else 1.0


def is_auto(value: object) -> bool:
    """True if ``value`` is the string ``"auto"``."""
    return isinstance(value, str) and value == AUTO


def auto_or(name: str, value: object, check: Callable[[object], float]) -> float | None:
    """None for ``"auto"``, else ``check(value)`` (a ValueError names any other string)."""
    if is_auto(value):
        return None
    if isinstance(value, str):
        raise ValueError(f"{name} must be a number or 'auto', got {value!r}")
    return check(value)


def is_auto_q_init(q_init: object) -> bool:
    """True for ``q_init="auto"``; ValueError for any other string (numbers and arrays
    are checked where the table is built)."""
    if isinstance(q_init, str) and not is_auto(q_init):
        raise ValueError(f"q_init must be a number, an array or 'auto', got {q_init!r}")
    return is_auto(q_init)


class RewardScale:
    """The range and mean of the rewards seen: R_lo, R_hi (0 included), S, r_mean.

    State for persistence: :meth:`state` / :meth:`load` (four floats).
    """

    def __init__(self) -> None:
        self.low = 0.0
        self.high = 0.0
        self.total = 0.0
        self.count = 0

    @property
    def scale(self) -> float:
        """S = R_hi - R_lo (0 until a non-zero reward is seen)."""
        return self.high - self.low

    @property
    def mean(self) -> float:
        """The mean of the rewards seen (0 before the first)."""
        return self.total / self.count if self.count else 0.0

    def see(self, reward: float) -> bool:
        """Account for one reward; True if the range [R_lo, R_hi] grew."""
        self.total += reward
        self.count += 1
        if self.low <= reward <= self.high:
            return False
        self.low = min(self.low, reward)
        self.high = max(self.high, reward)
        return True

    def per_scale(self, factor: float) -> float:
        """factor * S."""
        return factor * self.scale

    def temperature(self, factor: float) -> float:
        """factor * S, or inf (uniform choice) while S = 0."""
        return factor * self.scale if self.scale > 0.0 else float("inf")

    def optimistic_value(self, gamma: float) -> float:
        """max(0, R_hi, r_mean / (1 - gamma)) (the last term left out for gamma = 1),
        at most :data:`qorl._validation.MAX_ABS_REWARD` (the largest accepted Q)."""
        value = max(0.0, self.high)
        if gamma < 1.0:
            value = max(value, self.mean / (1.0 - gamma))
        return min(value, MAX_ABS_REWARD)

    def state(self) -> np.ndarray:
        """[R_lo, R_hi, sum of rewards, count] as a float64 array."""
        return np.array([self.low, self.high, self.total, float(self.count)], dtype=np.float64)

    def load(self, state: np.ndarray) -> None:
        """Restore :meth:`state` output (ValueError if it is not a valid one)."""
        arr = np.asarray(state, dtype=np.float64)
        if (
            arr.shape != (4,)
            or not np.isfinite(arr).all()
            or arr[0] > 0.0
            or arr[1] < 0.0
            or arr[3] < 0
            or arr[3] != np.floor(arr[3])
        ):
            raise ValueError(
                f"reward-scale state must be [R_lo <= 0, R_hi >= 0, sum, count], got {arr!r}"
            )
        self.low, self.high, self.total, self.count = (
            float(arr[0]),
            float(arr[1]),
            float(arr[2]),
            int(arr[3]),
        )


class Optimism:
    """The optimistic value last applied to the untried pairs, and when to re-apply it.

    ``exact=False`` (the model-based agents, for which re-applying re-queues every
    observed pair): when the reward range grew or the value :func:`moved` by more than
    the tolerance. ``exact=True`` (Q-learning, for which it is one assignment): at
    every change.
    """

    def __init__(self, value: float = 0.0, *, exact: bool = False) -> None:
        #: The value applied last (0 before the first).
        self.value = value
        self.exact = exact

    def update(self, scale: RewardScale, gamma: float, grew: bool) -> float | None:
        """The value to apply now (after a reward was seen; ``grew``: the range grew),
        or None if the one applied last still holds."""
        value = scale.optimistic_value(gamma)
        if value != self.value and (self.exact or grew or moved(value, self.value)):
            self.value = value
            return value
        return None


class FollowsRewardScale:
    """What both agents do with each reward they see (a mixin): account for it in the
    reward scale; if the range grew, :meth:`_rescale` the "auto" settings; with
    ``q_init="auto"``, re-apply the optimistic value when :class:`Optimism` says so."""

    reward_scale: RewardScale
    auto: dict[str, bool]
    gamma: float
    _optimism: Optimism

    def _rescale(self) -> None:
        """Set the "auto" settings from :attr:`reward_scale`."""
        raise NotImplementedError

    def _set_untried(self, value: float) -> None:
        """Give the untried pairs the optimistic ``value``."""
        raise NotImplementedError

    def _see_reward(self, reward: float) -> None:
        grew = self.reward_scale.see(reward)
        if grew:
            self._rescale()
        if self.auto["q_init"]:
            value = self._optimism.update(self.reward_scale, self.gamma, grew)
            if value is not None:
                self._set_untried(value)


def scale_state(scale: RewardScale, optimism: Optimism) -> np.ndarray:
    """What an agent saves of its scale: [R_lo, R_hi, sum, count, optimistic value]."""
    return np.append(scale.state(), optimism.value)


def load_scale_state(
    saved: np.ndarray | None, *, exact: bool = False
) -> tuple[RewardScale, Optimism]:
    """The reward scale and optimism of :func:`scale_state` output (None: fresh ones);
    ValueError if it is not a valid one."""
    scale = RewardScale()
    if saved is None:
        return scale, Optimism(exact=exact)
    arr = np.asarray(saved, dtype=np.float64)
    if arr.shape != (5,) or not np.isfinite(arr[4]):
        raise ValueError(f"reward_scale must be 5 finite numbers, got {arr!r}")
    scale.load(arr[:4])
    return scale, Optimism(float(arr[4]), exact=exact)


def untried_values(value: float, potential: np.ndarray | None) -> float | np.ndarray:
    """Q of an untried pair for the optimistic ``value``: ``value``, or with a potential
    (values learned on the transformed reward) max(value - Phi(s), 0) per state, so that
    its untransformed value is the larger of ``value`` and Phi(s)."""
    return value if potential is None else np.maximum(value - potential, 0.0)


def moved(new: float, old: float) -> bool:
    """True if the optimistic value moved enough to be re-applied (see
    :data:`OPTIMISM_TOLERANCE`); any change from or to 0 counts."""
    if old == 0.0 or new == 0.0:
        return new != old
    return not (old / OPTIMISM_TOLERANCE <= new <= old * OPTIMISM_TOLERANCE)
