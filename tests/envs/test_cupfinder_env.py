"""The Gymnasium env: conformance, determinism, arguments, reachability of all 189 states."""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, env_render_passive_checker

import qorl  # noqa: F401  (registers the env)
from qorl.envs.cupfinder import CupFinderEnv, CupFinderParams, Layout, decode, encode
from qorl.envs.cupfinder.codec import NOT_SEEN, SONAR_BUMP, SONAR_FAR, SONAR_NEAR

from ._scenes import EXACT, cup_position_for_cell, layout, percept

HAVE_PYGAME = importlib.util.find_spec("pygame") is not None


@pytest.mark.parametrize("perception", ["geometry", "camera"])
def test_check_env(perception: str) -> None:
    env = gym.make("qorl/CupFinder-v0", perception=perception)
    # check_env re-makes the env in every render mode: "human" needs pygame
    check_env(env.unwrapped, skip_render_check=not HAVE_PYGAME)
    env_render_passive_checker(gym.make("qorl/CupFinder-v0", render_mode="rgb_array").unwrapped)


def test_spaces_and_info() -> None:
    env = gym.make("qorl/CupFinder-v0")
    assert env.observation_space == gym.spaces.Discrete(189)
    assert env.action_space == gym.spaces.Discrete(6)
    obs, info = env.reset(seed=3)
    assert set(info) >= {"front", "back", "cell", "pose", "bump"}
    assert decode(obs) == (info["front"], info["back"], info["cell"])
    assert len(info["pose"]) == 3
    obs, reward, terminated, truncated, info = env.step(0)
    assert env.observation_space.contains(obs)
    assert decode(obs) == (info["front"], info["back"], info["cell"])
    assert reward in (-1.0, 0.0, 1.0)


def _trajectory(seed: int, n: int = 300) -> list[tuple]:
    env = gym.make("qorl/CupFinder-v0")
    actions = np.random.default_rng(99).integers(6, size=n)
    obs, info = env.reset(seed=seed)
    out: list[tuple] = [(obs, info["pose"])]
    for a in actions:
        obs, r, term, trunc, info = env.step(int(a))
        out.append((obs, r, term, trunc, info["pose"]))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs, info["pose"]))
    return out


def test_same_seed_same_trajectory() -> None:
    assert _trajectory(11) == _trajectory(11)
    assert _trajectory(11) != _trajectory(12)


def test_reset_seed_fixes_the_layout() -> None:
    env = CupFinderEnv()
    env.reset(seed=5)
    first = env.layout
    for a in range(6):
        env.step(a)
    env.reset()
    other = env.layout
    env.reset(seed=5)
    again = env.layout
    assert first is not None and other is not None and again is not None
    assert np.array_equal(first.obstacles, again.obstacles)
    assert np.array_equal(first.start, again.start) and np.array_equal(first.target, again.target)
    assert not np.array_equal(first.start, other.start)


def test_parameter_overrides_through_make() -> None:
    env = gym.make("qorl/CupFinder-v0", sonar_cone=15.0, n_obstacles=5)
    params = env.unwrapped.params  # type: ignore[attr-defined]
    assert params.sonar_cone == 15.0 and params.n_obstacles == 5
    env.reset(seed=0)
    assert env.unwrapped.layout.obstacles.shape == (5, 4)  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="unknown CupFinder parameter"):
        gym.make("qorl/CupFinder-v0", sonar_cones=15.0)
    with pytest.raises(ValueError, match="perception"):
        gym.make("qorl/CupFinder-v0", perception="lidar")
    with pytest.raises(ValueError, match="sonar_cone"):
        CupFinderParams(sonar_cone=-1.0)
    for bad in (6, -1, 1.5, "a", None, True):
        with pytest.raises(ValueError, match=r"action must be an int in \[0, 6\), got "):
            env.step(bad)


def test_truncation_by_time_limit() -> None:
    env = gym.make("qorl/CupFinder-v0", max_episode_steps=5)
    env.reset(seed=0)
    flags = [env.step(2)[2:4] for _ in range(5)]  # turning never ends an episode
    assert flags == [(False, False)] * 4 + [(False, True)]
    assert gym.spec("qorl/CupFinder-v0").max_episode_steps == 500


def test_rgb_array_render() -> None:
    env = gym.make("qorl/CupFinder-v0", render_mode="rgb_array")
    env.reset(seed=3)
    image = env.render()
    assert (
        isinstance(image, np.ndarray) and image.shape == (480, 800, 3) and image.dtype == np.uint8
    )
    # the cup is drawn in its colour at its position on the top-down view
    lay = env.unwrapped.layout  # type: ignore[attr-defined]
    px, py = int(round(lay.target[0] * 160)), int(round((3.0 - lay.target[1]) * 160))
    assert tuple(image[py, px]) == (240, 205, 25)


def _scene_for(front: int, back: int, cell: int):  # type: ignore[no-untyped-def]
    """A legal pose (robot at (0.8, 1.5) facing +x) whose noise-free observation is given."""
    x, y = 0.8, 1.5
    boxes = []
    side = 1.0 if cell == NOT_SEEN or cell % 5 >= 2 else -1.0  # box on the side away from the cup
    if front != SONAR_FAR:
        clearance = 0.22 if front == SONAR_NEAR else 0.12
        b = math.radians(27.0)
        cx, cy = x + (0.1 + clearance) * math.cos(b), y + side * (0.1 + clearance) * math.sin(b)
        boxes.append((cx, min(cy, cy + side * 0.3), cx + 0.3, max(cy, cy + side * 0.3)))
    if back != SONAR_FAR:
        clearance = 0.22 if back == SONAR_NEAR else 0.12
        x1 = x - 0.1 - clearance
        boxes.append((x1 - 0.3, y - 0.15, x1, y + 0.15))
    if cell == NOT_SEEN:
        target = (x, y - 0.6)  # beside the robot, outside the field of view
    else:
        target = cup_position_for_cell(cell, x, y)
    return layout(boxes, target, (x, y, 0.0))


def test_all_189_observations_are_reachable_in_principle() -> None:
    """Each observation is produced by a legal scene built by hand.

    Front: nothing within 0.30 m in the cone / a box corner 0.22 m or 0.12 m away at 27 deg
    on the side away from the cup (a robot gets that close by turning towards an object it
    passed beside: only the cone stops motion). Back: a box 0.22 m or 0.12 m behind. Cell:
    the cup placed where its image centre is the centre of that cell, or outside the view.
    The robot body touches nothing and the cup is outside the bump margin in every scene.
    """
    produced = set()
    for front in range(3):
        for back in range(3):
            for cell in range(21):
                scene = _scene_for(front, back, cell)
                x, y, _ = scene.start
                tx, ty = scene.target
                assert math.hypot(tx - x, ty - y) > 0.1 + 0.15 + 0.05  # not bumped yet
                assert percept(scene) == (front, back, cell)
                produced.add(encode(*percept(scene)))
    assert produced == set(range(189))


def test_a_long_random_run_visits_most_observations(
    record_property: Callable[[str, object], None],
) -> None:
    env = CupFinderEnv()
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    visited = {obs}
    k = 0
    forward_from_far = forward_from_far_bumped = 0
    for a in rng.integers(6, size=100_000):
        front = decode(obs)[0]
        obs, _, terminated, _, info = env.step(int(a))
        visited.add(obs)
        if a == 0 and front == SONAR_FAR:
            forward_from_far += 1
            forward_from_far_bumped += info["bump"]
        k += 1
        if terminated or k == 500:
            obs, _ = env.reset()
            visited.add(obs)
            k = 0
    # measured: 174 distinct observations in these 100k steps (184 in 200k: bench/env.py)
    record_property("visited_observations", len(visited))  # reported in the JUnit XML
    assert len(visited) >= 165, f"a random run of 100,000 steps visited only {len(visited)} of 189"
    # a "far" front reading rarely precedes a bump (prototype: 9 % with a +-30 deg cone)
    assert forward_from_far_bumped / forward_from_far < 0.12


def test_exact_params_are_deterministic_per_scene() -> None:
    scene = _scene_for(SONAR_BUMP, SONAR_NEAR, 12)
    env = CupFinderEnv(params=EXACT)
    obs, info = env.reset(seed=0, options={"layout": scene})
    assert (info["front"], info["back"], info["cell"]) == (SONAR_BUMP, SONAR_NEAR, 12)
    assert obs == encode(SONAR_BUMP, SONAR_NEAR, 12)


@pytest.mark.skipif(not HAVE_PYGAME, reason="pygame not installed")
def test_human_render_in_a_dummy_window(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("qorl/CupFinder-v0", render_mode="human")
    env.reset(seed=0)
    for action in (0, 2, 4):
        env.step(action)
    window = env.unwrapped._renderer  # type: ignore[attr-defined]
    assert window is not None
    assert window._screen.get_size() == (800, 480)
    env.close()
    assert env.unwrapped._renderer is None  # type: ignore[attr-defined]


def test_a_malformed_hand_built_layout_is_rejected() -> None:
    env = CupFinderEnv()
    good = layout([(1.4, 1.7, 1.7, 2.0)], (2.0, 1.4), (1.0, 1.5, 0.0))
    env.reset(seed=0, options={"layout": good})
    bad = [
        (
            Layout(good.obstacles, np.array([2.0]), good.start),
            r"target must be a finite array of shape \(2,\)",
        ),
        (
            Layout(good.obstacles, good.target, np.array([1.0, np.nan, 0.0])),
            "start must be a finite array",
        ),
        (
            Layout(np.zeros((1, 3)), good.target, good.start),
            r"obstacles must be a finite array of shape \(n, 4\)",
        ),
        (Layout(np.array([[1.7, 1.7, 1.4, 2.0]]), good.target, good.start), "xmin < xmax"),
    ]
    for scene, message in bad:
        with pytest.raises(ValueError, match=message):
            env.reset(seed=0, options={"layout": scene})
    with pytest.raises(ValueError, match="must be a Layout, got dict"):
        env.reset(options={"layout": {"target": (1, 1)}})
