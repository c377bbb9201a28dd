"""The contracts between the layers: the model view planners read, the planners'
public API agents use, and the Exploration protocol agents hold."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from qorl.agents.model_based import ModelBasedAgent
from qorl.agents.registry import METHODS, make_agent
from qorl.exploration.base import Exploration
from qorl.exploration.boltzmann import BoltzmannExploration
from qorl.exploration.directed import DirectedExploration
from qorl.exploration.epsilon_greedy import EpsilonGreedy
from qorl.model.tabular import ModelView, TabularModel
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.planning.value_iteration import ValueIteration

SRC = Path(__file__).resolve().parents[2] / "src" / "qorl"


def _filled(model: TabularModel, n: int, seed: int = 0) -> TabularModel:
    rng = np.random.default_rng(seed)
    for _ in range(n):
        s, a = int(rng.integers(model.n_states)), int(rng.integers(model.n_actions))
        model.update(s, a, float(rng.normal()), int(rng.integers(model.n_states)), False)
    return model


def test_the_view_is_read_only_and_carries_the_version() -> None:
    model = _filled(TabularModel(5, 2), 30)
    view = model.view()
    assert isinstance(view, ModelView) and view.version == model.version == 30
    assert view.n_observed == model.n_observed
    arrays = [v for v in view if isinstance(v, np.ndarray)]
    assert len(arrays) == 9
    for array in arrays:
        assert not array.flags.writeable
        with pytest.raises(ValueError):
            array[...] = 0
    assert int(view.sa_count.sum()) == 30
    with pytest.raises(AttributeError):
        view.version = 3  # type: ignore[misc]


def test_a_view_follows_the_counts_until_the_model_grows() -> None:
    model = TabularModel(200, 2)
    view = model.view()
    model.update(0, 0, 1.0, 1, False)
    assert view.sa_count[0] == 1  # a view of the live counts ...
    assert model.view().version == 1 and view.version == 0  # ... taken at version 0
    _filled(model, 500)  # more than 64 records: the edge arrays are reallocated
    assert model.view().edges.shape[0] > view.edges.shape[0]


def test_the_model_has_no_public_arrays() -> None:
    model = _filled(TabularModel(4, 2), 10)
    public = [k for k, v in vars(model).items() if isinstance(v, np.ndarray) and k[0] != "_"]
    assert public == []


class _Watched(TabularModel):
    """A model that records the attributes read of it from outside its own methods."""

    _watching = False
    _read: set[str]

    def __getattribute__(self, name: str) -> object:
        if not name.startswith("__") and object.__getattribute__(self, "_watching"):
            caller = sys._getframe(1)
            if caller.f_locals.get("self") is not self:
                object.__getattribute__(self, "_read").add(name)
        return object.__getattribute__(self, name)


@pytest.mark.parametrize("planner", [PrioritizedSweeping, ValueIteration])
def test_planners_read_the_model_only_through_its_view(planner: type) -> None:
    model = _Watched(6, 2)
    model._read = set()
    _filled(model, 40)
    model._watching = True
    p = planner(model, 0.9, 1e-6)
    p.plan(max_updates=50)
    model._watching = False
    model.update(1, 1, 2.0, 2, False)
    model._watching = True
    p.plan()
    p.load_state_dict(p.state_dict())
    if isinstance(p, PrioritizedSweeping):
        p.promote(1, 1)
        p.priority(1, 1)
    model._watching = False
    assert p.updates > 50
    read = model._read
    assert "view" in read
    assert read <= {"view", "n_states", "n_actions", "version", "n_observed"}, read


def test_no_code_reaches_into_another_layers_private_state() -> None:
    """Agents use the planners' and the model's public API; planners the model's view."""
    offenders = []
    for path in [*SRC.joinpath("agents").glob("*.py"), *SRC.joinpath("planning").glob("*.py")]:
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if re.search(r"(?<![\w.])(planner|model|explorer|shaping|m)\._[a-z]", line):
                offenders.append(f"{path.relative_to(SRC)}:{n}: {line.strip()}")
    assert offenders == []


@pytest.mark.parametrize(
    "strategy", [BoltzmannExploration(0.1), DirectedExploration(3, 2), EpsilonGreedy(0.2)]
)
def test_every_strategy_implements_the_protocol(strategy: Exploration) -> None:
    assert isinstance(strategy, Exploration)
    config = strategy.get_config()
    rebuilt = (
        type(strategy)(3, 2, **config)  # type: ignore[call-arg]
        if isinstance(strategy, DirectedExploration)
        else type(strategy)(**config)
    )
    assert rebuilt.get_config() == config
    q = np.array([[0.0, 1.0], [2.0, 2.0], [-1.0, 0.5]])
    probs = strategy.probabilities(q)
    assert probs.shape == q.shape and np.allclose(probs.sum(axis=1), 1.0)
    action = strategy.select(q[0], 0, np.random.default_rng(0))
    strategy.record(0, action)
    strategy.load_state_dict(strategy.state_dict())


@pytest.mark.parametrize("method", METHODS)
def test_agents_hold_an_exploration(method: str) -> None:
    agent = make_agent(method, 4, 2, potential=np.zeros(4) if "tr" in method else None)
    assert isinstance(agent.explorer, Exploration)
    if isinstance(agent, ModelBasedAgent):
        assert agent.q is agent.planner.q and not agent.q.flags.writeable
