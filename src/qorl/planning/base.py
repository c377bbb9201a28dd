"""The planner interface: what an agent may ask of any planner on the learned model.

A planner owns a Q table over the model's pairs and improves it by full expected
backups on the maximum-likelihood model,

    Q(s, a) <- sum_s' p(s'|s,a) [ r(s,a,s') + gamma max_a' Q(s',a') ],

anytime: ``plan(max_updates, deadline)`` may stop after any backup and the next call
continues. The agents (:class:`qorl.agents.model_based.ModelBasedAgent`) speak to a
planner only through :class:`Planner`, never through its class:

* ``plan(max_updates=None, deadline=None) -> int``: backups until the budget, the
  ``time.perf_counter()`` deadline or the planner's own stopping rule (an empty
  queue, a converged sweep); returns how many it did.
* ``promote(s, a)``: the pair (s, a) was just chosen, or its model just changed; a
  planner that orders its backups (:class:`~qorl.planning.prioritized_sweeping.
  PrioritizedSweeping`) puts it first, one that sweeps everything
  (:class:`~qorl.planning.value_iteration.ValueIteration`) ignores it. The agent
  calls it after every ``act``/``record_action`` and after every model update.
* ``set_unobserved_q(q_init)``: the value of the pairs the model has never observed
  (scale-free optimism, :mod:`qorl.agents.scale_free`); the planner carries the new
  values to every pair that leads to them.
* ``set_reward_scale(scale)``: the range S of the rewards seen, whenever it grows
  (agents with ``"auto"`` settings); a no-op unless a planner has settings in units
  of S.
* ``q`` (read-only live view), ``updates`` (cumulative backups), ``gamma`` and
  ``theta`` (which an agent may reset between calls: the ``"auto"`` threshold).
* ``state_dict()`` / ``load_state_dict(state)``: every array that, with the model,
  lets the planner continue exactly; ValueError and no change if it does not fit.

A planner whose backups carry an exploration bonus (R-MAX, MBIE-EB: a bonus that
decreases with the visit count n(s, a) read from the model's view) fits the same
contract: its ``q`` holds the optimistic values the agent acts on, ``promote`` after
a model update re-queues the pair whose count changed, ``set_reward_scale`` puts a
scale-free bonus in units of the rewards seen, ``set_unobserved_q`` gives the value
of the unknown, and it is built by name through :mod:`qorl.planning.registry`, so no
agent changes.
"""

from __future__ import annotations

import abc

import numpy as np
import numpy.typing as npt

from qorl._types import FloatArray, read_only
from qorl._validation import (
    DEFAULT_GAMMA,
    check_gamma,
    check_positive_int,
    check_q_init,
    check_theta,
)
from qorl.model.tabular import ModelView, TabularModel
from qorl.planning import DEFAULT_Q_INIT, DEFAULT_THETA


class Planner(abc.ABC):
    """Abstract base of the anytime planners on a :class:`~qorl.model.tabular.TabularModel`.

    Holds what every planner shares: the model, gamma, theta, the Q table with its
    cached state values V(s) = max_a Q(s, a), and the backup counter. Subclasses
    implement :meth:`_init_search` (their own state, set up by the constructor),
    :meth:`plan`, :meth:`state_dict`, :meth:`load_state_dict` and
    :meth:`_unobserved_q_changed`; :meth:`promote` is a no-op unless overridden.

    The constructor takes ``(model, gamma, theta, q_init)``, checked here once: the
    learned model (read through :meth:`~qorl.model.tabular.TabularModel.view` at every
    :meth:`plan` call), the discount in [0, 1], the threshold >= 0 of the planner's
    stopping rule, and the initial Q (a scalar, a per-state array or a full table; see
    :func:`qorl._validation.check_q_init`), which never-tried pairs keep. Each planner's
    docstring says what they mean for it.
    """

    #: Pairs seen fewer times than this keep the Q of :meth:`set_unobserved_q` (1: only
    #: the never-tried pairs; Prioritized Sweeping's ``min_count`` raises it for R-MAX).
    _min_count: int = 1
    #: True for planners that take :meth:`set_bonus` and a :attr:`min_count` above 1.
    _optimism_planned: bool = False

    def __init__(
        self,
        model: TabularModel,
        gamma: float = DEFAULT_GAMMA,
        theta: float = DEFAULT_THETA,
        q_init: float | npt.ArrayLike = DEFAULT_Q_INIT,
    ) -> None:
        if not isinstance(model, TabularModel):
            raise ValueError(f"model must be a TabularModel, got {type(model).__name__}")
        self.model = model
        self.gamma = check_gamma(gamma)
        self.theta = check_theta(theta)
        self._q: FloatArray = check_q_init(q_init, model.n_states, model.n_actions)
        self._q_view = read_only(self._q)
        self._v: FloatArray = self._q.max(axis=1)
        self._updates = 0
        self._init_search()

    @abc.abstractmethod
    def _init_search(self) -> None:
        """Set up the planner's own state (a queue, a sweep position), at construction,
        after the shared part above."""

    @property
    def q(self) -> FloatArray:
        """The current Q table: a read-only live view (it changes as the planner works)."""
        return self._q_view

    @property
    def updates(self) -> int:
        """Cumulative number of value updates (full expected backups)."""
        return self._updates

    @abc.abstractmethod
    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        """Back up pairs until the budget, the deadline or the planner's stopping rule;
        return the number of backups done. ``deadline``: a ``time.perf_counter()`` value."""

    def promote(self, s: int, a: int) -> None:  # noqa: B027 (a no-op unless overridden)
        """(s, a) was just chosen or its model changed: back it up first, if this
        planner orders its backups (here: nothing to do)."""

    @property
    def min_count(self) -> int:
        """Pairs seen fewer times than this are not backed up: they keep the value of
        :meth:`set_unobserved_q` (R-MAX's "unknown" pairs; 1, the default: only the
        never-tried pairs). Planners whose backups honour it (Prioritized Sweeping)
        accept other values."""
        return self._min_count

    @min_count.setter
    def min_count(self, value: int) -> None:
        value = check_positive_int("min_count", value)
        if value != 1 and not self._optimism_planned:
            raise ValueError(
                f"{type(self).__name__} backs up every observed pair: min_count must be 1, "
                f"got {value!r}"
            )
        self._min_count = value

    def set_bonus(self, s: int, a: int, value: float) -> None:
        """Add ``value`` to every backup of (s, a) (planners that plan optimism:
        Prioritized Sweeping); ValueError here."""
        raise ValueError(f"{type(self).__name__} takes no exploration bonus")

    def set_reward_scale(self, scale: float) -> None:  # noqa: B027 (a no-op unless overridden)
        """The range S >= 0 of the rewards seen so far (:mod:`qorl.agents.scale_free`),
        given by an agent with ``"auto"`` settings whenever it grows: a planner whose
        settings are in units of S (an exploration bonus) sets them here (here:
        nothing to do; the agent itself sets an ``"auto"`` ``theta``)."""

    def set_unobserved_q(self, q_init: float | npt.ArrayLike) -> None:
        """Give every pair the model has never observed (seen fewer than ``_min_count``
        times) the Q of ``q_init`` (a scalar, a per-state array or a full table, as the
        constructor's ``q_init``).

        Observed pairs keep their Q; the planner then carries the new values to the
        pairs that lead to them (:meth:`_unobserved_q_changed`). Used by scale-free
        optimism (:mod:`qorl.agents.scale_free`), which raises untried values as
        rewards come in.
        """
        n_s, n_a = self.model.n_states, self.model.n_actions
        table = check_q_init(q_init, n_s, n_a)
        m = self.model.view()
        untried = (m.sa_count < self._min_count).reshape(n_s, n_a)
        self._q[untried] = table[untried]
        self._v[:] = self._q.max(axis=1)
        self._unobserved_q_changed(m)

    @abc.abstractmethod
    def _unobserved_q_changed(self, m: ModelView) -> None:
        """The untried pairs' Q was just reset (on model view ``m``): make the next
        backups carry it to the observed pairs."""

    @abc.abstractmethod
    def state_dict(self) -> dict[str, np.ndarray]:
        """Arrays that, with the model, let a planner continue exactly (new arrays)."""

    @abc.abstractmethod
    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output (ValueError and no change if it does not fit)."""
