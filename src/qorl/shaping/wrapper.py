"""A Gymnasium wrapper adding the potential-based shaping term to the reward.

Gymnasium's own ``TransformReward`` sees only r; shaping needs s and s' too.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym

from qorl._validation import DEFAULT_GAMMA, check_discrete_space
from qorl.shaping.potential import Potential, PotentialShaping


class PotentialShapingWrapper(gym.Wrapper[Any, Any, Any, Any]):
    """Adds F = gamma * Phi(s') - Phi(s) to every reward (Phi(terminal) = 0).

    s is the observation before the step (from ``reset`` or the previous ``step``),
    s' the one returned. On termination Phi(s') = 0; on truncation s' keeps its
    potential (the episode is only cut). ``info`` gains ``"original_reward"`` and
    ``"shaping"`` (F).

    Arguments
    ---------
    env:
        The environment. With an array potential its observations must be state
        indices; a callable potential may take any observation.
    potential:
        Phi: one value per state, or a callable ``observation -> float``.
    gamma:
        Discount in [0, 1], the learner's (default
        :data:`qorl._validation.DEFAULT_GAMMA`, 0.99; the paper: 0.95).
    """

    def __init__(
        self, env: gym.Env[Any, Any], potential: Potential, gamma: float = DEFAULT_GAMMA
    ) -> None:
        super().__init__(env)
        self.shaping = PotentialShaping(potential, gamma)
        if self.shaping.table is not None:
            try:
                n = check_discrete_space("observation_space", env.observation_space)
            except ValueError as exc:
                raise ValueError(f"an array potential needs state indices: {exc}") from None
            if n != self.shaping.table.shape[0]:
                raise ValueError(
                    f"potential has {self.shaping.table.shape[0]} values, "
                    f"expected {n} (observation_space.n)"
                )
        self._last_obs: Any = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._last_obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._last_obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        f = self.shaping.term(self._last_obs, obs, bool(terminated))
        info = dict(info)
        info["original_reward"] = float(reward)
        info["shaping"] = f
        self._last_obs = obs
        return obs, float(reward) + f, terminated, truncated, info
