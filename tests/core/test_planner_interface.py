"""The planner interface: both planners keep it, and agents build planners by name."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest

from qorl.agents.model_based import ModelBasedAgent
from qorl.model.tabular import TabularModel
from qorl.planning import registry
from qorl.planning.base import Planner
from qorl.planning.prioritized_sweeping import PrioritizedSweeping
from qorl.planning.registry import PLANNERS, make_planner
from qorl.planning.value_iteration import ValueIteration


def _model() -> TabularModel:
    model = TabularModel(4, 2)
    for s, a, r, s2, t in [(0, 0, 1.0, 1, False), (1, 1, 0.5, 2, False), (2, 0, 2.0, 3, True)]:
        model.update(s, a, r, s2, t)
    return model


@pytest.mark.parametrize("name", ["vi", "ps"])
def test_every_registered_planner_keeps_the_interface(name: str) -> None:
    model = _model()
    planner = make_planner(name, model, 0.9, 1e-6, 0.0)
    assert isinstance(planner, Planner)
    assert isinstance(planner, {"vi": ValueIteration, "ps": PrioritizedSweeping}[name])
    assert (planner.gamma, planner.theta, planner.updates) == (0.9, 1e-6, 0)
    planner.promote(0, 0)
    planner.set_reward_scale(2.0)
    done = planner.plan(max_updates=100)
    assert done == planner.updates > 0
    assert planner.q[2, 0] == 2.0  # terminal record: its reward only
    assert planner.q[1, 1] == pytest.approx(0.5 + 0.9 * 2.0)
    assert not planner.q.flags.writeable
    planner.set_unobserved_q(7.0)
    assert planner.q[3, 0] == planner.q[3, 1] == 7.0 and planner.q[0, 0] != 7.0
    planner.plan()
    assert planner.q[2, 1] == 7.0 and planner.q[1, 1] == pytest.approx(0.5 + 0.9 * 7.0)
    copy = make_planner(name, model, 0.9, 1e-6)
    copy.load_state_dict(planner.state_dict())
    np.testing.assert_array_equal(copy.q, planner.q)
    assert copy.updates == planner.updates


def test_promote_is_a_no_op_for_value_iteration() -> None:
    planner = ValueIteration(_model(), 0.9, 1e-6)
    planner.plan(max_updates=2)
    before = planner.state_dict()
    planner.promote(1, 1)
    after = planner.state_dict()
    assert before.keys() == after.keys()
    for key in before:
        np.testing.assert_array_equal(before[key], after[key])


def test_an_unknown_planner_name_is_refused() -> None:
    with pytest.raises(ValueError, match=r"planner must be one of \('vi', 'ps'\), got 'mbie'"):
        make_planner("mbie", _model(), 0.9, 1e-4)
    with pytest.raises(ValueError, match="planner must be one of"):
        ModelBasedAgent(4, 2, planner="mbie")


class _Counting(PrioritizedSweeping):
    """A stand-in for a new planner: PS that counts the promotions it is asked for."""

    def __init__(
        self, model: TabularModel, gamma: float, theta: float, q_init: float | npt.ArrayLike
    ) -> None:
        super().__init__(model, gamma, theta, q_init)
        self.promoted: list[tuple[int, int]] = []
        self.scales: list[float] = []

    def set_reward_scale(self, scale: float) -> None:
        self.scales.append(scale)

    def promote(self, s: int, a: int) -> None:
        self.promoted.append((s, a))
        super().promote(s, a)


def test_an_agent_uses_a_new_planner_through_the_interface_only(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(registry.PLANNERS, "counting", _Counting)
    agent = ModelBasedAgent(4, 2, planner="counting", tau=0.5, seed=1)
    reference = ModelBasedAgent(4, 2, planner="ps", tau=0.5, seed=1)
    assert isinstance(agent.planner, _Counting)
    for agent_ in (agent, reference):
        s = 0
        for _ in range(30):
            a = agent_.act(s)
            s2 = (s + a + 1) % 4
            agent_.observe(s, a, float(s2 == 3), s2, s2 == 3)
            agent_.plan(max_updates=5)
            s = 0 if s2 == 3 else s2
    assert len(agent.planner.promoted) == 60  # one per act, one per observe
    assert agent.planner.scales == [1.0]  # the reward range grew once, from 0 to [0, 1]
    np.testing.assert_array_equal(agent.q, reference.q)
    assert agent.get_config()["planner"] == "counting"
    assert "counting" in PLANNERS
