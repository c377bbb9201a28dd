"""The methods of the comparison and their settings, as data.

* ``q``, ``dyna``, ``ps``, ``ps+de`` (every task) and ``ps+de+tr`` (CupFinder only: it
  needs a potential, and only CupFinder has one): qorl's ``make_agent`` with the
  library defaults, trained by ``qorl.training.train`` with its default planning
  budget per step. Nothing is passed but the sizes (or the env, when ``make_agent``
  accepts one), the seed and, for ``ps+de+tr``, CupFinder's potential.
* ``paper:<method>`` (CupFinder only): the paper's parameters exactly as
  ``qorl.experiments.config.PAPER_METHODS`` define them (agent keywords and planning
  budget), with the paper experiment's gamma and tau (``ExperimentConfig()``), all
  passed explicitly.
* ``textbook-q``: :class:`TextbookQLearning`, written here as a small peer.
* ``dqn``, ``ppo``: Stable-Baselines3 with rl-baselines3-zoo hyperparameters where the
  zoo has an entry for the task (:mod:`_peers.zoo`), SB3's defaults otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from _peers.tasks import Task
from _peers.zoo import zoo_entry

QORL_METHODS = ("q", "dyna", "ps", "ps+de", "ps+de+tr")
FAMILIES = ("qorl", "textbook", "sb3")


@dataclass(frozen=True)
class Method:
    name: str
    family: str
    label: str

    @property
    def base(self) -> str:
        """The qorl method name (``paper:ps`` -> ``ps``) or the peer's name."""
        return self.name.split(":", 1)[-1]


def methods_for(task: Task) -> list[Method]:
    """Every method that runs on ``task``, in table order."""
    out = [
        Method(m, "qorl", f"qorl {m}")
        for m in QORL_METHODS
        if m != "ps+de+tr" or task.kind == "cupfinder"
    ]
    if task.kind == "cupfinder":
        out += [Method(f"paper:{m}", "qorl", f"qorl {m} (paper)") for m in QORL_METHODS]
    out.append(Method("textbook-q", "textbook", "textbook Q-learning"))
    for algo in ("dqn", "ppo"):
        source = "zoo" if zoo_entry(algo, task.env_id) else "defaults"
        out.append(Method(algo, "sb3", f"SB3 {algo.upper()} ({source})"))
    return out


def find_method(task: Task, name: str) -> Method:
    for m in methods_for(task):
        if m.name == name:
            return m
    raise ValueError(f"method {name!r} does not run on task {task.name!r}")


def budget(task: Task, method: Method, cap: int | None = None) -> int:
    """Interactions of ``method`` on ``task``: qorl's budget for qorl methods, the zoo's
    ``n_timesteps`` for SB3 where the zoo has an entry, the task's peer budget otherwise;
    at most ``cap`` (``bench/peers.py --max-interactions``)."""
    n = task.peer_budget
    if method.family == "qorl":
        n = task.qorl_budget
    elif method.family == "sb3":
        entry = zoo_entry(method.name, task.env_id)
        if entry is not None:
            n = int(entry["n_timesteps"])
    return n if cap is None else min(n, int(cap))


def settings(task: Task, method: Method, cap: int | None = None) -> dict[str, Any]:
    """Everything that determines the method's numbers on ``task`` (recorded per run)."""
    out: dict[str, Any] = {"budget": budget(task, method, cap), "cap": cap}
    if method.family == "qorl":
        if method.name.startswith("paper:"):
            from qorl.experiments.config import ExperimentConfig, paper_method

            spec = paper_method(method.base)
            config = ExperimentConfig()
            out.update(
                parameters="paper (PAPER_METHODS)",
                agent_kwargs=spec.kwargs,
                planning_budget=spec.planning_budget,
                gamma=config.gamma,
                tau=config.tau,
                transformed_reward=spec.transformed_reward,
            )
        else:
            out.update(parameters="library defaults", potential=method.name == "ps+de+tr")
    elif method.family == "textbook":
        out.update(TextbookQLearning.PARAMETERS)
    else:
        entry = zoo_entry(method.name, task.env_id)
        out.update(
            hyperparameters="rl-baselines3-zoo" if entry else "SB3 defaults",
            zoo=entry,
            observations="raw Box" if task.kind == "box" else "one-hot (FlattenObservation)",
        )
    return out


class TextbookQLearning:
    """Tabular one-step Q-learning with epsilon-greedy exploration, as in the textbook.

    Sutton & Barto, *Reinforcement Learning: An Introduction*, 2nd ed. (2018), Sec. 6.5,
    Eq. 6.8: ``Q(S,A) <- Q(S,A) + alpha [R + gamma max_a Q(S',a) - Q(S,A)]``, with the
    target ``R`` alone when ``S'`` is terminal (a time-limit truncation bootstraps).
    Actions: uniformly random with probability epsilon, else argmax Q with ties
    broken uniformly at random. Q starts at 0. alpha = 0.1, epsilon = 0.1 and gamma =
    0.99 are common textbook choices (the book's examples use epsilon = 0.1), fixed for
    every task: this is what a user writes in twenty lines, untuned.
    """

    PARAMETERS = {"alpha": 0.1, "epsilon": 0.1, "gamma": 0.99, "q_init": 0.0}

    def __init__(self, n_states: int, n_actions: int, rng: np.random.Generator) -> None:
        self.q = np.zeros((n_states, n_actions))
        self.n_actions = n_actions
        self.rng = rng
        self.alpha = float(self.PARAMETERS["alpha"])
        self.epsilon = float(self.PARAMETERS["epsilon"])
        self.gamma = float(self.PARAMETERS["gamma"])
        self.updates = 0

    def act(self, state: int) -> int:
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.n_actions))
        row = self.q[state]
        best = np.flatnonzero(row == row.max())
        return int(best[0] if best.size == 1 else self.rng.choice(best))

    def observe(self, s: int, a: int, r: float, s2: int, terminated: bool) -> None:
        target = r if terminated else r + self.gamma * float(self.q[s2].max())
        self.q[s, a] += self.alpha * (target - self.q[s, a])
        self.updates += 1

    def greedy_policy(self) -> np.ndarray:
        """argmax Q per state, ties to the lowest index (as qorl's greedy policy)."""
        return np.argmax(self.q, axis=1).astype(np.int64)

    def action_probabilities(self) -> np.ndarray:
        """The epsilon-greedy behaviour policy now (ties share the greedy mass)."""
        ties = self.q == self.q.max(axis=1, keepdims=True)
        greedy = ties / ties.sum(axis=1, keepdims=True)
        return self.epsilon / self.n_actions + (1.0 - self.epsilon) * greedy
