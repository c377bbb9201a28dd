"""CupFinder dynamics: one action of the robot, as a pure function of (state, action, noise).

Action ``a`` turns the robot by ``turn_sign[a] * turn_angle`` and then moves it
``move_sign[a] * step_distance`` along the new heading (paper, Sec. IV-A):

    a:          0 fwd   1 back   2 left   3 right   4 left+fwd   5 right+fwd
    turn_sign:    0       0       +1       -1          +1           -1
    move_sign:   +1      -1        0        0          +1           +1

Actuation noise: every action adds N(0, heading_noise^2) to the heading, and a move
covers ``step_distance * (1 + distance_noise * N(0, 1))``. As on the paper's robot,
the ultrasound sensor facing the motion stops it: a move ends where an object inside
that sensor's cone comes within ``safety_margin`` of the robot's surface (paper,
Sec. IV-C: bumping "automatically stops forward or backward motion"; footnote: a
safety margin of 15 cm). The body itself never touches anything either: a move that
would graze an object outside the cone stops at contact.

* stopped by a wall or obstacle (margin or contact): reward -1, not terminal;
* stopped by the cup inside the front cone while moving forward: reward +1, terminal
  (the target is bumped);
* stopped by the cup otherwise (reversing, or a side contact): an ordinary bump (-1);
* otherwise: reward 0.

After the motion both sonars and the camera are read (see :mod:`.sensors`).
:func:`step_kernel` does all of this in one compiled call; :func:`transition` is the
functional (Gymnasium ``phys2d``-style) wrapper around it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from qorl._types import FloatArray
from qorl.envs.cupfinder.codec import N_ACTIONS, memory_update, observe
from qorl.envs.cupfinder.geometry import HIT_NONE, HIT_OBSTACLE, HIT_TARGET, cone_sweep, sweep
from qorl.envs.cupfinder.params import CupFinderParams
from qorl.envs.cupfinder.sensors import camera_cell, quantize_sonar, sonar_reading

TURN_SIGN = np.array([0.0, 0.0, 1.0, -1.0, 1.0, -1.0])
MOVE_SIGN = np.array([1.0, -1.0, 0.0, 0.0, 1.0, 1.0])

#: Number of unit normal draws one step consumes: heading, distance, front sonar,
#: back sonar, camera u, camera v.
NOISE_PER_STEP = 6

# indices into the parameter vector handed to the kernels
(
    P_ARENA,
    P_ROBOT_R,
    P_TARGET_R,
    P_TARGET_H,
    P_STEP,
    P_TURN,
    P_DIST_NOISE,
    P_HEAD_NOISE,
    P_MARGIN,
    P_NEAR,
    P_BUMP,
    P_RANGE,
    P_CONE,
    P_SONAR_NOISE,
    P_SONAR_TARGET,
    P_FOCAL,
    P_HORIZON,
    P_CAM_H,
    P_CAM_NOISE,
    P_WIDTH,
    P_HEIGHT,
    P_OBST_H,
) = range(22)
N_PARAMS = 22


def param_vector(params: CupFinderParams) -> FloatArray:
    """The parameters as the float64 vector the kernels read (angles in radians)."""
    vec = np.zeros(N_PARAMS, dtype=np.float64)
    vec[P_ARENA] = params.arena_size
    vec[P_ROBOT_R] = params.robot_radius
    vec[P_TARGET_R] = params.target_radius
    vec[P_TARGET_H] = params.target_height
    vec[P_STEP] = params.step_distance
    vec[P_TURN] = math.radians(params.turn_angle)
    vec[P_DIST_NOISE] = params.distance_noise
    vec[P_HEAD_NOISE] = math.radians(params.heading_noise)
    vec[P_MARGIN] = params.safety_margin
    vec[P_NEAR] = params.sonar_near
    vec[P_BUMP] = params.sonar_bump
    vec[P_RANGE] = params.sonar_range
    vec[P_CONE] = math.radians(params.sonar_cone)
    vec[P_SONAR_NOISE] = params.sonar_noise
    vec[P_SONAR_TARGET] = 1.0 if params.sonar_detects_target else 0.0
    vec[P_FOCAL] = params.focal_length
    vec[P_HORIZON] = params.camera_horizon_row
    vec[P_CAM_H] = params.camera_height
    vec[P_CAM_NOISE] = params.camera_noise
    vec[P_WIDTH] = params.image_width
    vec[P_HEIGHT] = params.image_height
    vec[P_OBST_H] = params.obstacle_height
    return vec


@numba.njit(cache=True)
def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def _sonar(
    pose: np.ndarray,
    heading: float,
    obstacles: np.ndarray,
    target: np.ndarray,
    p: np.ndarray,
    include_target: bool,
    unit_noise: float,
) -> float:
    """:func:`.sensors.sonar_reading` of the sonar at ``pose`` facing ``heading``."""
    return sonar_reading(
        pose[0],
        pose[1],
        heading,
        p[P_CONE],
        p[P_ROBOT_R],
        p[P_ARENA],
        obstacles,
        target[0],
        target[1],
        p[P_TARGET_R],
        include_target,
        p[P_SONAR_NOISE],
        unit_noise,
    )


@numba.njit(cache=True)
def _cone_sweep(
    pose: np.ndarray,
    dx: float,
    dy: float,
    length: float,
    obstacles: np.ndarray,
    target: np.ndarray,
    p: np.ndarray,
    target_only: bool,
    stop: float,
) -> float:
    """:func:`.geometry.cone_sweep` of the sonar facing the motion ``(dx, dy)``."""
    return cone_sweep(
        pose[0],
        pose[1],
        dx,
        dy,
        length,
        p[P_CONE],
        p[P_ARENA],
        obstacles,
        target[0],
        target[1],
        p[P_TARGET_R],
        target_only,
        stop,
    )


@numba.njit(cache=True)
def sense(
    pose: np.ndarray,
    obstacles: np.ndarray,
    target: np.ndarray,
    p: np.ndarray,
    noise: np.ndarray,
    row: int,
    with_camera: bool,
    out: np.ndarray,
) -> None:
    """Read both sonars (and, if ``with_camera``, the geometric camera) into ``out[0:3]``.

    ``noise[row, 2:6]`` are the unit normal draws; ``out = (front, back, cell)``;
    without the camera ``out[2]`` is left unchanged.
    """
    include = p[P_SONAR_TARGET] > 0.5
    front = _sonar(pose, pose[2], obstacles, target, p, include, noise[row, 2])
    # the back sonar always echoes off the cup: with no camera behind, the cup is just
    # an object there, and reversing into it is a bump that this reading must show
    back = _sonar(pose, pose[2] + math.pi, obstacles, target, p, True, noise[row, 3])
    out[0] = quantize_sonar(front, p[P_BUMP], p[P_NEAR], p[P_RANGE])
    out[1] = quantize_sonar(back, p[P_BUMP], p[P_NEAR], p[P_RANGE])
    if with_camera:
        out[2] = camera_cell(
            pose[0],
            pose[1],
            pose[2],
            obstacles,
            target[0],
            target[1],
            p[P_TARGET_R],
            p[P_TARGET_H],
            p[P_CAM_H],
            p[P_FOCAL],
            p[P_HORIZON],
            p[P_WIDTH],
            p[P_HEIGHT],
            p[P_CAM_NOISE],
            noise[row, 4],
            noise[row, 5],
        )


@numba.njit(cache=True)
def move(
    pose: np.ndarray,
    action: int,
    obstacles: np.ndarray,
    target: np.ndarray,
    p: np.ndarray,
    noise: np.ndarray,
    row: int,
) -> tuple[float, bool, bool]:
    """Apply ``action`` to ``pose`` in place; returns ``(reward, terminated, bumped)``."""
    heading = wrap_angle(pose[2] + TURN_SIGN[action] * p[P_TURN] + p[P_HEAD_NOISE] * noise[row, 0])
    pose[2] = heading
    sign = MOVE_SIGN[action]
    if sign == 0.0:
        return 0.0, False, False
    length = p[P_STEP] * (1.0 + p[P_DIST_NOISE] * noise[row, 1])
    if length < 0.0:
        length = 0.0
    dx = sign * math.cos(heading)
    dy = sign * math.sin(heading)
    # 1. the body must not touch anything (side contacts, e.g. grazing a corner)
    t, hit = sweep(
        pose[0],
        pose[1],
        dx,
        dy,
        length,
        p[P_ARENA],
        obstacles,
        target[0],
        target[1],
        p[P_TARGET_R],
        p[P_ROBOT_R],
    )
    # 2. the sonar facing the motion stops it at the safety margin
    stop = p[P_ROBOT_R] + p[P_MARGIN]
    t_scene = _cone_sweep(pose, dx, dy, length, obstacles, target, p, False, stop)
    if t_scene <= t:
        t, hit = t_scene, HIT_OBSTACLE
    # 3. the cup inside the cone at the margin: bumped (forward) or an obstacle (reversing)
    t_cup = _cone_sweep(pose, dx, dy, length, obstacles, target, p, True, stop)
    cup_bumped = False
    if t_cup <= t:
        t = t_cup
        hit = HIT_TARGET
        cup_bumped = sign > 0.0
    if hit != HIT_NONE:
        t = max(t - 1e-7, 0.0)  # stop just before the contact / margin
    pose[0] += t * dx
    pose[1] += t * dy
    if cup_bumped:
        return 1.0, True, False
    if hit != HIT_NONE:
        return -1.0, False, True
    return 0.0, False, False


@numba.njit(cache=True)
def step_kernel(
    pose: np.ndarray,
    action: int,
    obstacles: np.ndarray,
    target: np.ndarray,
    p: np.ndarray,
    noise: np.ndarray,
    row: int,
    with_camera: bool,
    out: np.ndarray,
) -> tuple[float, bool, bool]:
    """One full step: :func:`move`, then :func:`sense` into ``out``."""
    reward, terminated, bumped = move(pose, action, obstacles, target, p, noise, row)
    sense(pose, obstacles, target, p, noise, row, with_camera, out)
    return reward, terminated, bumped


@numba.njit(cache=True)
def rollout_segment(
    pose: np.ndarray,
    obstacles: np.ndarray,
    target: np.ndarray,
    p: np.ndarray,
    noise: np.ndarray,
    row: int,
    out: np.ndarray,
    mem: np.ndarray,
    memory_steps: int,
    actions: np.ndarray,
    cumulative: np.ndarray,
    stochastic: bool,
    rng: np.random.Generator,
    max_steps: int,
    total: float,
    visited: np.ndarray,
    taken: np.ndarray,
) -> tuple[int, float, bool, int]:
    """Run a table policy from the current percept ``out`` (geometry perception): the
    compiled episode loop of :meth:`CupFinderEnv.rollout_table` and of the ceiling
    search (:mod:`qorl.experiments.ceiling`).

    The policy is ``actions[obs]`` or, with ``stochastic``, the first index whose entry
    of ``cumulative[obs]`` exceeds ``rng.random() * cumulative[obs, -1]`` (one draw per
    step, as :class:`qorl.evaluation.TablePolicy`). Step ``k`` uses noise row
    ``row + k``; the segment stops when the episode terminates, after ``max_steps``
    actions, or when ``noise`` has no rows left (the caller draws the next block and
    continues). ``pose``, ``out`` and the memory ``mem = [side, age]`` (see
    :mod:`.codec`; ``memory_steps`` = 0: no memory) are updated in place; rewards are
    added to ``total`` one by one. Unless ``visited`` is empty, step ``k``'s observation
    and action are written to ``visited[k]`` and ``taken[k]``.
    Returns ``(actions taken, total, terminated, next row)``.
    """
    n_actions = cumulative.shape[1]
    record = visited.shape[0] > 0
    k = 0
    while k < max_steps and row < noise.shape[0]:
        obs = observe(out, mem, memory_steps)
        if stochastic:
            cum = cumulative[obs]
            u = rng.random() * cum[n_actions - 1]
            a = 0
            while a < n_actions - 1 and cum[a] <= u:
                a += 1
        else:
            a = actions[obs]
        if record:
            visited[k] = obs
            taken[k] = a
        reward, terminated, _ = step_kernel(pose, a, obstacles, target, p, noise, row, True, out)
        row += 1
        k += 1
        total += reward
        if memory_steps > 0:
            memory_update(out[2], mem)
        if terminated:
            return k, total, True, row
    return k, total, False, row


@dataclass(frozen=True)
class CupFinderState:
    """The full (hidden) state: robot pose and the layout of the episode."""

    pose: FloatArray
    """``(x, y, heading)``: centre in metres, heading in radians (counter-clockwise from +x)."""
    obstacles: FloatArray
    """``(n, 4)`` boxes ``(xmin, ymin, xmax, ymax)``."""
    target: FloatArray
    """``(2,)`` cup centre."""


def transition(
    state: CupFinderState, action: int, rng: np.random.Generator, params: CupFinderParams
) -> tuple[CupFinderState, tuple[int, int, int], float, bool]:
    """Pure transition: ``(next_state, (front, back, cell), reward, terminated)``.

    Geometry perception; ``state`` is not modified. The environment class calls the same
    kernels with a pre-drawn noise buffer (see :class:`qorl.envs.cupfinder.CupFinderEnv`).
    """
    if (
        isinstance(action, bool)
        or not isinstance(action, (int, np.integer))
        or not 0 <= action < N_ACTIONS
    ):
        raise ValueError(f"action must be an int in [0, {N_ACTIONS}), got {action!r}")
    pose = np.array(state.pose, dtype=np.float64)
    noise = rng.standard_normal((1, NOISE_PER_STEP))
    out = np.zeros(3, dtype=np.int64)
    reward, terminated, _ = step_kernel(
        pose, int(action), state.obstacles, state.target, param_vector(params), noise, 0, True, out
    )
    nxt = CupFinderState(pose=pose, obstacles=state.obstacles, target=state.target)
    return nxt, (int(out[0]), int(out[1]), int(out[2])), float(reward), bool(terminated)
