"""rl-baselines3-zoo hyperparameters used by the bench, copied as data.

Source: https://github.com/DLR-RM/rl-baselines3-zoo, files ``hyperparams/dqn.yml``
and ``hyperparams/ppo.yml`` at commit ``22e3ff2450fd92033f7f032915e1f64894a09584``
(2026-04-23). The zoo lists CartPole-v1 and MountainCar-v0 for both DQN and PPO and
none of the other four tasks of the bench (Taxi, FrozenLake, CliffWalking, CupFinder),
which therefore use Stable-Baselines3's own defaults.

The entries are verbatim, with the zoo's string conventions kept: ``lin_X`` is a
linear schedule from X to 0 over the run (``progress_remaining * X``, the zoo's
``linear_schedule``), ``policy_kwargs`` a Python expression, ``normalize: True`` a
``VecNormalize`` wrapper (with the entry's ``gamma``), ``n_envs`` parallel copies of
the env in a ``DummyVecEnv``. ``n_timesteps`` is the zoo's training budget.
"""

from __future__ import annotations

from typing import Any

ZOO_SOURCE = {
    "repository": "DLR-RM/rl-baselines3-zoo",
    "commit": "22e3ff2450fd92033f7f032915e1f64894a09584",
    "files": ["hyperparams/dqn.yml", "hyperparams/ppo.yml"],
}

#: hyperparams/dqn.yml
DQN: dict[str, dict[str, Any]] = {
    # "# Almost Tuned"
    "CartPole-v1": {
        "n_timesteps": 5e4,
        "policy": "MlpPolicy",
        "learning_rate": 2.3e-3,
        "batch_size": 64,
        "buffer_size": 100000,
        "learning_starts": 1000,
        "gamma": 0.99,
        "target_update_interval": 10,
        "train_freq": 256,
        "gradient_steps": 128,
        "exploration_fraction": 0.16,
        "exploration_final_eps": 0.04,
        "policy_kwargs": "dict(net_arch=[256, 256])",
    },
    # "# Tuned"
    "MountainCar-v0": {
        "n_timesteps": 1.2e5,
        "policy": "MlpPolicy",
        "learning_rate": 4e-3,
        "batch_size": 128,
        "buffer_size": 10000,
        "learning_starts": 1000,
        "gamma": 0.98,
        "target_update_interval": 600,
        "train_freq": 16,
        "gradient_steps": 8,
        "exploration_fraction": 0.2,
        "exploration_final_eps": 0.07,
        "policy_kwargs": "dict(net_arch=[256, 256])",
    },
}

#: hyperparams/ppo.yml
PPO: dict[str, dict[str, Any]] = {
    # "# Tuned"
    "CartPole-v1": {
        "n_envs": 8,
        "n_timesteps": 1e5,
        "policy": "MlpPolicy",
        "n_steps": 32,
        "batch_size": 256,
        "gae_lambda": 0.8,
        "gamma": 0.98,
        "n_epochs": 20,
        "ent_coef": 0.0,
        "learning_rate": "lin_0.001",
        "clip_range": "lin_0.2",
    },
    "MountainCar-v0": {
        "normalize": True,
        "n_envs": 16,
        "n_timesteps": 1e6,
        "policy": "MlpPolicy",
        "n_steps": 16,
        "gae_lambda": 0.98,
        "gamma": 0.99,
        "n_epochs": 4,
        "ent_coef": 0.0,
    },
}

ZOO: dict[str, dict[str, dict[str, Any]]] = {"dqn": DQN, "ppo": PPO}


def zoo_entry(algo: str, env_id: str) -> dict[str, Any] | None:
    """A copy of the zoo's entry for ``algo`` on ``env_id``, None when the zoo has none."""
    entry = ZOO[algo].get(env_id)
    return None if entry is None else dict(entry)


def linear(initial: float) -> Any:
    """The zoo's ``linear_schedule``: ``progress_remaining * initial``."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def sb3_kwargs(entry: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split a zoo entry into (SB3 constructor kwargs, bench settings).

    Bench settings: ``n_envs``, ``normalize``, ``n_timesteps``, ``policy``.
    """
    kwargs: dict[str, Any] = {}
    settings: dict[str, Any] = {"n_envs": 1, "normalize": False, "policy": "MlpPolicy"}
    for key, value in entry.items():
        if key in ("n_envs", "normalize", "n_timesteps", "policy"):
            settings[key] = value
        elif key == "policy_kwargs":
            kwargs[key] = _policy_kwargs(str(value))
        elif isinstance(value, str) and value.startswith("lin_"):
            kwargs[key] = linear(float(value[4:]))
        else:
            kwargs[key] = value
    return kwargs, settings


def _policy_kwargs(text: str) -> dict[str, Any]:
    # The two expressions that occur above; parsed, not eval'ed.
    if text == "dict(net_arch=[256, 256])":
        return {"net_arch": [256, 256]}
    raise ValueError(f"unsupported policy_kwargs expression {text!r}")
