"""Actor-critic with eligibility traces: a stochastic memoryless policy for aliased observations.

When the observation hides the state (CupFinder's 189 observations alias many robot
poses), the best policy that maps the current observation to an action is in general
*stochastic* (Singh, Jaakkola & Jordan, ICML 1994), and a maximum-likelihood model over
observations averages over the hidden states, so planning on it yields a deterministic
policy that can loop forever. This agent learns the stochastic policy directly, by
the policy gradient on *observed* returns, which the aliasing does not bias
(Jaakkola, Singh & Jordan, NIPS 1995; Williams & Singh, NIPS 1998: the gradient of a
memoryless policy's return is ``sum_o d(o) sum_a grad pi(a | o) Q_pi(o, a)`` with the
observation's values averaged over the hidden states the policy visits).

Policy (actor): a softmax table over preferences ``h``, plus, with the model prior
(``prior=True``, the default), the values of Prioritized Sweeping on the learned
maximum-likelihood model at a temperature ``tau_p = prior_tau * S``:

    pi(a | o) = exp(h(o, a) + Q_model(o, a) / tau_p) / sum_b exp(h(o, b) + Q_model(o, b) / tau_p),

with ``h = 0`` at the start. The model gives the fast start of the paper's
model-based methods (the agent first acts as Boltzmann exploration over planned values
at a mild temperature); the preferences ``h``, learned from observed returns, correct
what the aliasing biases in those values. Without the prior, ``pi`` starts uniform.

Critic: the TD error of a state value,

    delta_t = r_t + gamma V(o_{t+1}) - V(o_t)        (no future value after a terminal o'),

with ``V`` learned by TD(lambda) with replacing traces (Singh & Sutton 1996),
``e <- gamma lambda e; e(o_t) = 1; V <- V + alpha delta_t e`` (``critic="td"``), or
taken from a learned model (``critic="model"``): ``V(o) = max_a Q(o, a)`` of
Prioritized Sweeping on the maximum-likelihood model, planned in the idle time of
:meth:`plan` (Moore & Atkeson 1993; the paper's planner). Either critic is only a
baseline: the traces carry each TD error back over the last ``1 / (1 - gamma lambda)``
steps, so with lambda near 1 the actor's update approaches the observed (Monte-Carlo)
return, whatever the critic's bias in aliased observations (the lambda-return /
generalized advantage estimate, Sutton & Barto 2018 sec. 13.5-13.6; Schulman et al.
2016).

Actor update with an accumulating eligibility trace of the score,

    z <- gamma lambda z + grad_h log pi(a_t | o_t)     (row o_t: onehot(a_t) - pi(. | o_t)),
    h <- h + beta delta_t / S z,

with ``S`` the range of the rewards seen (:class:`~qorl.agents.scale_free.RewardScale`;
no update while ``S = 0``), so that the policy's steps do not depend on the reward
unit. Traces are cleared when an episode ends (a terminal ``o'``, or an ``act`` from an
observation that is not the last one observed: the first of a new episode after a
time-limit truncation).

The gradient of ``log pi`` with respect to ``h`` is the same with or without the prior
(the prior is a fixed offset of the logits at each step). The model is planned in
:meth:`plan` (the robot's idle time), as in the paper's agents.

Hyperparameters and defaults (chosen on CupFinder by a rule fixed before measuring,
in two rounds, docs/experiments.md, "A stochastic policy for aliased observations"): ``lam``
(lambda) 0.97, ``alpha`` 0.1, ``beta`` 0.6, ``critic`` ``"td"``, ``prior`` on with
``prior_tau`` 0.01 and ``prior_epsilon`` 0.01 (on CupFinder's rewards, S = 2: the
paper's PS+DE, tau = epsilon = 0.02, so that the agent starts as PS+DE acts). The
agent's ``q`` is the value table its Boltzmann policy is over (``Q_model + tau_p h``
with the prior, ``h`` without; its argmax is the most probable action, the greedy
policy); ``updates`` counts one critic/actor update per
observed experience plus the planner's backups.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numba
import numpy as np

from qorl._types import FloatArray, SeedLike, as_generator, read_only
from qorl._validation import (
    DEFAULT_GAMMA,
    check_bool,
    check_budget,
    check_experience,
    check_gamma,
    check_positive_int,
    check_real,
    check_theta,
)
from qorl.agents import _common as c
from qorl.agents.scale_free import Optimism, RewardScale
from qorl.exploration import DEFAULT_NU
from qorl.exploration.boltzmann import BoltzmannExploration
from qorl.exploration.directed import DirectedExploration
from qorl.model.tabular import TabularModel
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.shaping.potential import Potential

#: The critics the agent can be built with.
CRITICS: tuple[str, ...] = ("td", "model")
#: Defaults (docs/core.md: how they were chosen).
DEFAULT_LAMBDA: float = 0.97
DEFAULT_CRITIC_STEP: float = 0.1
DEFAULT_ACTOR_STEP: float = 0.6
#: The model prior's temperature per unit of reward scale.
DEFAULT_PRIOR_TAU: float = 0.01
#: The model prior's directed-exploration bonus per unit of reward scale.
DEFAULT_PRIOR_EPSILON: float = 0.01
#: The model critic's planner threshold (the paper's theta).
DEFAULT_MODEL_THETA: float = 1e-4


@numba.njit(cache=True)
def trace_update(
    h: np.ndarray,
    v: np.ndarray,
    z: np.ndarray,
    e: np.ndarray,
    s: int,
    a: int,
    probs: np.ndarray,
    decay: float,
    critic_step: float,
    actor_step: float,
) -> None:
    """One step of the traces and the two updates, in place.

    ``z <- decay z; z[s] -= probs; z[s, a] += 1; e <- decay e; e[s] = 1`` (replacing),
    then ``V += critic_step e`` and ``h += actor_step z`` (the steps already carry
    delta). ``critic_step = 0`` leaves ``V`` and ``e`` unused.
    """
    n_states, n_actions = h.shape
    for i in range(n_states):
        e[i] *= decay
        for b in range(n_actions):
            z[i, b] *= decay
    e[s] = 1.0
    for b in range(n_actions):
        z[s, b] -= probs[b]
    z[s, a] += 1.0
    for i in range(n_states):
        if critic_step != 0.0 and e[i] != 0.0:
            v[i] += critic_step * e[i]
        for b in range(n_actions):
            if z[i, b] != 0.0:
                h[i, b] += actor_step * z[i, b]


class ActorCriticAgent(c.ExploringAgent):
    """Tabular softmax actor-critic with eligibility traces (module docstring).

    Action selection is the agents' shared one (:class:`~qorl.agents._common.
    ExploringAgent`) on the value table ``q = Q_model + tau_p h`` with the paper's
    directed exploration at temperature ``tau_p`` and bonus ``epsilon_p`` (``prior``),
    which draws from ``exp((Q_model + epsilon_p sqrt(m / n)) / tau_p + h)``; without
    the prior, ``q = h`` with Boltzmann exploration at temperature 1.

    Parameters
    ----------
    n_states, n_actions:
        Sizes of the discrete spaces (observations and actions).
    gamma:
        Discount in [0, 1] (default :data:`qorl._validation.DEFAULT_GAMMA`;
        :func:`qorl.make_agent` with an env uses 1 - 1/H for a time limit H).
    lam:
        The traces' lambda in [0, 1] (default :data:`DEFAULT_LAMBDA`).
    alpha:
        The TD critic's step in (0, 1] (default :data:`DEFAULT_CRITIC_STEP`).
    beta:
        The actor's step >= 0 per unit of TD error / reward scale (default
        :data:`DEFAULT_ACTOR_STEP`).
    critic:
        ``"td"`` (default: TD(lambda) state values) or ``"model"`` (max_a Q of
        Prioritized Sweeping on the learned model, planned in :meth:`plan`).
    prior:
        Add the model's planned values to the logits (default True; module docstring).
    prior_tau:
        The prior's temperature per unit of reward scale, > 0 (default
        :data:`DEFAULT_PRIOR_TAU`); unused without the prior.
    prior_epsilon:
        The prior's directed-exploration bonus per unit of reward scale, >= 0 (default
        :data:`DEFAULT_PRIOR_EPSILON`): the prior's values are the paper's
        ``Q + epsilon sqrt(m / n)`` with ``nu`` = :data:`qorl.exploration.DEFAULT_NU`.
    theta:
        The planner's threshold >= 0 (default :data:`DEFAULT_MODEL_THETA`); unused
        with neither the prior nor the model critic.
    potential:
        Optional shaping potential Phi: the agent learns from r + gamma Phi(s') - Phi(s).
    seed:
        Seed or Generator of the action choices.
    """

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        *,
        gamma: float = DEFAULT_GAMMA,
        lam: float = DEFAULT_LAMBDA,
        alpha: float = DEFAULT_CRITIC_STEP,
        beta: float = DEFAULT_ACTOR_STEP,
        critic: str = "td",
        prior: bool = True,
        prior_tau: float = DEFAULT_PRIOR_TAU,
        prior_epsilon: float = DEFAULT_PRIOR_EPSILON,
        theta: float = DEFAULT_MODEL_THETA,
        potential: Potential | None = None,
        seed: SeedLike = None,
    ) -> None:
        self.n_states = check_positive_int("n_states", n_states)
        self.n_actions = check_positive_int("n_actions", n_actions)
        self.gamma = check_gamma(gamma)
        self.lam = check_real("lam", lam, low=0.0, high=1.0)
        self.alpha = check_real("alpha", alpha, low=0.0, high=1.0, low_open=True)
        self.beta = check_real("beta", beta, low=0.0, finite=True)
        if critic not in CRITICS:
            raise ValueError(f"critic must be one of {CRITICS}, got {critic!r}")
        self.critic = critic
        self.prior = check_bool("prior", prior)
        self.prior_tau = check_real("prior_tau", prior_tau, low=0.0, low_open=True, finite=True)
        self.prior_epsilon = check_real("prior_epsilon", prior_epsilon, low=0.0, finite=True)
        self.theta = check_theta(theta)
        self.shaping = c.make_shaping(potential, self.n_states, self.gamma)
        self.rng = as_generator(seed)
        self.epsilon_per_scale = self.prior_epsilon
        #: The policy: Boltzmann over q (directed exploration with the prior).
        self.explorer: BoltzmannExploration | DirectedExploration = (
            DirectedExploration(self.n_states, self.n_actions, 0.0, DEFAULT_NU, float("inf"))
            if self.prior
            else BoltzmannExploration(1.0)
        )
        self.auto = {"tau": self.prior, "epsilon": self.prior, "q_init": False}
        self._optimism = Optimism()
        shape = (self.n_states, self.n_actions)
        self._h: FloatArray = np.zeros(shape)
        self._h_view = read_only(self._h)
        self._u: FloatArray = np.zeros(shape)
        self._u_view = read_only(self._u)
        self._v: FloatArray = np.zeros(self.n_states)
        self._z: FloatArray = np.zeros(shape)
        self._e: FloatArray = np.zeros(self.n_states)
        self._probs: FloatArray = np.empty(self.n_actions)
        self.reward_scale = RewardScale()
        self._steps = 0
        self._updates = 0
        self._last = -1  # the last observed next state of an unfinished episode
        self.model: TabularModel | None = None
        self.planner: PrioritizedSweeping | None = None
        if critic == "model" or self.prior:
            self.model = TabularModel(self.n_states, self.n_actions)
            self.planner = PrioritizedSweeping(self.model, self.gamma, self.theta, 0.0)

    # -------------------------------------------------------------- acting
    def _recorded(self, s: int, a: int) -> None:
        if self._last >= 0 and s != self._last:  # a new episode after a truncation
            self._clear_traces()
        if self.planner is not None:
            self.planner.promote(s, a)

    def _clear_traces(self) -> None:
        self._z[:] = 0.0
        self._e[:] = 0.0
        self._last = -1

    def _rescale(self) -> None:
        if isinstance(self.explorer, DirectedExploration):
            self.explorer.tau = self.reward_scale.temperature(self.prior_tau)
            self.explorer.epsilon = self.reward_scale.per_scale(self.prior_epsilon)

    def _refresh(self) -> None:
        """q = Q_model + tau_p h with the prior (Q_model while tau_p is inf: h is 0 then),
        else h."""
        if self.planner is None or not self.prior:
            np.copyto(self._u, self._h)
            return
        np.copyto(self._u, self.planner.q)
        if np.isfinite(self.explorer.tau):
            self._u += self.explorer.tau * self._h

    def _policy_row(self, s: int) -> FloatArray:
        """pi(. | s) now (into a buffer): the distribution ``act`` draws from."""
        tau = self.explorer.tau
        if not np.isfinite(tau):
            self._probs[:] = 1.0 / self.n_actions
            return self._probs
        if isinstance(self.explorer, DirectedExploration):
            row = self.explorer.exploration_values(self._u[s], s)
        else:
            row = self._u[s]
        np.exp((row - row.max()) / tau, out=self._probs)
        self._probs /= self._probs.sum()
        return self._probs

    # -------------------------------------------------------------- learning
    def _value(self, s: int) -> float:
        if self.critic == "td" or self.planner is None:
            return float(self._v[s])
        return float(self.planner.q[s].max())

    def observe(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> None:
        """One TD error, the traces and both updates (module docstring)."""
        s, a, r, s2, term = check_experience(
            self.n_states, self.n_actions, state, action, reward, next_state, terminated
        )
        self._see_reward(r)
        if self.shaping is not None:
            r = self.shaping.transform(r, s, s2, term)
        delta = r + (0.0 if term else self.gamma * self._value(s2)) - self._value(s)
        scale = self.reward_scale.scale
        trace_update(
            self._h,
            self._v,
            self._z,
            self._e,
            s,
            a,
            self._policy_row(s),
            self.gamma * self.lam,
            self.alpha * delta if self.critic == "td" else 0.0,
            self.beta * delta / scale if scale > 0.0 else 0.0,
        )
        self._updates += 1
        if self.model is not None and self.planner is not None:
            self.model.update_unchecked(s, a, r, s2, term)
            self.planner.promote(s, a)
        if term:
            self._clear_traces()
        else:
            self._last = s2
        self._refresh()

    def plan(self, max_updates: int | None = None, deadline: float | None = None) -> int:
        if self.planner is None:
            check_budget(max_updates, deadline)
            return 0
        done = self.planner.plan(max_updates=max_updates, deadline=deadline)
        self._updates += done
        if done:
            self._refresh()
        return done

    @property
    def q(self) -> FloatArray:
        """The value table the policy is Boltzmann over (a read-only live view):
        Q_model + tau_p h with the prior, h without; argmax: the greedy action."""
        return self._u_view

    @property
    def preferences(self) -> FloatArray:
        """The learned preferences h (a read-only live view)."""
        return self._h_view

    @property
    def values(self) -> FloatArray:
        """The critic's state values V (a copy)."""
        if self.critic == "td" or self.planner is None:
            return self._v.copy()
        return np.asarray(self.planner.q).max(axis=1)

    @property
    def updates(self) -> int:
        return self._updates

    # ---------------------------------------------------------------- persistence
    def get_config(self) -> dict[str, Any]:
        return {
            "gamma": self.gamma,
            "lam": self.lam,
            "alpha": self.alpha,
            "beta": self.beta,
            "critic": self.critic,
            "prior": self.prior,
            "prior_tau": self.prior_tau,
            "prior_epsilon": self.prior_epsilon,
            "theta": self.theta,
        }

    def state_dict(self) -> dict[str, np.ndarray]:
        state: dict[str, np.ndarray] = {
            "preferences": self._h.copy(),
            "values": self._v.copy(),
            "actor_trace": self._z.copy(),
            "critic_trace": self._e.copy(),
            "counters": np.array([self._steps, self._updates, self._last], dtype=np.int64),
            "reward_scale": self.reward_scale.state(),
        }
        state.update(c.with_prefix("explorer.", self.explorer.state_dict()))
        if self.model is not None and self.planner is not None:
            state.update(c.with_prefix("model.", self.model.state_dict()))
            state.update(c.with_prefix("planner.", self.planner.state_dict()))
        if self.shaping is not None:
            assert self.shaping.table is not None
            state["potential"] = self.shaping.table.copy()
        return state

    def load_state_dict(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict` output; everything is checked first, so on a
        ValueError this agent is unchanged."""
        c.check_keys(state, self.state_dict())
        c.check_potential(self.shaping, state)
        shape = (self.n_states, self.n_actions)
        arrays = {k: np.asarray(state[k], dtype=np.float64) for k in ("preferences", "actor_trace")}
        vectors = {k: np.asarray(state[k], dtype=np.float64) for k in ("values", "critic_trace")}
        counters = np.asarray(state["counters"])
        if (
            any(x.shape != shape or not np.isfinite(x).all() for x in arrays.values())
            or any(
                x.shape != (self.n_states,) or not np.isfinite(x).all() for x in vectors.values()
            )
            or counters.shape != (3,)
            or counters[0] < 0
            or counters[1] < 0
            or not -1 <= counters[2] < self.n_states
        ):
            raise ValueError("actor-critic state has the wrong shapes or values")
        scale = RewardScale()
        scale.load(np.asarray(state["reward_scale"]))
        model, planner = self.model, self.planner
        if self.model is not None:
            model = TabularModel.from_state_dict(
                self.n_states, self.n_actions, c.part("model.", state)
            )
            planner = PrioritizedSweeping(model, self.gamma, self.theta, 0.0)
            planner.load_state_dict(c.part("planner.", state))
        self.explorer.load_state_dict(c.part("explorer.", state))  # checks, then loads
        self._h[:] = arrays["preferences"]
        self._z[:] = arrays["actor_trace"]
        self._v[:] = vectors["values"]
        self._e[:] = vectors["critic_trace"]
        self._steps, self._updates, self._last = (int(x) for x in counters)
        self.reward_scale = scale
        self.model, self.planner = model, planner
        self._rescale()
        self._refresh()

    def __repr__(self) -> str:
        return (
            f"ActorCriticAgent(n_states={self.n_states}, n_actions={self.n_actions}, "
            f"gamma={self.gamma}, lam={self.lam}, alpha={self.alpha}, beta={self.beta}, "
            f"critic={self.critic!r}, prior={self.prior})"
        )
