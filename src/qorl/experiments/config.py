"""The paper's simulation experiments as data (Fig. 2b, 2c of the ICRA 2006 paper).

An experiment is a frozen :class:`ExperimentConfig`: which methods (each a frozen
:class:`MethodSpec`), how many runs, how many real interactions per run, the shared
Boltzmann temperature, the held-out evaluation and the "learned" criteria. Nothing
here runs anything; :mod:`qorl.experiments.runner` executes one run of one method,
:mod:`qorl.experiments.backends` many of them in parallel.

Seeding (so that run ``i`` of method ``m`` is reproducible on its own)
-------------------------------------------------------------------------
Run ``i`` of method ``m`` draws all of its randomness from ::

    SeedSequence(entropy=master_seed, spawn_key=(crc32(m), i))

(:func:`run_seed_sequence`), whose two children (``.spawn(2)``) seed the agent's
exploration and the training environment. The key depends only on the master seed,
the method's *name* and the run index, never on which other methods or runs are in
the same experiment, on the backend or on the worker that executes it. Runs of
different sweep points share seeds (common random numbers), so they differ only in
the swept parameter.

Held-out evaluation layouts
---------------------------
Every ``eval_every`` interactions the greedy policy is evaluated (no learning) on the
layouts ``env.reset(seed=eval_seed_base + k)`` for ``k < eval_layouts``. Training
episodes start from ``env.reset(seed=t)`` with ``t = generate_state(1)[0] < 2**32`` of
the run's environment seed sequence, and later layouts continue that episode's
generator; with ``eval_seed_base = 2**32`` no evaluation seed equals a training
seed, and a continued training stream coinciding with a freshly seeded evaluation
layout has negligible probability (continuous random positions).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: The methods of the paper's Fig. 2, in its order (each adds one technique).
METHOD_ORDER: tuple[str, ...] = ("q", "dyna", "ps", "ps+de", "ps+de+tr")

#: The Boltzmann temperature of the paper experiment, shared by all methods (the paper
#: gives none; chosen by the sweep in docs/experiments.md, "Choosing tau"). Written out
#: here so that the experiment does not depend on the library's defaults.
PAPER_TAU: float = 0.02
#: The paper's discount factor.
PAPER_GAMMA: float = 0.95


@dataclass(frozen=True)
class MethodSpec:
    """One learner of the paper's Fig. 2 and how it is trained."""

    name: str
    """Registry name passed to :func:`qorl.make_agent` and key in ``summary.json``
    (one of ``q``, ``dyna``, ``ps``, ``ps+de``, ``ps+de+tr``)."""
    label: str
    """Human-readable name used in figures and tables."""
    planning_budget: int
    """At most this many value updates after each real interaction (paper: 2000 for
    Dyna and the PS variants; 0 for Q-learning, which has no model)."""
    agent_kwargs: tuple[tuple[str, float | int | str | bool], ...] = ()
    """Extra keyword arguments for :func:`qorl.make_agent` (e.g. ``alpha`` for
    Q-learning, ``theta`` for PS, ``epsilon``/``nu`` for directed exploration), as
    sorted ``(key, value)`` pairs so that the spec stays hashable."""
    transformed_reward: bool = False
    """Pass the CupFinder potential ``Phi`` (:func:`qorl.envs.cupfinder.potential_table`)
    so that the agent learns from r + gamma*Phi(s') - Phi(s)."""
    agent: str = ""
    """Registry name for :func:`qorl.make_agent` when it differs from ``name`` (a named
    variant, e.g. ``ps+de`` for a variant called ``ps+de@q1``); empty: ``name``. A
    variant's runs use the seeds of its agent's paper method (common random numbers)."""
    tau: float | None = None
    """This method's own Boltzmann temperature; None: the experiment's ``tau``."""

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("MethodSpec.name must be non-empty")
        if self.planning_budget < 0:
            raise ValueError(f"planning_budget must be >= 0, got {self.planning_budget!r}")
        if self.tau is not None and not (np.isfinite(self.tau) and self.tau > 0):
            raise ValueError(f"MethodSpec.tau must be a positive number, got {self.tau!r}")

    @property
    def agent_name(self) -> str:
        """The registry name passed to :func:`qorl.make_agent`."""
        return self.agent or self.name

    @property
    def seed_name(self) -> str:
        """The name whose run seeds this spec uses: its agent's (see :attr:`agent`)."""
        return self.agent_name

    @property
    def kwargs(self) -> dict[str, Any]:
        """``agent_kwargs`` as a dict."""
        return dict(self.agent_kwargs)

    def with_overrides(self, **overrides: Any) -> MethodSpec:
        """A copy with ``planning_budget`` and/or agent keyword arguments replaced."""
        budget = int(overrides.pop("planning_budget", self.planning_budget))
        merged = {**self.kwargs, **overrides}
        return dataclasses.replace(
            self, planning_budget=budget, agent_kwargs=tuple(sorted(merged.items()))
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (inverse: :meth:`from_dict`); ``agent`` and ``tau`` only
        when set."""
        data: dict[str, Any] = {
            "name": self.name,
            "label": self.label,
            "planning_budget": self.planning_budget,
            "agent_kwargs": self.kwargs,
            "transformed_reward": self.transformed_reward,
        }
        if self.agent:
            data["agent"] = self.agent
        if self.tau is not None:
            data["tau"] = self.tau
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> MethodSpec:
        """Rebuild a spec written by :meth:`to_dict`."""
        return cls(
            name=str(data["name"]),
            label=str(data["label"]),
            planning_budget=int(data["planning_budget"]),
            agent_kwargs=tuple(sorted(dict(data.get("agent_kwargs", {})).items())),
            transformed_reward=bool(data.get("transformed_reward", False)),
            agent=str(data.get("agent", "")),
            tau=None if data.get("tau") is None else float(data["tau"]),
        )


#: The five methods with the paper's parameters (SPEC section 5), every one written
#: out (none is left to :func:`qorl.make_agent`'s defaults): Q-learning with
#: Boltzmann exploration and a constant alpha = 0.3 (the best in [0.1, 0.8]); Dyna =
#: value iteration on the ML model with at most 2000 backups per real step and
#: theta = 1e-4; PS with at most 2000 backups
#: per step and theta = 1e-4; PS+DE adds directed exploration (epsilon = 0.02,
#: nu = 0.1); PS+DE+TR adds the transformed reward with the CupFinder potential. All
#: start from Q = 0 (q_init); gamma = 0.95 and tau = 0.02 are the experiment's
#: (:data:`PAPER_GAMMA`, :data:`PAPER_TAU`).
PAPER_METHODS: tuple[MethodSpec, ...] = (
    MethodSpec(
        "q",
        "Q-learning",
        0,
        (
            ("alpha", 0.3),
            ("alpha_schedule", "constant"),
            ("exploration", "boltzmann"),
            ("q_init", 0.0),
        ),
    ),
    MethodSpec("dyna", "Dyna", 2000, (("q_init", 0.0), ("theta", 1e-4))),
    MethodSpec("ps", "PS", 2000, (("q_init", 0.0), ("theta", 1e-4))),
    MethodSpec(
        "ps+de",
        "PS+DE",
        2000,
        (("epsilon", 0.02), ("nu", 0.1), ("q_init", 0.0), ("theta", 1e-4)),
    ),
    MethodSpec(
        "ps+de+tr",
        "PS+DE+TR",
        2000,
        (("epsilon", 0.02), ("nu", 0.1), ("q_init", 0.0), ("theta", 1e-4)),
        transformed_reward=True,
    ),
)

#: Default number of real interactions per run (see docs/experiments.md for how it
#: was chosen: enough for every method's curve to flatten).
DEFAULT_INTERACTIONS: int = 30_000


#: Methods beyond the paper that ``qorl reproduce --methods`` also runs by name (never
#: by default), with every setting written out as for the paper's: ``ac-lambda``, the
#: actor-critic with eligibility traces for aliased observations, with the model prior
#: planned by PS (at most 2000 backups per step, as the paper's PS); its policy is a
#: softmax over learned preferences and the prior, so the experiment's tau is unused
#: (docs/core.md).
BEYOND_PAPER_METHODS: tuple[MethodSpec, ...] = (
    MethodSpec(
        "ac-lambda",
        "AC(lambda)",
        2000,
        (
            ("alpha", 0.1),
            ("beta", 0.6),
            ("critic", "td"),
            ("lam", 0.97),
            ("prior", True),
            ("prior_epsilon", 0.01),
            ("prior_tau", 0.01),
            ("theta", 1e-4),
        ),
    ),
)
#: Every method name ``--methods`` accepts: the paper's, then those beyond it.
KNOWN_METHODS: tuple[str, ...] = METHOD_ORDER + tuple(m.name for m in BEYOND_PAPER_METHODS)


def paper_method(name: str) -> MethodSpec:
    """The :data:`PAPER_METHODS` entry called ``name`` (``ValueError`` if unknown)."""
    for spec in PAPER_METHODS:
        if spec.name == name:
            return spec
    known = ", ".join(METHOD_ORDER)
    raise ValueError(f"unknown method {name!r} (known: {known})")


def paper_agent_kwargs(name: str) -> dict[str, Any]:
    """The :func:`qorl.make_agent` keywords of the paper experiment's method ``name``:
    its :data:`PAPER_METHODS` (or :data:`BEYOND_PAPER_METHODS`) entry's, with
    :data:`PAPER_GAMMA` and :data:`PAPER_TAU` (without the potential, which
    ``ps+de+tr`` needs as well)."""
    return {"gamma": PAPER_GAMMA, "tau": PAPER_TAU, **select_methods([name])[0].kwargs}


@dataclass(frozen=True)
class ExperimentConfig:
    """A complete, resolved description of one experiment (stored as ``config.json``)."""

    methods: tuple[MethodSpec, ...] = PAPER_METHODS
    """The learners to compare, each trained ``runs`` times."""
    runs: int = 10
    """Independent runs per method (paper: 10)."""
    interactions: int = DEFAULT_INTERACTIONS
    """Real interactions (state-action-reward-next-state iterations) per run."""
    tau: float = PAPER_TAU
    """Boltzmann temperature, one value for all methods (the paper does not give it;
    the default :data:`PAPER_TAU` was picked by a small sweep); a method's own
    ``MethodSpec.tau`` overrides it."""
    gamma: float = PAPER_GAMMA
    """Discount factor (paper: 0.95)."""
    eval_every: int = 1000
    """Evaluate the greedy and the behaviour policy every this many interactions (0:
    only at the end)."""
    eval_layouts: int = 50
    """Number of held-out layouts per evaluation (SPEC: 50)."""
    eval_seed_base: int = 2**32
    """Held-out layout k is ``reset(seed=eval_seed_base + k)``; >= 2**32 keeps it
    disjoint from the 32-bit training reset seeds."""
    eval_max_steps: int = 500
    """Cap of an evaluation episode; a truncated episode counts as this many actions."""
    master_seed: int = 0
    """Root entropy of every run's :class:`numpy.random.SeedSequence`."""
    env_kwargs: tuple[tuple[str, Any], ...] = (("perception", "geometry"),)
    """Keyword arguments of ``gymnasium.make("qorl/CupFinder-v0", ...)`` and of
    :func:`qorl.envs.cupfinder.evaluate_policy`, as sorted pairs (e.g.
    ``("memory", 6)`` for the observation with memory)."""
    criterion_window: int = 50
    """K: training-episode criterion uses the moving average of the last K episodes
    (50: layout difficulty varies so much that a 20-episode mean is very noisy)."""
    criterion_factor: float = 2.0
    """F: "learned" when that moving average stays <= F x the scripted controller's mean."""
    heldout_factor: float = 2.0
    """Held-out criterion: mean actions <= this factor x the scripted controller's mean."""
    heldout_success: float = 0.9
    """Held-out criterion: success rate >= this value."""

    def __post_init__(self) -> None:
        if not self.methods:
            raise ValueError("methods must not be empty")
        names = [m.name for m in self.methods]
        if len(set(names)) != len(names):
            raise ValueError(f"methods must be distinct, got {names!r}")
        for name, value in (("runs", self.runs), ("interactions", self.interactions)):
            if int(value) != value or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not (np.isfinite(self.tau) and self.tau > 0):
            raise ValueError(f"tau must be a positive number, got {self.tau!r}")
        if not (0.0 <= self.gamma < 1.0):
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma!r}")
        if self.eval_every < 0:
            raise ValueError(f"eval_every must be >= 0, got {self.eval_every!r}")
        if self.eval_layouts <= 0:
            raise ValueError(f"eval_layouts must be positive, got {self.eval_layouts!r}")
        if self.eval_seed_base < 0:
            raise ValueError(f"eval_seed_base must be >= 0, got {self.eval_seed_base!r}")
        if self.master_seed < 0:
            raise ValueError(f"master_seed must be >= 0, got {self.master_seed!r}")
        if self.criterion_window <= 0:
            raise ValueError(f"criterion_window must be positive, got {self.criterion_window!r}")
        if self.criterion_factor <= 0 or self.heldout_factor <= 0:
            raise ValueError("criterion_factor and heldout_factor must be positive")
        if not (0.0 <= self.heldout_success <= 1.0):
            raise ValueError(f"heldout_success must be in [0, 1], got {self.heldout_success!r}")

    # ----------------------------------------------------------------- helpers
    @property
    def env_options(self) -> dict[str, Any]:
        """``env_kwargs`` as a dict."""
        return dict(self.env_kwargs)

    def method(self, name: str) -> MethodSpec:
        """The spec of method ``name`` in this experiment."""
        for spec in self.methods:
            if spec.name == name:
                return spec
        raise ValueError(f"method {name!r} is not part of this experiment")

    def method_tau(self, name: str) -> float:
        """The temperature of method ``name``: its own, else the experiment's."""
        own = self.method(name).tau
        return self.tau if own is None else float(own)

    def eval_seeds(self) -> list[int]:
        """The held-out layout seeds, ``eval_seed_base + k`` for ``k < eval_layouts``."""
        return [self.eval_seed_base + k for k in range(self.eval_layouts)]

    def run_fingerprint(self, method: str) -> str:
        """Hash of every setting that affects run results of ``method`` (not ``runs``,
        not the other methods) and of the simulation code (:func:`code_fingerprint`):
        a finished run is reused on resume only if it matches."""
        data = self.to_dict()
        data["code"] = code_fingerprint()
        data.pop("runs")
        data["methods"] = [self.method(method).to_dict()]
        for key in ("criterion_window", "criterion_factor", "heldout_factor", "heldout_success"):
            data.pop(key)  # analysis-only settings
        blob = json.dumps(data, sort_keys=True).encode("utf-8")
        return hashlib.sha256(blob).hexdigest()[:16]

    # ----------------------------------------------------------- (de)serialise
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (inverse: :meth:`from_dict`)."""
        data: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name == "methods":
                value = [m.to_dict() for m in value]
            elif f.name == "env_kwargs":
                value = dict(value)
            data[f.name] = value
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ExperimentConfig:
        """Rebuild a config written by :meth:`to_dict` (e.g. from ``config.json``)."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown config keys: {sorted(unknown)!r}")
        kwargs: dict[str, Any] = dict(data)
        if "methods" in kwargs:
            kwargs["methods"] = tuple(MethodSpec.from_dict(m) for m in kwargs["methods"])
        if "env_kwargs" in kwargs:
            kwargs["env_kwargs"] = tuple(sorted(dict(kwargs["env_kwargs"]).items()))
        return cls(**kwargs)

    def replace(self, **changes: Any) -> ExperimentConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


#: The parts of qorl whose source determines a run's numbers (paths under ``qorl/``).
_SIMULATION_CODE: tuple[str, ...] = (
    "agents",
    "model",
    "planning",
    "exploration",
    "shaping",
    "envs",
    "training.py",
    "_types.py",
    "experiments/config.py",
    "experiments/runner.py",
)


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """Hash of the source of the simulation code (agents, model, planners,
    exploration, shaping, environments, the training loop, the runner), so that runs
    made by other code are never resumed as if they were current."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for part in _SIMULATION_CODE:
        path = root / part
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for file in files:
            if file.is_file():
                digest.update(str(file.relative_to(root)).encode("utf-8"))
                digest.update(file.read_bytes())
    return digest.hexdigest()[:16]


def select_methods(names: Sequence[str] | None) -> tuple[MethodSpec, ...]:
    """The :data:`PAPER_METHODS` (or :data:`BEYOND_PAPER_METHODS`) specs for ``names``
    in the given order (all of the paper's if None)."""
    if names is None:
        return PAPER_METHODS
    if not names:
        raise ValueError("methods must not be empty")
    beyond = {m.name: m for m in BEYOND_PAPER_METHODS}
    return tuple(beyond[n] if n in beyond else paper_method(n) for n in names)


def method_key(name: str) -> int:
    """Stable 32-bit key of a method name (CRC-32 of its UTF-8 bytes)."""
    return zlib.crc32(name.encode("utf-8"))


def run_seed_sequence(master_seed: int, method: str, run_index: int) -> np.random.SeedSequence:
    """The root :class:`~numpy.random.SeedSequence` of run ``run_index`` of ``method``:
    ``SeedSequence(entropy=master_seed, spawn_key=(crc32(method), run_index))``."""
    if master_seed < 0:
        raise ValueError(f"master_seed must be >= 0, got {master_seed!r}")
    if run_index < 0:
        raise ValueError(f"run_index must be >= 0, got {run_index!r}")
    return np.random.SeedSequence(entropy=master_seed, spawn_key=(method_key(method), run_index))
