"""Steps per second of CupFinder (``qorl/CupFinder-v0``); never a test.

    python bench/env.py [--steps 100000] [--camera-steps 5000]

Measures, in one run and one process (one core):

* the raw env (``CupFinderEnv``) with geometry perception: ``step`` and ``fast_step``;
* the env made by ``gymnasium.make`` (TimeLimit, OrderEnforcing, PassiveEnvChecker);
* camera perception (render the 160x120 frame + the OpenCV colour pipeline), also with
  the robust detector and CupFinder's own calibrated target;
* the compiled table-policy rollout of ``evaluate_policy``;

and prints each against the made geometry env as the baseline ratio. Actions are
uniformly random (pre-drawn); resets on termination or after 500 steps are included.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import qorl  # noqa: F401  (registers the env)
from qorl.envs.cupfinder import CupFinderEnv, evaluate_policy
from qorl.envs.cupfinder.codec import HORIZON, N_ACTIONS, N_STATES


def _run(env: gym.Env, steps: int, step: Callable[[int], tuple]) -> float:  # type: ignore[type-arg]
    actions = np.random.default_rng(0).integers(N_ACTIONS, size=steps)
    env.reset(seed=0)
    n_ep = 0
    start = time.perf_counter()
    k = 0
    for a in actions:
        result = step(int(a))
        k += 1
        if result[2] or k >= HORIZON:
            env.reset()
            n_ep += 1
            k = 0
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--camera-steps", type=int, default=5_000)
    args = parser.parse_args()
    print(f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cpus")

    # warm-up: compile / load the numba caches
    warm = CupFinderEnv(perception="camera")
    warm.reset(seed=0)
    for a in range(N_ACTIONS):
        warm.step(a)

    made = gym.make("qorl/CupFinder-v0")
    base = _run(made, args.steps, made.step)
    raw = CupFinderEnv()
    raw_rate = _run(raw, args.steps, raw.step)
    fast = CupFinderEnv()
    fast_rate = _run(fast, args.steps, fast.fast_step)
    cam = gym.make("qorl/CupFinder-v0", perception="camera")
    cam_rate = _run(cam, args.camera_steps, cam.step)
    from qorl.envs.cupfinder.camera import vision_target

    robust = gym.make(
        "qorl/CupFinder-v0", perception="camera", vision_target=vision_target(cam.unwrapped.params)
    )
    robust_rate = _run(robust, args.camera_steps, robust.step)

    table = np.random.default_rng(1).integers(N_ACTIONS, size=N_STATES)
    start = time.perf_counter()
    result = evaluate_policy(table, range(200))
    table_rate = int(result.actions_to_target.sum()) / (time.perf_counter() - start)
    policy = [int(a) for a in table]
    start = time.perf_counter()
    result = evaluate_policy(lambda s: policy[s], range(200))
    call_rate = int(result.actions_to_target.sum()) / (time.perf_counter() - start)

    print(f"{'variant':<46} {'steps/s':>10} {'x made':>8}")
    rows = [
        ("gymnasium.make, geometry (baseline)", base),
        ("raw CupFinderEnv.step, geometry", raw_rate),
        ("raw CupFinderEnv.fast_step, geometry", fast_rate),
        ("gymnasium.make, camera (render + OpenCV)", cam_rate),
        ("camera, robust detector (vision_target)", robust_rate),
        ("evaluate_policy, callable policy", call_rate),
        (f"evaluate_policy, ({N_STATES},) table (compiled)", table_rate),
    ]
    for name, rate in rows:
        print(f"{name:<46} {rate:10.0f} {rate / base:8.2f}")
    task_statistics(2 * args.steps)


def task_statistics(steps: int) -> None:
    """Distinct observations of a uniformly random run, and how often a forward move from
    a "far" front reading still bumps (SPEC Sec. 4, lessons of the prototype)."""
    from qorl.envs.cupfinder import decode

    env = CupFinderEnv()
    obs, _ = env.reset(seed=0)
    visited = {obs}
    moves = {0: [0, 0], 4: [0, 0], 5: [0, 0]}
    k = 0
    for a in np.random.default_rng(0).integers(N_ACTIONS, size=steps):
        front = decode(obs)[0]
        obs, _, terminated, _, info = env.step(int(a))
        visited.add(obs)
        if int(a) in moves and front == 0:
            moves[int(a)][0] += 1
            moves[int(a)][1] += int(info["bump"])
        k += 1
        if terminated or k == HORIZON:
            obs, _ = env.reset()
            visited.add(obs)
            k = 0
    print(f"random run of {steps} steps: {len(visited)} of {N_STATES} observations visited")
    for a, (n, bumped) in moves.items():
        print(f"  action {a}: {bumped / n:.3f} of {n} moves from a 'far' front reading bumped")


if __name__ == "__main__":
    main()
