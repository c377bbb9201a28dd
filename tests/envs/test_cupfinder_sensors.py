"""Sensors on hand-built layouts, with every noise source off (expected values by hand)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qorl.envs.cupfinder.codec import NOT_SEEN, SONAR_BUMP, SONAR_FAR, SONAR_NEAR
from qorl.envs.cupfinder.dynamics import param_vector
from qorl.envs.cupfinder.geometry import wedge_distance
from qorl.envs.cupfinder.sensors import cup_pixels, project_target

from ._scenes import EXACT, FAR_AWAY, layout, percept

F = 80.0 / math.tan(math.radians(30.0))  # focal length of a 160-px, 60-deg camera: 138.564


@pytest.mark.parametrize(
    ("clearance", "expected"),
    [
        (0.10, SONAR_BUMP),
        (0.15, SONAR_BUMP),
        (0.16, SONAR_BUMP),
        (0.17, SONAR_NEAR),
        (0.20, SONAR_NEAR),
        (0.295, SONAR_NEAR),
        (0.31, SONAR_FAR),
        (0.50, SONAR_FAR),
    ],
)
def test_front_sonar_against_a_wall(clearance: float, expected: int) -> None:
    # robot facing the left wall (heading pi): surface distance = x - robot radius
    x = 0.10 + clearance
    front, back, _ = percept(layout([], tuple(FAR_AWAY), (x, 1.5, math.pi)))
    assert front == expected
    assert back == SONAR_FAR  # the right wall is 3 - x - 0.1 > 1 m away: beyond range


def test_back_sonar_against_a_wall() -> None:
    front, back, _ = percept(
        layout([], tuple(FAR_AWAY), (0.30, 1.5, 0.0))
    )  # back 0.2 m from the wall
    assert (front, back) == (SONAR_FAR, SONAR_NEAR)
    front, back, _ = percept(layout([], tuple(FAR_AWAY), (0.20, 1.5, 0.0)))  # back 0.1 m
    assert (front, back) == (SONAR_FAR, SONAR_BUMP)


def test_sonar_cone_half_angle() -> None:
    # a box whose nearest corner is at bearing 40 deg, 0.3 m from the centre (0.2 m from the
    # surface), extending away from the cone: invisible to a +-30 deg cone, seen by +-45 deg
    cx, cy = 1.5 + 0.3 * math.cos(math.radians(40)), 1.5 + 0.3 * math.sin(math.radians(40))
    scene = layout([(cx - 0.3, cy, cx, cy + 0.3)], tuple(FAR_AWAY), (1.5, 1.5, 0.0))
    assert percept(scene)[0] == SONAR_FAR
    assert percept(scene, EXACT.replace(sonar_cone=45.0))[0] == SONAR_NEAR
    # the nearest box point inside +-45 deg lies on its bottom edge (y = 1.5 + 0.3 sin 40)
    # at bearing 45 deg: 0.3 sin 40 / sin 45 = 0.2727; inside +-30 deg only the right wall
    d45 = wedge_distance(
        1.5, 1.5, 0.0, math.radians(45), 3.0, scene.obstacles, 2.9, 2.9, 0.05, False
    )
    d30 = wedge_distance(
        1.5, 1.5, 0.0, math.radians(30), 3.0, scene.obstacles, 2.9, 2.9, 0.05, False
    )
    assert d45 == pytest.approx(0.3 * math.sin(math.radians(40)) / math.sin(math.radians(45)))
    assert d30 == pytest.approx(1.5)


def test_sonar_ignores_the_cup_by_default() -> None:
    scene = layout([], (1.3, 1.5), (1.0, 1.5, 0.0))  # cup surface 0.15 m from the robot surface
    assert percept(scene)[0] == SONAR_FAR
    assert percept(scene, EXACT.replace(sonar_detects_target=True))[0] == SONAR_BUMP


def test_cup_straight_ahead_at_half_a_metre() -> None:
    # side of the cup: Z = |d| = 0.5, front surface Z_front = 0.45:
    # u = 80, v_side = 5 + f (0.30 - 0.05) / 0.45 = 81.98, rows 66.6 .. 97.4;
    # top face from its far rim (depth 0.55): 5 + f (0.30 - 0.10) / 0.55 = 55.4
    u, v, z, dist = project_target(1.0, 1.5, 0.0, 1.5, 1.5, 0.05, 0.10, 0.30, F, 5.0, 160.0)
    assert (u, z, dist) == pytest.approx((80.0, 0.5, 0.5))
    assert v == pytest.approx(5.0 + F * 0.25 / 0.45)
    count, cu, cv = cup_pixels(
        1.0, 1.5, 0.0, np.zeros((0, 4)), 1.5, 1.5, 0.05, 0.10, 0.30, F, 5.0, 160.0, 120.0
    )
    assert cu == pytest.approx(80.0)  # symmetric silhouette
    assert 55.4 < cv < 81.98  # the top face pulls the centroid above the side's centre
    assert 28 * 31 < count < 28 * 43  # ~27.7 px wide, 31 (side) .. 42 (with top) px high
    _, _, cell = percept(layout([], (1.5, 1.5), (1.0, 1.5, 0.0)))
    assert cell % 5 == 2  # centre column
    assert cell == 5 * int(cv * 4 / 120) + 2 == 12


def test_rows_follow_the_distance() -> None:
    # straight ahead, the centroid leaves the bottom row at 0.43 m, row 2 at 0.65 m and
    # row 1 at 1.40 m (params.camera_horizon_row docstring)
    for distance, row in (
        (0.32, 3),
        (0.40, 3),
        (0.46, 2),
        (0.60, 2),
        (0.70, 1),
        (1.30, 1),
        (1.50, 0),
        (1.90, 0),
    ):
        assert percept(layout([], (0.9 + distance, 1.5), (0.9, 1.5, 0.0)))[2] == 5 * row + 2


def test_column_follows_the_bearing() -> None:
    # bearing +25 deg (left): u = 80 - f tan 25 = 15.4 -> column 0; -25 deg -> column 4
    for bearing, col in ((25.0, 0), (-25.0, 4), (10.0, 1), (-10.0, 3)):
        b = math.radians(bearing)
        cell = percept(layout([], (1.0 + math.cos(b), 1.5 + math.sin(b)), (1.0, 1.5, 0.0)))[2]
        assert cell != NOT_SEEN and cell % 5 == col


def test_cup_outside_the_field_of_view_is_not_seen() -> None:
    b = math.radians(40.0)  # the camera sees +-30 deg; the cup's silhouette is ~3 deg wide at 1 m
    assert (
        percept(layout([], (1.0 + math.cos(b), 1.5 + math.sin(b)), (1.0, 1.5, 0.0)))[2] == NOT_SEEN
    )
    assert percept(layout([], (0.5, 1.5), (1.0, 1.5, 0.0)))[2] == NOT_SEEN  # behind the robot


def test_cup_behind_an_obstacle_is_not_seen() -> None:
    box = (1.4, 1.35, 1.7, 1.65)
    assert percept(layout([box], (2.6, 1.5), (1.0, 1.5, 0.0)))[2] == NOT_SEEN
    assert percept(layout([], (2.6, 1.5), (1.0, 1.5, 0.0)))[2] == 2
    # the same box beside the line of sight hides nothing
    assert percept(layout([(1.4, 1.7, 1.7, 2.0)], (2.6, 1.5), (1.0, 1.5, 0.0)))[2] == 2
    # a box hiding the left half of the cup: still seen, the centroid of the right half
    half = (1.4, 1.5, 1.7, 1.8)
    count, cu, _ = cup_pixels(
        1.0, 1.5, 0.0, np.array([half]), 2.6, 1.5, 0.05, 0.1, 0.3, F, 5.0, 160.0, 120.0
    )
    full, fu, _ = cup_pixels(
        1.0, 1.5, 0.0, np.zeros((0, 4)), 2.6, 1.5, 0.05, 0.1, 0.3, F, 5.0, 160.0, 120.0
    )
    assert 0.3 * full < count < 0.7 * full and cu > fu


def test_camera_noise_grows_with_distance() -> None:
    # with noise on, a far cup's cell varies more across noise draws than a near cup's
    from qorl.envs.cupfinder.sensors import camera_cell

    p = param_vector(EXACT.replace(camera_noise=2.0))
    rng = np.random.default_rng(0)
    draws = rng.standard_normal((400, 2))

    def spread(distance: float) -> int:
        cells = {
            camera_cell(
                1.0,
                1.5,
                0.0,
                np.zeros((0, 4)),
                1.0 + distance,
                1.52,
                0.05,
                0.1,
                0.30,
                p[15],
                p[16],
                160.0,
                120.0,
                2.0,
                n[0],
                n[1],
            )
            for n in draws
        }
        return len(cells)

    assert spread(0.6) < spread(1.9)
