"""The agent interface: the one small contract that every learner in qorl keeps.

An agent learns online from a stream of experiences ``(s, a, r, s', terminated)``.
The training loop (simulated or real-time) drives it in the order of the paper's
Algorithm 1:

    a = agent.act(s)                     # exploration policy; PS promotes (s, a)
    ... execute a on the robot / env ...
    agent.plan(deadline=...)             # anytime planning while the robot moves
    agent.observe(s, a, r, s2, terminated)   # model update; PS promotes (s, a) again
    agent.plan(max_updates=budget)       # (simulation) the per-step planning budget

Everything here is a *stateful shell*; numeric work happens in numba kernels.
Promoting (s, a) again after the model update is the one change to the paper's
ordering: it makes the new experience the first thing the next ``plan`` backs up
(see :class:`qorl.agents.model_based.ModelBasedAgent`).
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from qorl._types import FloatArray, IntArray
from qorl.agents.agent_file import write_agent_file


class Agent(abc.ABC):
    """Abstract base of all qorl agents.

    Contract
    --------
    * ``n_states`` / ``n_actions``: sizes of the discrete spaces (fixed).
    * ``act(s)`` returns the action to execute in state ``s`` under the agent's
      exploration policy, and counts one real time step (used by directed
      exploration's recency term m(s, a)). It does not change Q.
    * ``greedy_action(s)`` returns argmax_a Q(s, a) (ties broken by lowest index);
      no side effects. Used for evaluation.
    * ``observe(s, a, r, s_next, terminated)`` learns from one real experience.
      ``terminated`` means s_next is terminal (no future value); a time-limit
      truncation is *not* termination.
    * ``plan(max_updates=None, deadline=None)`` does background value updates and
      returns how many it did; anytime: it may stop after any backup and the next
      call continues. ``deadline`` is a ``time.perf_counter()`` value. Agents
      without a model return 0.
    * ``q``: the current ``(n_states, n_actions)`` float64 value table: a read-only
      *live* view that changes as the agent learns (copy it to keep a snapshot).
    * ``greedy_policy()``: a snapshot (new array) of argmax_a Q(s, a) for every state,
      ties to the lowest index, as ``greedy_action`` chooses.
    * ``action_probabilities()``: a snapshot (new ``(n_states, n_actions)`` array) of
      the behaviour policy, the distribution ``act`` draws from in each state now.
    * ``updates``: cumulative number of value updates (Q-learning: one per
      ``observe``; model-based: one per full expected backup).
    * ``steps``: number of ``act`` calls so far.
    * ``rng``: the :class:`numpy.random.Generator` that ``act`` draws from.

    Persistence contract
    --------------------
    What an agent must provide to be saved is declared here (abstract), as torch's
    ``state_dict`` / ``load_state_dict`` and Stable-Baselines3's
    ``get_parameters`` / ``set_parameters``:

    * ``get_config()``: the constructor's keyword arguments (JSON-serialisable) that
      rebuild an agent of the same kind, e.g. ``{"gamma": 0.95, "tau": 0.02, ...}``;
    * ``state_dict()``: every array needed to continue exactly (new arrays);
    * ``load_state_dict(state)``: restore ``state_dict()`` output into an agent
      built from the same config; ValueError (naming what is missing or
      inconsistent) and no change if it does not fit.

    ``save(path)`` uses only these three and ``rng`` (one ``.npz`` file, see
    :mod:`qorl.agents.agent_file`); :func:`qorl.load_agent` rebuilds the agent as
    ``cls(n_states, n_actions, **config)``, then ``load_state_dict`` and the rng, so
    a loaded agent continues exactly as the saved one would have.
    """

    n_states: int
    n_actions: int
    rng: np.random.Generator

    @abc.abstractmethod
    def act(self, state: int) -> int: ...

    @abc.abstractmethod
    def record_action(self, state: int, action: int) -> None:
        """Account for ``action`` having been taken in ``state`` without choosing it.

        Does every side effect of :meth:`act` except drawing the choice: the step
        counter advances, the exploration counters record (s, a), and a Prioritized
        Sweeping planner promotes (s, a). ``act(s)`` is ``select`` followed by
        ``record_action(s, a)``; a replay of logged experience (the real-time
        learner's resume) calls it with the logged action.
        """

    @abc.abstractmethod
    def greedy_action(self, state: int) -> int: ...

    def greedy_policy(self) -> IntArray:
        """argmax_a Q(s, a) for every state (ties to the lowest index): a new array.

        With optimism about untried pairs (``q_init="auto"``) an untried action keeps
        its optimistic value and can be the greedy one."""
        return np.argmax(self.q, axis=1).astype(np.int64)

    @abc.abstractmethod
    def action_probabilities(self) -> FloatArray:
        """The behaviour policy now, p(a | s) of ``act`` for every state: a new array.

        A frozen snapshot: later learning does not change it. Directed exploration's
        recency and counts enter at their current values.
        """

    @abc.abstractmethod
    def observe(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> None: ...

    @abc.abstractmethod
    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int: ...

    @property
    @abc.abstractmethod
    def q(self) -> FloatArray: ...

    @property
    @abc.abstractmethod
    def updates(self) -> int: ...

    @property
    @abc.abstractmethod
    def steps(self) -> int: ...

    # ---------------------------------------------------------------- persistence
    @abc.abstractmethod
    def get_config(self) -> dict[str, Any]:
        """Constructor keyword arguments (JSON-serialisable) of an agent like this one."""

    @abc.abstractmethod
    def state_dict(self) -> dict[str, np.ndarray]:
        """Every array needed to continue exactly as this agent would (new arrays)."""

    @abc.abstractmethod
    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output; ValueError and no change if it does not fit."""

    def save(self, path: str | Path) -> None:
        """Write this agent to ``path`` (exactly that name; replaced atomically).

        :func:`qorl.load_agent` reads it back. The file records the qorl version.
        """
        write_agent_file(
            path,
            agent_class=type(self).__name__,
            n_states=self.n_states,
            n_actions=self.n_actions,
            config=self.get_config(),
            rng_state=self.rng.bit_generator.state,
            arrays=self.state_dict(),
        )
