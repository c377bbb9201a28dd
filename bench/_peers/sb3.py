"""Stable-Baselines3 side: build DQN/PPO for a task, and wrap it as a qorl Policy.

Imported only when an SB3 method runs (needs torch and stable-baselines3, the
``[peers]`` extra). torch is pinned to one thread.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from _peers.adapter import ObsTransform, PeerPolicy, identity, one_hot
from _peers.tasks import Task
from _peers.zoo import sb3_kwargs, zoo_entry

torch.set_num_threads(1)

ALGOS: dict[str, Any] = {"dqn": DQN, "ppo": PPO}


def build(task: Task, algo: str, seed: int) -> tuple[Any, dict[str, Any]]:
    """The SB3 model (untrained) for ``task``, and the settings it was built with."""
    entry = zoo_entry(algo, task.env_id)
    kwargs, extra = sb3_kwargs(entry) if entry is not None else ({}, {"n_envs": 1})
    discrete = task.kind != "box"

    def make() -> gym.Env[Any, Any]:
        env = task.make(tabular=discrete)
        if discrete:
            env = gym.wrappers.FlattenObservation(env)
        return Monitor(env)

    vec: Any = DummyVecEnv([make for _ in range(int(extra.get("n_envs", 1)))])
    if extra.get("normalize"):
        vec = VecNormalize(vec, gamma=float(kwargs.get("gamma", 0.99)))
    model = ALGOS[algo](
        extra.get("policy", "MlpPolicy"), vec, seed=seed, device="cpu", verbose=0, **kwargs
    )
    return model, {**extra, "kwargs": {k: repr(v) for k, v in kwargs.items()}}


def _transform(task: Task, model: Any) -> ObsTransform:
    """Raw observation -> model input, with VecNormalize's statistics frozen now."""
    if task.kind != "box":
        return one_hot(task.make(tabular=True).observation_space)
    norm = model.get_vec_normalize_env()
    if norm is None:
        return identity
    frozen = copy.deepcopy(norm)

    def transform(observation: Any) -> np.ndarray:
        return np.asarray(frozen.normalize_obs(identity(observation)), dtype=np.float32)

    return transform


def _probabilities(model: Any) -> Callable[[np.ndarray], np.ndarray]:
    """The stochastic policy on a batch: PPO's categorical, DQN's epsilon-greedy."""
    n_actions = int(model.action_space.n)
    if isinstance(model, PPO):

        def ppo(batch: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                obs, _ = model.policy.obs_to_tensor(batch)
                dist = model.policy.get_distribution(obs)
                return dist.distribution.probs.cpu().numpy().astype(np.float64)

        return ppo
    epsilon = float(model.exploration_rate)

    def dqn(batch: np.ndarray) -> np.ndarray:
        actions, _ = model.predict(batch, deterministic=True)
        probs = np.full((len(batch), n_actions), epsilon / n_actions)
        probs[np.arange(len(batch)), np.asarray(actions).reshape(-1)] += 1.0 - epsilon
        return probs

    return dqn


def policy(task: Task, model: Any, mode: str) -> PeerPolicy:
    """The model, frozen now, as a qorl Policy (deterministic for greedy)."""
    return PeerPolicy(
        model,
        int(model.action_space.n),
        mode=mode,
        transform=_transform(task, model),
        probabilities=_probabilities(model) if mode == "behaviour" else None,
    )


def minibatches_per_epoch(n_steps: int, n_envs: int, batch_size: int) -> int:
    """PPO's gradient steps per epoch: its rollout buffer yields ceil(size / batch)."""
    return -(-int(n_steps) * int(n_envs) // int(batch_size))


def gradient_updates(model: Any) -> int:
    """Gradient steps (optimizer steps) so far. SB3's ``_n_updates`` counts them for
    DQN but counts epochs for PPO, which makes one step per minibatch (no early stop:
    ``target_kl`` is None here)."""
    if isinstance(model, PPO):
        per_epoch = minibatches_per_epoch(model.n_steps, model.n_envs, model.batch_size)
        return int(model._n_updates) * per_epoch
    return int(model._n_updates)


def learn(
    model: Any,
    budget: int,
    on_point: Callable[[int, int], None],
    points: list[int],
    on_episode: Callable[[int, int, float], None] | None = None,
) -> None:
    """``model.learn(budget)`` calling ``on_point(n, point)`` the first time the
    interaction count ``n`` (all envs together) reaches ``point`` of ``points`` (once for
    the last of several points passed in one vectorized step), and
    ``on_episode(n, length, return)`` for every finished training episode."""
    pending = list(points)

    class Grid(BaseCallback):
        def _on_step(self) -> bool:
            if on_episode is not None:
                for info in self.locals.get("infos", ()):
                    if "episode" in info:
                        ep = info["episode"]
                        on_episode(self.num_timesteps, int(ep["l"]), float(ep["r"]))
            if pending and self.num_timesteps >= pending[0]:
                while pending and self.num_timesteps >= pending[0]:
                    point = pending.pop(0)
                on_point(self.num_timesteps, point)
            return True

    model.learn(total_timesteps=budget, callback=Grid(), progress_bar=False)
    if pending:
        on_point(int(model.num_timesteps), pending[-1])
