"""CupFinderParams: every [chosen] default of SPEC 4, every field overridable through
``gymnasium.make``, and a ValueError naming the field and the value for bad ones."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import qorl  # noqa: F401  (registers the env)
from qorl.envs.cupfinder import CupFinderParams

#: A valid value different from the default, for every field (grid_cols / grid_rows are
#: fixed at 5 x 4 by the 189-state encoding, so only the default is valid for them).
ALTERNATIVES: dict[str, object] = {
    "arena_size": 3.5,
    "robot_radius": 0.12,
    "target_radius": 0.06,
    "target_height": 0.12,
    "n_obstacles": 2,
    "obstacle_size": 0.25,
    "obstacle_height": 0.5,
    "min_start_distance": 0.5,
    "step_distance": 0.15,
    "turn_angle": 15.0,
    "distance_noise": 0.1,
    "heading_noise": 3.0,
    "safety_margin": 0.12,
    "sonar_near": 0.35,
    "sonar_bump": 0.14,
    "sonar_range": 1.2,
    "sonar_cone": 20.0,
    "sonar_noise": 0.01,
    "sonar_detects_target": True,
    "camera_fov": 70.0,
    "image_width": 200,
    "image_height": 150,
    "grid_cols": 5,
    "grid_rows": 4,
    "camera_height": 0.28,
    "camera_horizon_row": 3.0,
    "camera_noise": 1.0,
}

#: An invalid value for every field.
INVALID: dict[str, object] = {
    "arena_size": -3.0,
    "robot_radius": 0.0,
    "target_radius": float("nan"),
    "target_height": "0.1",
    "n_obstacles": 2.5,
    "obstacle_size": float("inf"),
    "obstacle_height": True,
    "min_start_distance": 50.0,
    "step_distance": -0.2,
    "turn_angle": 0.0,
    "distance_noise": -0.05,
    "heading_noise": float("nan"),
    "safety_margin": None,
    "sonar_near": 0.1,
    "sonar_bump": 0.5,
    "sonar_range": 0.0,
    "sonar_cone": 95.0,
    "sonar_noise": -1.0,
    "sonar_detects_target": "yes",
    "camera_fov": 190.0,
    "image_width": 3,
    "image_height": -120,
    "grid_cols": 6,
    "grid_rows": 3,
    "camera_height": 0.45,
    "camera_horizon_row": float("inf"),
    "camera_noise": "2",
}


def test_the_tables_cover_every_field() -> None:
    names = {f.name for f in dataclasses.fields(CupFinderParams)}
    assert set(ALTERNATIVES) == names and set(INVALID) == names


def test_chosen_defaults_of_the_spec() -> None:
    p = CupFinderParams()
    assert (p.arena_size, p.robot_radius, p.target_radius) == (3.0, 0.10, 0.05)
    assert (p.n_obstacles, p.obstacle_size) == (3, 0.30)
    assert (p.distance_noise, p.heading_noise, p.sonar_cone) == (0.05, 2.0, 30.0)
    assert (p.step_distance, p.turn_angle, p.safety_margin, p.sonar_near) == (
        0.20,
        20.0,
        0.15,
        0.30,
    )
    assert (p.camera_fov, p.grid_cols, p.grid_rows, p.sonar_range) == (60.0, 5, 4, 1.0)
    # "episodes truncated at 500 actions": the registration's TimeLimit (Gymnasium style),
    # overridable with gymnasium.make(..., max_episode_steps=n) (test_cupfinder_env.py)
    assert gym.spec("qorl/CupFinder-v0").max_episode_steps == 500
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.arena_size = 4.0  # type: ignore[misc]


@pytest.mark.parametrize("name", sorted(ALTERNATIVES))
def test_every_field_is_overridable_through_make(name: str) -> None:
    value = ALTERNATIVES[name]
    env = gym.make("qorl/CupFinder-v0", **{name: value})
    params = env.unwrapped.params  # type: ignore[attr-defined]
    assert getattr(params, name) == value
    others = {f.name for f in dataclasses.fields(CupFinderParams)} - {name}
    assert all(getattr(params, other) == getattr(CupFinderParams(), other) for other in others)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, reward, *_ = env.step(0)
    assert env.observation_space.contains(obs) and reward in (-1.0, 0.0, 1.0)


@pytest.mark.parametrize("name", sorted(INVALID))
def test_every_field_rejects_a_bad_value_naming_it(name: str) -> None:
    with pytest.raises(ValueError, match=name):
        gym.make("qorl/CupFinder-v0", **{name: INVALID[name]})
    with pytest.raises(ValueError, match=name):
        CupFinderParams(**{name: INVALID[name]})  # type: ignore[arg-type]


def test_bad_values_are_shown_in_the_message() -> None:
    with pytest.raises(ValueError, match=r"sonar_cone must be a positive finite number, got -1\.0"):
        CupFinderParams(sonar_cone=-1.0)
    with pytest.raises(
        ValueError, match=r"robot_radius must be a positive finite number, got True"
    ):
        CupFinderParams(robot_radius=True)
    with pytest.raises(ValueError, match=r"camera_horizon_row must be a finite number, got 'x'"):
        CupFinderParams(camera_horizon_row="x")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"unknown CupFinder parameter\(s\) \['sonar_cones'\]"):
        gym.make("qorl/CupFinder-v0", sonar_cones=15.0)


def test_numpy_numbers_are_accepted_and_normalised() -> None:
    p = CupFinderParams(
        arena_size=np.float32(3.5), image_width=np.int64(200), sonar_detects_target=np.bool_(True)
    )
    assert p.arena_size == 3.5 and type(p.arena_size) is float
    assert p.image_width == 200 and type(p.image_width) is int
    assert p.sonar_detects_target is True
    assert p == CupFinderParams(arena_size=3.5, image_width=200, sonar_detects_target=True)
