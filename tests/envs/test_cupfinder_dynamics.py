"""Motion, bumps, rewards and termination on hand-built layouts (no actuation noise)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qorl.envs.cupfinder.codec import SONAR_BUMP, SONAR_FAR, SONAR_NEAR
from qorl.envs.cupfinder.dynamics import CupFinderState, transition
from qorl.envs.cupfinder.layout import sample_layout, target_reachable

from ._scenes import EXACT, FAR_AWAY, exact_env, layout


def run(scene, action: int):  # type: ignore[no-untyped-def]
    env = exact_env()
    env.reset(seed=0, options={"layout": scene})
    return env.step(action)


def test_forward_stops_at_the_safety_margin() -> None:
    # facing the left wall, surface 0.25 m away: a 0.20 m move stops after 0.10 m
    obs, reward, terminated, truncated, info = run(
        layout([], tuple(FAR_AWAY), (0.35, 1.5, math.pi)), 0
    )
    assert (reward, terminated, truncated, info["bump"]) == (-1.0, False, False, True)
    assert info["pose"][0] == pytest.approx(0.25, abs=1e-6)
    assert info["front"] == SONAR_BUMP  # the reading at the margin counts as bump


def test_free_forward_move() -> None:
    obs, reward, terminated, _, info = run(layout([], tuple(FAR_AWAY), (0.50, 1.5, math.pi)), 0)
    assert (reward, terminated, info["bump"]) == (0.0, False, False)
    assert info["pose"][0] == pytest.approx(0.30)
    assert info["front"] == SONAR_NEAR  # 0.2 m left


def test_backward_stops_at_the_margin_behind() -> None:
    obs, reward, terminated, _, info = run(layout([], tuple(FAR_AWAY), (0.35, 1.5, 0.0)), 1)
    assert (reward, terminated) == (-1.0, False)
    assert info["pose"][0] == pytest.approx(0.25, abs=1e-6)
    assert info["back"] == SONAR_BUMP


def test_turns_and_turn_forward() -> None:
    scene = layout([], tuple(FAR_AWAY), (1.0, 1.0, 0.0))
    for action, heading in ((2, 20.0), (3, -20.0)):
        _, reward, _, _, info = run(scene, action)
        assert reward == 0.0
        assert info["pose"] == pytest.approx((1.0, 1.0, math.radians(heading)))
    _, reward, _, _, info = run(scene, 4)
    a = math.radians(20.0)
    assert info["pose"] == pytest.approx((1.0 + 0.2 * math.cos(a), 1.0 + 0.2 * math.sin(a), a))
    _, _, _, _, info = run(scene, 5)
    assert info["pose"] == pytest.approx((1.0 + 0.2 * math.cos(a), 1.0 - 0.2 * math.sin(a), -a))


def test_turning_against_a_wall_never_bumps() -> None:
    scene = layout([], tuple(FAR_AWAY), (0.26, 0.26, math.radians(-135)))  # in a corner
    for action in (2, 3):
        _, reward, terminated, _, info = run(scene, action)
        assert (reward, terminated, info["bump"]) == (0.0, False, False)


def test_bumping_the_cup_ends_the_episode_with_plus_one() -> None:
    # cup surface 0.25 m ahead: the move stops at the 0.15 m margin -> target bumped
    obs, reward, terminated, truncated, info = run(layout([], (1.40, 1.5), (1.0, 1.5, 0.0)), 0)
    assert (reward, terminated, truncated) == (1.0, True, False)
    assert info["pose"][0] == pytest.approx(1.10, abs=1e-6)
    assert info["cell"] % 5 == 2  # still seen, centre column


def test_reversing_into_the_cup_is_an_ordinary_bump() -> None:
    obs, reward, terminated, _, info = run(layout([], (0.60, 1.5), (1.0, 1.5, 0.0)), 1)
    assert (reward, terminated, info["bump"]) == (-1.0, False, True)
    assert info["pose"][0] == pytest.approx(0.90, abs=1e-6)
    # the back sonar sees the cup, so the bump is visible in the observation
    assert info["back"] == SONAR_BUMP and info["front"] == SONAR_FAR


def test_front_sonar_ignores_the_cup_by_default_back_sonar_does_not() -> None:
    ahead = run(layout([], (1.40, 1.5), (1.0, 1.5, 0.0)), 2)[
        4
    ]  # turn only; cup surface 0.25 m ahead
    assert ahead["front"] == SONAR_FAR
    behind = run(layout([], (0.60, 1.5), (1.0, 1.5, 0.0)), 2)[4]  # cup surface 0.25 m behind
    assert behind["back"] == SONAR_NEAR


def test_obstacle_ahead_gives_minus_one_not_terminal() -> None:
    obs, reward, terminated, _, info = run(
        layout([(1.4, 1.35, 1.7, 1.65)], tuple(FAR_AWAY), (1.0, 1.5, 0.0)), 0
    )
    # box face 0.4 m from the centre = 0.3 m from the surface: stop after 0.15 m
    assert (reward, terminated) == (-1.0, False)
    assert info["pose"][0] == pytest.approx(1.15, abs=1e-6)


def test_side_contact_outside_the_cone_stops_the_body() -> None:
    # a box corner at (1.08, 1.58), 45 deg to the left, never inside the +-30 deg cone:
    # the body (radius 0.1) touches it after (1 + t - 1.08)^2 + 0.08^2 = 0.1^2 -> t = 0.02
    scene = layout([(0.78, 1.58, 1.08, 1.88)], tuple(FAR_AWAY), (1.0, 1.5, 0.0))
    obs, reward, terminated, _, info = run(scene, 0)
    assert (reward, terminated, info["bump"]) == (-1.0, False, True)
    assert info["pose"][0] == pytest.approx(1.02, abs=1e-6)
    assert info["front"] == SONAR_FAR  # the sonar saw nothing: a "far" reading that bumped


def test_driving_along_a_wall_inside_the_margin_is_free() -> None:
    # bottom wall 0.12 m from the surface, but inside the cone it is 0.22 / sin 30 - 0.1 =
    # 0.34 m away: the sonar does not stop the motion, the body does not touch
    obs, reward, _, _, info = run(layout([], tuple(FAR_AWAY), (1.0, 0.22, 0.0)), 0)
    assert reward == 0.0
    assert info["pose"][:2] == pytest.approx((1.2, 0.22))


def test_transition_is_pure() -> None:
    scene = layout([], tuple(FAR_AWAY), (0.50, 1.5, math.pi))
    state = CupFinderState(pose=scene.start.copy(), obstacles=scene.obstacles, target=scene.target)
    nxt, (front, back, cell), reward, terminated = transition(
        state, 0, np.random.default_rng(0), EXACT
    )
    assert state.pose.tolist() == [0.5, 1.5, math.pi]  # unchanged
    assert nxt.pose[0] == pytest.approx(0.30)
    assert (front, reward, terminated) == (SONAR_NEAR, 0.0, False)
    with pytest.raises(ValueError, match="action"):
        transition(state, 6, np.random.default_rng(0), EXACT)


def test_actuation_noise_scales() -> None:
    # 400 free forward moves: distance std ~ 5 % of 0.2 m, heading std ~ 2 deg
    env = exact_env(distance_noise=0.05, heading_noise=2.0)
    scene = layout([], tuple(FAR_AWAY), (0.5, 1.5, 0.0))
    dists, turns = [], []
    env.reset(seed=1, options={"layout": scene})
    for _ in range(400):
        env.reset(options={"layout": scene})
        _, _, _, _, info = env.step(0)
        x, y, h = info["pose"]
        dists.append(math.hypot(x - 0.5, y - 1.5))
        turns.append(h)
    assert np.mean(dists) == pytest.approx(0.2, abs=0.003)
    assert np.std(dists) == pytest.approx(0.01, rel=0.2)
    assert np.degrees(np.std(turns)) == pytest.approx(2.0, rel=0.2)


def test_enclosed_cup_is_unreachable() -> None:
    # cup in the corner pocket walled off by three boxes: every gap is < 2 (r + margin) = 0.5 m
    boxes = np.array([(0.0, 0.35, 0.3, 0.65), (0.35, 0.0, 0.65, 0.3), (0.3, 0.3, 0.6, 0.6)])
    assert not target_reachable(1.5, 1.5, 3.0, boxes, 0.12, 0.12, 0.05, 0.25, 0.02)
    assert target_reachable(1.5, 1.5, 3.0, boxes[:0], 0.12, 0.12, 0.05, 0.25, 0.02)
    # the pocket is closed even by any one of the boxes (gaps to the walls < 0.5 m) ...
    assert not target_reachable(1.5, 1.5, 3.0, boxes[2:], 0.12, 0.12, 0.05, 0.25, 0.02)
    # ... but a box elsewhere does not matter
    assert target_reachable(1.5, 1.5, 3.0, boxes[2:] + 1.5, 0.12, 0.12, 0.05, 0.25, 0.02)


def test_sampled_layouts_keep_their_promises() -> None:
    rng = np.random.default_rng(7)
    for _ in range(30):
        lay = sample_layout(rng, EXACT)
        boxes = lay.obstacles
        assert boxes.shape == (3, 4)
        assert np.allclose(boxes[:, 2] - boxes[:, 0], 0.3) and np.allclose(
            boxes[:, 3] - boxes[:, 1], 0.3
        )
        assert boxes.min() >= 0.0 and boxes.max() <= 3.0
        for i in range(3):
            for j in range(i + 1, 3):
                a, b = boxes[i], boxes[j]
                assert a[0] >= b[2] or a[2] <= b[0] or a[1] >= b[3] or a[3] <= b[1]
        x, y, _ = lay.start
        assert 0.25 <= x <= 2.75 and 0.25 <= y <= 2.75
        assert math.hypot(x - lay.target[0], y - lay.target[1]) >= 0.6
        assert target_reachable(x, y, 3.0, boxes, lay.target[0], lay.target[1], 0.05, 0.25, 0.02)
