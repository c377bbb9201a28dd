"""Another library's model as a qorl :class:`~qorl.evaluation.Policy` (no torch, no SB3 here).

``qorl.evaluate`` runs any callable ``(observation, rng) -> action``. This module
turns a model with Stable-Baselines3's ``predict`` API into one, so that SB3 models
are evaluated by exactly the code that evaluates qorl agents:

* ``mode="greedy"``: ``model.predict(obs, deterministic=True)`` (SB3's deterministic
  action: the argmax of PPO's action distribution, DQN's argmax Q);
* ``mode="behaviour"``: the model's stochastic policy, given as a function
  ``probabilities(batch) -> (n, n_actions)`` (PPO's categorical distribution, DQN's
  epsilon-greedy at its current epsilon), sampled with the ``rng`` that ``evaluate``
  hands over (never with the library's own random state), so an evaluation is
  reproducible from its seed like a qorl one.

The observation the model sees is ``transform(obs)``: :func:`one_hot` for a
``Discrete`` space (what :class:`gymnasium.wrappers.FlattenObservation` gives the
model in training), or e.g. a frozen copy of ``VecNormalize``'s statistics for a Box
space. On a ``Discrete`` task, :func:`tabulate` turns the policy into a
:class:`~qorl.evaluation.TablePolicy` (one batched ``predict`` over every state), so
``evaluate`` also reports the exact return from the env's true model, as it does for
qorl agents. The SB3-specific pieces (the probability functions) live in
:mod:`_peers.sb3`, which is imported only when SB3 is used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal, Protocol

import gymnasium as gym
import numpy as np

from qorl.evaluation import TablePolicy

#: An observation transform: raw env observation -> what the model was trained on.
ObsTransform = Callable[[Any], np.ndarray]

#: ``probabilities(batch) -> (len(batch), n_actions)`` rows summing to 1.
Probabilities = Callable[[np.ndarray], np.ndarray]

MODES = ("greedy", "behaviour")


class PredictModel(Protocol):
    """What this module needs of a model: SB3's ``predict``."""

    def predict(
        self, observation: np.ndarray, *args: Any, deterministic: bool = False, **kwargs: Any
    ) -> tuple[np.ndarray, Any]: ...


def identity(observation: Any) -> np.ndarray:
    """The observation as a float32 array (Box observations as SB3 sees them)."""
    return np.asarray(observation, dtype=np.float32)


def one_hot(space: gym.spaces.Discrete) -> ObsTransform:
    """``obs -> gymnasium.spaces.flatten(space, obs)`` as float32: the one-hot vector that
    :class:`gymnasium.wrappers.FlattenObservation` feeds the model in training."""
    if not isinstance(space, gym.spaces.Discrete):
        raise ValueError(f"one_hot needs a Discrete space, got {space!r}")

    def transform(observation: Any) -> np.ndarray:
        return np.asarray(gym.spaces.flatten(space, int(observation)), dtype=np.float32)

    return transform


class PeerPolicy:
    """A frozen policy of a model with SB3's ``predict`` API, as a qorl ``Policy``.

    Parameters
    ----------
    model:
        Anything with ``predict(batch, deterministic=...) -> (actions, state)``.
    n_actions:
        Size of the Discrete action space.
    mode:
        ``"greedy"`` (deterministic) or ``"behaviour"`` (stochastic, needs
        ``probabilities``).
    transform:
        Raw observation -> model input (default :func:`identity`).
    probabilities:
        The stochastic policy on a batch of *transformed* observations.
    """

    def __init__(
        self,
        model: PredictModel,
        n_actions: int,
        *,
        mode: Literal["greedy", "behaviour"] = "greedy",
        transform: ObsTransform = identity,
        probabilities: Probabilities | None = None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if mode == "behaviour" and probabilities is None:
            raise ValueError("mode 'behaviour' needs the model's probabilities function")
        if isinstance(n_actions, bool) or int(n_actions) < 1:
            raise ValueError(f"n_actions must be a positive integer, got {n_actions!r}")
        self.model = model
        self.n_actions = int(n_actions)
        self.mode = mode
        self.transform = transform
        self._probabilities = probabilities

    def batch(self, observations: list[Any]) -> np.ndarray:
        """The transformed observations stacked into one model input."""
        return np.stack([self.transform(o) for o in observations])

    def actions(self, batch: np.ndarray) -> np.ndarray:
        """Deterministic actions for a transformed batch (``predict(..., deterministic=True)``)."""
        actions, _ = self.model.predict(batch, deterministic=True)
        out = np.asarray(actions, dtype=np.int64).reshape(len(batch))
        if out.size and (out.min() < 0 or out.max() >= self.n_actions):
            raise ValueError(f"the model returned actions outside [0, {self.n_actions})")
        return out

    def probabilities(self, batch: np.ndarray) -> np.ndarray:
        """p(a | obs) for a transformed batch: one-hot of the action when greedy."""
        if self.mode == "greedy":
            probs = np.zeros((len(batch), self.n_actions))
            probs[np.arange(len(batch)), self.actions(batch)] = 1.0
            return probs
        assert self._probabilities is not None
        probs = np.asarray(self._probabilities(batch), dtype=np.float64)
        if probs.shape != (len(batch), self.n_actions):
            raise ValueError(
                f"probabilities must have shape {(len(batch), self.n_actions)}, got {probs.shape}"
            )
        return probs / probs.sum(axis=1, keepdims=True)

    def __call__(self, observation: Any, rng: np.random.Generator) -> int:
        batch = self.batch([observation])
        if self.mode == "greedy":
            return int(self.actions(batch)[0])
        cumulative = np.cumsum(self.probabilities(batch)[0])
        a = int(np.searchsorted(cumulative, rng.random() * cumulative[-1], side="right"))
        return min(a, self.n_actions - 1)


def tabulate(policy: PeerPolicy, n_states: int) -> TablePolicy:
    """The policy on every state ``0 .. n_states-1`` of a Discrete task as a table.

    Greedy: an action table (the same actions ``policy`` returns state by state);
    behaviour: a probability table, sampled by ``evaluate`` exactly as ``policy`` samples
    (one ``rng.random()`` per step, the first index whose cumulative probability exceeds
    it).
    """
    batch = policy.batch(list(range(int(n_states))))
    if policy.mode == "greedy":
        return TablePolicy(policy.actions(batch), policy.n_actions)
    return TablePolicy(policy.probabilities(batch))
