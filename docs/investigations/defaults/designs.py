"""Candidate default designs, built on the library's agents without changing them.

A design is a dict of settings (see ``DESIGNS``):

* ``gamma``: a number, or ``"horizon"`` for gamma = 1 - 1/H with H the env's time
  limit (the effective horizon 1/(1 - gamma) equals the time limit).
* ``tau``, ``epsilon``, ``theta``: ``("abs", x)`` - the absolute value x (today's
  library), or ``("scale", c)`` - c times the reward scale S learned online.
* ``optimism``: ``None`` (untried pairs at Q = 0, today), or ``"rmax"``: untried
  pairs at V_max = R_hi+ / (1 - gamma) (R-max; shaped: V_max - Phi(s)).
* ``alpha``: Q-learning's step size.

The reward scale S
------------------
The agent sees every (untransformed) reward in ``observe``. It keeps
R_lo = min(0, rewards seen) and R_hi = max(0, rewards seen); S = R_hi - R_lo. Zero is
included because a terminal state is an absorbing state of reward 0 (its value is
0), so 0 is always an attainable per-step reward. S is 0 until a non-zero reward is
seen; then Q is identically 0 and every action is equally good: tau = inf (uniform)
and theta = 0 (nothing changes, so nothing is propagated). S is homogeneous of
degree 1 in the rewards: multiplying every reward by c > 0 multiplies S, tau,
epsilon, theta, V_max and every Q by c, so the agent's choices (Boltzmann over
Q / tau, (Q + bonus) / tau) and the planner's (priority / theta) are unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.q_learning import QLearningAgent
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.planning.value_iteration import ValueIteration

PAPER: dict[str, Any] = {
    "gamma": 0.95,
    "tau": ("abs", 0.02),
    "epsilon": ("abs", 0.02),
    "theta": ("abs", 1e-4),
    "nu": 0.1,
    "optimism": None,
    "alpha": 0.3,
}


def design(**changes: Any) -> dict[str, Any]:
    d = dict(PAPER)
    d.update(changes)
    return d


DESIGNS: dict[str, dict[str, Any]] = {
    "paper": PAPER,
    # gamma alone
    "g995": design(gamma=0.995),
    "gH": design(gamma="horizon"),
    # scale-free temperature / bonus / theta (no optimism)
    "S": design(gamma="horizon", tau=("scale", 0.02), epsilon=("scale", 0.02),
                theta=("scale", 1e-4)),
    # + optimism
    "SO": design(gamma="horizon", tau=("scale", 0.02), epsilon=("scale", 0.02),
                 theta=("scale", 1e-4), optimism="rmax"),
    # the chosen design: bounded optimism, bonus 0.05 S; Q-learning: no optimism, tau 0.005 S
    "F": design(gamma="horizon", tau=("scale", 0.02), epsilon=("scale", 0.05),
                theta=("scale", 1e-4), optimism="rbar", q_optimism=None, q_tau=("scale", 0.005)),
    # the candidate: SO with a larger directed-exploration bonus (ps+de only)
    "D": design(gamma="horizon", tau=("scale", 0.02), epsilon=("scale", 0.1),
                theta=("scale", 1e-4), optimism="rmax"),
}


def parse(name: str) -> dict[str, Any]:
    """A named design (``DESIGNS``) or tokens joined by '_' applied to the paper's values:

    ``gH`` / ``g0.99`` gamma; ``tS0.02`` / ``tA0.02`` tau (Scale / Absolute);
    ``eS..`` / ``eA..`` epsilon; ``thS..`` / ``thA..`` theta; ``rmax`` / ``noopt``
    optimism; ``a0.3`` constant alpha, ``ap0.7`` alpha = 1 / n(s, a)^0.7; ``nu0.1``.
    A leading named design is the base: ``SO_tS0.05``.
    """
    if name in DESIGNS:
        return dict(DESIGNS[name])
    tokens = name.split("_")
    d = dict(DESIGNS[tokens[0]]) if tokens[0] in DESIGNS else dict(PAPER)
    if tokens[0] in DESIGNS:
        tokens = tokens[1:]
    for tok in tokens:
        if tok == "gH":
            d["gamma"] = "horizon"
        elif tok == "rmax":
            d["optimism"] = "rmax"
        elif tok == "r1":
            d["optimism"] = "r1"
        elif tok == "rbar":
            d["optimism"] = "rbar"
        elif tok == "noopt":
            d["optimism"] = None
        elif tok.startswith("qt"):
            d["q_tau"] = ("scale", float(tok[2:]))
        elif tok.startswith("th"):
            d["theta"] = ({"S": "scale", "A": "abs"}[tok[2]], float(tok[3:]))
        elif tok.startswith("nu"):
            d["nu"] = float(tok[2:])
        elif tok.startswith("ap"):
            d["alpha"] = ("power", float(tok[2:]))
        elif tok[0] in "te":
            key = {"t": "tau", "e": "epsilon"}[tok[0]]
            d[key] = ({"S": "scale", "A": "abs"}[tok[1]], float(tok[2:]))
        elif tok[0] == "g":
            d["gamma"] = float(tok[1:])
        elif tok[0] == "a":
            d["alpha"] = float(tok[1:])
        else:
            raise ValueError(f"unknown design token {tok!r}")
    return d


def _resolve(spec: tuple[str, float], scale: float) -> float:
    kind, x = spec
    return x if kind == "abs" else x * scale


class _ScaleMixin:
    """Tracks R_lo, R_hi (0 included) and rescales tau, epsilon, theta and optimism."""

    d: dict[str, Any]
    r_lo: float
    r_hi: float

    def _init_scale(self, d: dict[str, Any]) -> None:
        self.d = d
        self.r_lo = 0.0
        self.r_hi = 0.0
        self.v_max = 0.0
        self.rescales = 0
        self.r_sum = 0.0
        self.r_count = 0

    @property
    def scale(self) -> float:
        return self.r_hi - self.r_lo

    def _see_reward(self, r: float) -> None:
        self.r_sum += r
        self.r_count += 1
        if self.d["optimism"] == "rbar" and changed(self._opt_value(), self.v_max):
            self._apply_scale()
        if self.r_lo <= r <= self.r_hi:
            return
        self.r_lo = min(self.r_lo, r)
        self.r_hi = max(self.r_hi, r)
        self.rescales += 1
        self._apply_scale()

    def _opt_value(self) -> float:
        gamma: float = self.gamma  # type: ignore[attr-defined]
        return optimistic_value(self.d, self.r_hi, gamma, self.r_sum / max(self.r_count, 1))

    def _temperature(self) -> float:
        spec = self.d["tau"]
        if spec[0] == "scale":
            return spec[1] * self.scale if self.scale > 0 else np.inf
        return float(spec[1])

    def _apply_scale(self) -> None:
        raise NotImplementedError


def optimistic_value(d: dict[str, Any], r_hi: float, gamma: float, r_mean: float = 0.0) -> float:
    """Q of an untried pair: R_hi+ / (1 - gamma) (``rmax``), R_hi+ (``r1``), or
    max(R_hi+, r_mean+ / (1 - gamma)) (``rbar``: the best single reward, then the end;
    or the mean reward seen so far, forever)."""
    if d["optimism"] == "rmax":
        return max(r_hi, 0.0) / (1.0 - gamma)
    if d["optimism"] == "r1":
        return max(r_hi, 0.0)
    if d["optimism"] == "rbar":
        return max(r_hi, 0.0, r_mean / (1.0 - gamma))
    raise ValueError(d["optimism"])


def changed(new: float, old: float) -> bool:
    """Re-apply the optimistic value when it moved by more than 10% (or left 0)."""
    if old == 0.0 or new == 0.0:
        return new != old
    return not (old / 1.1 <= new <= old * 1.1)


def resolve_gamma(d: dict[str, Any], H: int) -> float:
    g = d["gamma"]
    if g == "horizon":
        return 1.0 - 1.0 / H
    return float(g)


class ScaledModelBased(_ScaleMixin, ModelBasedAgent):
    def __init__(self, n_states: int, n_actions: int, d: dict[str, Any], H: int,
                 planner: str, exploration: str, seed: Any, potential: Any = None) -> None:
        gamma = resolve_gamma(d, H)
        super().__init__(
            n_states, n_actions, planner=planner, exploration=exploration, gamma=gamma,
            theta=_resolve(d["theta"], 0.0), tau=1.0,
            epsilon=_resolve(d["epsilon"], 0.0), nu=d["nu"], potential=potential, seed=seed,
            q_init=0.0,  # the agents' own "auto" optimism came later; this class does its own
        )
        self._init_scale(d)
        self.explorer.tau = self._temperature()

    def _apply_scale(self) -> None:
        d, S = self.d, self.scale
        self.explorer.tau = self._temperature()
        if self.exploration_name == "directed":
            self.explorer.epsilon = _resolve(d["epsilon"], S)  # type: ignore[union-attr]
        self.planner.theta = _resolve(d["theta"], S)
        if d["optimism"] is not None:
            v_max = self._opt_value()
            if v_max != self.v_max:
                self.v_max = v_max
                self._set_untried(v_max)

    def _set_untried(self, v_max: float) -> None:
        pl = self.planner
        view = self.model.view()
        untried = (view.sa_count == 0).reshape(self.n_states, self.n_actions)
        opt = np.full(self.n_states, v_max)
        if self.shaping is not None:
            opt = opt - self.shaping.table  # shaped Q = Q - Phi(s)
        q = pl._q
        q[untried] = np.broadcast_to(opt[:, None], q.shape)[untried]
        pl._v[:] = q.max(axis=1)
        if isinstance(pl, PrioritizedSweeping):
            for sa in view.observed[: view.n_observed]:
                pl.promote(int(sa) // self.n_actions, int(sa) % self.n_actions)
        elif isinstance(pl, ValueIteration):
            pl._converged_version = -1

    def observe(self, state: int, action: int, reward: float, next_state: int,
                terminated: bool) -> None:
        self._see_reward(float(reward))
        super().observe(state, action, reward, next_state, terminated)


class ScaledQLearning(_ScaleMixin, QLearningAgent):
    def __init__(self, n_states: int, n_actions: int, d: dict[str, Any], H: int,
                 seed: Any) -> None:
        alpha = d["alpha"]
        super().__init__(n_states, n_actions,
                         alpha=alpha if isinstance(alpha, float) else 1.0,
                         gamma=resolve_gamma(d, H), tau=1.0, seed=seed)
        self.alpha_power = None if isinstance(alpha, float) else alpha[1]
        self._init_scale(d)
        self.explorer.tau = self._temperature()
        self.counts = np.zeros((n_states, n_actions), dtype=np.int64)

    def _apply_scale(self) -> None:
        self.explorer.tau = self._temperature()
        if self.d["optimism"] is not None:
            v_max = self._opt_value()
            if v_max != self.v_max:
                self.v_max = v_max
                self._q[self.counts == 0] = v_max

    def observe(self, state: int, action: int, reward: float, next_state: int,
                terminated: bool) -> None:
        self._see_reward(float(reward))
        self.counts[state, action] += 1
        if self.alpha_power is not None:
            self.alpha = float(self.counts[state, action]) ** -self.alpha_power
        super().observe(state, action, reward, next_state, terminated)


def build(method: str, d: dict[str, Any], n_states: int, n_actions: int, H: int, seed: Any,
          potential: Any = None) -> Any:
    if method == "q":
        dq = dict(d)
        if "q_optimism" in d:
            dq["optimism"] = d["q_optimism"]
        if "q_tau" in d:
            dq["tau"] = d["q_tau"]
        return ScaledQLearning(n_states, n_actions, dq, H, seed)
    planner, exploration = {
        "dyna": ("vi", "boltzmann"),
        "ps": ("ps", "boltzmann"),
        "ps+de": ("ps", "directed"),
        "ps+de+tr": ("ps", "directed"),
    }[method]
    return ScaledModelBased(n_states, n_actions, d, H, planner, exploration, seed,
                            potential=potential if method == "ps+de+tr" else None)
