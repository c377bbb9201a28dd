"""Scripted and random controllers, and evaluate_policy."""

from __future__ import annotations

import numpy as np
import pytest

from qorl.envs.cupfinder import (
    EvaluationResult,
    RandomController,
    ScriptedController,
    encode,
    evaluate_policy,
)
from qorl.envs.cupfinder.codec import (
    BACKWARD,
    FORWARD,
    LEFT_FORWARD,
    NOT_SEEN,
    RIGHT_FORWARD,
    SONAR_BUMP,
    SONAR_FAR,
    SONAR_NEAR,
    TURN_LEFT,
    TURN_RIGHT,
)


def test_scripted_rules_by_hand() -> None:
    c = ScriptedController()
    assert c.act(encode(SONAR_FAR, SONAR_FAR, 12)) == FORWARD  # centred
    assert c.act(encode(SONAR_FAR, SONAR_FAR, 11)) == LEFT_FORWARD  # slightly left
    assert c.act(encode(SONAR_FAR, SONAR_FAR, 13)) == RIGHT_FORWARD  # slightly right
    assert c.act(encode(SONAR_FAR, SONAR_FAR, 5)) == TURN_LEFT  # far left
    assert c.act(encode(SONAR_FAR, SONAR_FAR, 19)) == TURN_RIGHT  # far right
    assert c.act(encode(SONAR_NEAR, SONAR_FAR, NOT_SEEN)) == TURN_LEFT  # avoid, search
    # back off after a bump: reverse, then turn twice
    c.reset()
    assert c.act(encode(SONAR_BUMP, SONAR_FAR, NOT_SEEN)) == BACKWARD
    assert c.act(encode(SONAR_FAR, SONAR_FAR, NOT_SEEN)) == TURN_LEFT
    assert c.act(encode(SONAR_FAR, SONAR_FAR, NOT_SEEN)) == TURN_LEFT
    # with an obstacle behind too, only turn
    c.reset()
    assert c.act(encode(SONAR_BUMP, SONAR_BUMP, NOT_SEEN)) == TURN_LEFT


def test_scripted_searches_a_full_circle_then_moves_on() -> None:
    c = ScriptedController()
    nothing = encode(SONAR_FAR, SONAR_FAR, NOT_SEEN)
    actions = [c.act(nothing) for _ in range(18 + 7 + 6)]
    # 18 search turns (a full circle), 7 more to face a new direction, a 6-step leg
    assert actions == [TURN_LEFT] * 25 + [FORWARD] * 6
    # the leg stops as soon as the front sonar sees something
    c.reset()
    for _ in range(25):
        c.act(nothing)
    assert c.act(nothing) == FORWARD
    assert c.act(encode(SONAR_NEAR, SONAR_FAR, NOT_SEEN)) == TURN_LEFT


def test_random_controller_is_seeded() -> None:
    a = [RandomController(3).act(0) for _ in range(1)]
    r1, r2 = RandomController(3), RandomController(3)
    s1 = [r1.act(0) for _ in range(50)]
    s2 = [r2.act(0) for _ in range(50)]
    assert s1 == s2 and set(s1) == set(range(6)) and a[0] == s1[0]


def test_evaluation_result_properties() -> None:
    res = EvaluationResult(
        actions_to_target=np.array([10, 20, 500, 30]), success=np.array([True, True, False, True])
    )
    assert res.mean_actions == 140.0
    assert res.median_actions == 25.0
    assert res.success_rate == 0.75


def test_turning_forever_never_succeeds() -> None:
    res = evaluate_policy(lambda obs: TURN_LEFT, range(3), max_steps=40)
    assert res.actions_to_target.tolist() == [40, 40, 40]
    assert not res.success.any()


def test_table_policy_equals_callable_policy() -> None:
    table = np.random.default_rng(4).integers(6, size=189)
    compiled = evaluate_policy(table, range(20))
    python = evaluate_policy(lambda obs: int(table[obs]), range(20))
    assert compiled.actions_to_target.tolist() == python.actions_to_target.tolist()
    assert compiled.success.tolist() == python.success.tolist()
    assert compiled.success.any()  # some episodes do reach the cup


def test_same_seeds_same_result() -> None:
    a = evaluate_policy(ScriptedController(), range(10))
    b = evaluate_policy(ScriptedController(), range(10))
    assert a.actions_to_target.tolist() == b.actions_to_target.tolist()


def test_scripted_beats_random() -> None:
    scripted = evaluate_policy(ScriptedController(), range(40))
    random = evaluate_policy(RandomController(0), range(40))
    # measured on seeds 0..99: scripted mean 88.6 / median 17 / 92 %, random 424 / 500 / 28 %
    assert scripted.success_rate >= 0.85
    assert scripted.median_actions < 40
    assert scripted.mean_actions < random.mean_actions / 2


def test_evaluate_policy_validates() -> None:
    with pytest.raises(ValueError, match="seeds"):
        evaluate_policy(ScriptedController(), [])
    with pytest.raises(ValueError, match="max_steps"):
        evaluate_policy(ScriptedController(), [0], max_steps=0)
    with pytest.raises(ValueError, match="table"):
        evaluate_policy(np.zeros(10, dtype=np.int64), [0])
    with pytest.raises(ValueError, match="policy"):
        evaluate_policy(42, [0])  # type: ignore[arg-type]
