"""``qorl/CupFinder-v0``: the robot task of "Quasi-online reinforcement learning for robots"."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from qorl._types import FloatArray, IntArray, UInt8Array
from qorl.envs.cupfinder.camera import camera_frame
from qorl.envs.cupfinder.codec import (
    N_ACTIONS,
    TaskSpec,
    check_memory,
    memory_update,
    observe,
    remembered_side,
    task_spec,
)
from qorl.envs.cupfinder.dynamics import (
    NOISE_PER_STEP,
    move,
    param_vector,
    rollout_segment,
    sense,
)
from qorl.envs.cupfinder.layout import Layout, sample_layout
from qorl.envs.cupfinder.params import CupFinderParams
from qorl.vision.target import VisionTarget

Perception = Literal["geometry", "camera"]
_NOISE_BLOCK = 2048
_NO_RECORD = np.zeros(0, dtype=np.int64)  # rollout_segment: do not record the trajectory


class CupFinderEnv(gym.Env[int, int]):
    """Find the yellow cup, drive to it and bump into it, without bumping into anything else.

    ## Description
    The simulated robot task of the paper (Sec. IV-V): a disc robot in a fenced square
    arena with a round target (a yellow cup) and square obstacles, placed at random in a
    fresh, solvable layout every episode. The robot perceives the world only through
    two ultrasound sensors (front, back) and a forward camera whose colour-vision output
    is one of the 20 cells of a 5 x 4 image grid, or "not seen". The state is therefore
    partially observable: the pose is not part of it. All numbers are the fields of
    :class:`qorl.envs.cupfinder.CupFinderParams` (paper values and [chosen] defaults).

    ## Action Space
    ``Discrete(6)``, the robot's basic motor commands, each taking ~0.4 s on the robot:

    | a | action             | effect (nominal)                 |
    |---|--------------------|----------------------------------|
    | 0 | forward            | move 20 cm forward               |
    | 1 | backward           | move 20 cm backward              |
    | 2 | turn left          | turn 20 deg counter-clockwise    |
    | 3 | turn right         | turn 20 deg clockwise            |
    | 4 | left + forward     | turn 20 deg left, then 20 cm     |
    | 5 | right + forward    | turn 20 deg right, then 20 cm    |

    with actuation noise (5 % of the distance, 2 deg of heading, per action).

    ## Observation Space
    ``Discrete(189)``: ``obs = (3 * front + back) * 21 + cell`` with sonar categories
    0 = no obstacle (> 0.30 m), 1 = near, 2 = bump (<= 0.16 m, i.e. at the 15 cm margin)
    within a +-30 deg cone, and ``cell = 5 * row + col`` (row 0 at the top of the image)
    or 20 = target not seen. See :mod:`qorl.envs.cupfinder.codec`.

    With ``memory=K`` (K >= 1, opt-in; default 0 = the paper's task): ``Discrete(216)``,
    ``obs = (3 * front + back) * 24 + cell'``, where a *not seen* cell becomes
    21 / 22 / 23 when the cup was last seen on the left / in the centre / on the right
    of the image within the last K actions (20 otherwise). See
    :mod:`qorl.envs.cupfinder.codec`; ``codec.decode_memory`` unpacks it.

    ## Rewards
    -1 when a wall or obstacle stops the motion at the 15 cm safety margin (not
    terminal); +1 when the robot bumps into the cup (moving forward; terminal); 0
    otherwise. Use :func:`qorl.envs.cupfinder.potential_table` for the paper's
    transformed reward.

    ## Starting State
    A fresh random layout from ``self.np_random``: 3 non-overlapping 0.30 m square
    obstacles, the cup, and the robot at a uniformly random free position at least
    0.6 m from the cup, with a uniformly random heading; rejected unless the cup can be
    reached with the safety margin kept.

    ## Episode End
    Terminated when the cup is bumped. Truncated after 500 actions by the
    ``TimeLimit`` wrapper that ``gymnasium.make`` adds (``max_episode_steps``).

    ## Arguments
    ``gymnasium.make("qorl/CupFinder-v0", perception="geometry", render_mode=None,
    params=None, **overrides)``: ``perception="geometry"`` computes the visual cell from
    the scene geometry (fast); ``"camera"`` renders the first-person frame and runs
    :mod:`qorl.vision` on it. ``render_mode`` is ``None``, ``"rgb_array"`` (top-down
    view with the camera frame inset) or ``"human"`` (the same in a pygame window).
    Any field of :class:`CupFinderParams` can be passed by name, e.g.
    ``sonar_cone=15.0``. ``memory=K`` adds the last sighting's side to the
    observation (see Observation Space). ``vision_target`` (camera perception only) runs
    :func:`qorl.vision.detect_robust` with that calibrated target instead of the
    paper's pipeline (``qorl.envs.cupfinder.camera.vision_target(params)`` is the
    rendered cup's).

    ``info`` holds ``front``, ``back``, ``cell`` (the decoded observation), ``pose``
    ``(x, y, heading)``, ``bump`` (the motion was stopped by a wall or obstacle) and
    ``is_success`` (the cup was bumped: the Gymnasium/SB3 success flag that
    :func:`qorl.evaluation.evaluate` reads); with memory also ``memory`` (the
    remembered side, 0 = none, 1 left, 2 centre, 3 right, as it enters the observation).

    ## Compiled rollouts
    :meth:`rollout_table` runs a table policy (actions, or cumulative probabilities
    per state) for whole episodes in compiled code (geometry perception) with exactly
    the episodes and random draws of a Python loop over :meth:`step`; it is the
    :class:`qorl.evaluation.TableRollout` protocol that :func:`qorl.evaluation.evaluate`
    uses.
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 8}

    def __init__(
        self,
        render_mode: str | None = None,
        perception: Perception = "geometry",
        params: CupFinderParams | None = None,
        memory: int = 0,
        vision_target: VisionTarget | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}"
            )
        if perception not in ("geometry", "camera"):
            raise ValueError(f"perception must be 'geometry' or 'camera', got {perception!r}")
        if params is not None and not isinstance(params, CupFinderParams):
            raise ValueError(f"params must be a CupFinderParams, got {type(params).__name__}")
        self.memory: int = check_memory(memory)
        base = params if params is not None else CupFinderParams()
        self.params: CupFinderParams = base.replace(**overrides) if overrides else base
        self.render_mode = render_mode
        self.perception: Perception = perception
        if vision_target is not None and (
            perception != "camera" or not isinstance(vision_target, VisionTarget)
        ):
            raise ValueError("vision_target needs perception='camera' and a VisionTarget")
        self.vision_target: VisionTarget | None = vision_target
        # Discrete spaces hold np.int64; the env returns plain ints, which they contain
        #: The task's sizes, horizon and potential (:func:`.codec.task_spec`).
        self.task: TaskSpec = task_spec(self.memory)
        self.observation_space = spaces.Discrete(self.task.n_observations)  # type: ignore[assignment]
        self.action_space = spaces.Discrete(self.task.n_actions)  # type: ignore[assignment]
        self._p = param_vector(self.params)
        self._pose = np.zeros(3, dtype=np.float64)
        self._obstacles = np.zeros((0, 4), dtype=np.float64)
        self._target = np.zeros(2, dtype=np.float64)
        self._out = np.zeros(3, dtype=np.int64)
        self._mem = np.zeros(2, dtype=np.int64)  # memory: [side of last sighting, age]
        self._noise = np.zeros((_NOISE_BLOCK, NOISE_PER_STEP), dtype=np.float64)
        self._noise_row = _NOISE_BLOCK
        self._frame: UInt8Array | None = None
        self._layout: Layout | None = None
        self._last_reward = 0.0
        self._steps = 0
        self._renderer: Any = None

    # ------------------------------------------------------------------ internals
    def _next_noise_row(self) -> int:
        if self._noise_row >= _NOISE_BLOCK:
            self._noise = self.np_random.standard_normal((_NOISE_BLOCK, NOISE_PER_STEP))
            self._noise_row = 0
        row = self._noise_row
        self._noise_row += 1
        return row

    def _sense(self, row: int) -> int:
        camera = self.perception == "camera"
        sense(
            self._pose,
            self._obstacles,
            self._target,
            self._p,
            self._noise,
            row,
            not camera,
            self._out,
        )
        if camera:
            self._out[2] = self._camera_cell(row)
        if self.memory:
            memory_update(self._out[2], self._mem)
        return int(observe(self._out, self._mem, self.memory))

    def _camera_cell(self, row: int) -> int:
        from qorl.vision import NOT_SEEN, detect_robust, detect_target, grid_cell

        self._frame = camera_frame(self._pose, self._obstacles, self._target, self._p, self._frame)
        if self.vision_target is None:
            detection = detect_target(self._frame)
        else:
            detection = detect_robust(self._frame, self.vision_target)
        if detection is None:
            return NOT_SEEN
        # the paper's distance-dependent vision noise, as in geometry perception
        dist = math.hypot(self._target[0] - self._pose[0], self._target[1] - self._pose[1])
        sigma = self.params.camera_noise * dist
        u = detection.u + sigma * self._noise[row, 4]
        v = detection.v + sigma * self._noise[row, 5]
        return grid_cell(u, v, self.params.image_width, self.params.image_height)

    def _info(self, bump: bool, reached: bool = False) -> dict[str, Any]:
        out = self._out
        pose = self._pose
        info = {
            "front": int(out[0]),
            "back": int(out[1]),
            "cell": int(out[2]),
            "pose": (float(pose[0]), float(pose[1]), float(pose[2])),
            "bump": bump,
            "is_success": reached,
        }
        if self.memory:
            info["memory"] = int(remembered_side(out[2], self._mem, self.memory))
        return info

    # ------------------------------------------------------------------ Gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Start an episode on a fresh random layout (``options={"layout": Layout}`` to fix one)."""
        super().reset(seed=seed)
        if seed is not None:
            self._noise_row = _NOISE_BLOCK  # a seeded reset must not reuse old noise
        layout = options.get("layout") if options else None
        if layout is None:
            layout = sample_layout(self.np_random, self.params)
        else:
            _check_layout(layout)  # the kernels index these arrays unchecked
        self._layout = layout
        self._obstacles = np.ascontiguousarray(layout.obstacles, dtype=np.float64).reshape(-1, 4)
        self._target = np.ascontiguousarray(layout.target, dtype=np.float64)
        self._pose[:] = layout.start
        self._mem[:] = 0
        self._steps = 0
        self._last_reward = 0.0
        obs = self._sense(self._next_noise_row())
        if self.render_mode == "human":
            self.render()
        return obs, self._info(False)

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Execute one of the six actions; see the class docstring."""
        if self._layout is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        try:
            a = int(action)
        except (TypeError, ValueError):
            a = -1
        if isinstance(action, (bool, np.bool_)) or not 0 <= a < N_ACTIONS or a != action:
            raise ValueError(f"action must be an int in [0, {N_ACTIONS}), got {action!r}")
        obs, reward, terminated, bump = self._advance(a)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, self._info(bump, bool(terminated))

    def fast_step(self, action: int) -> tuple[int, float, bool]:
        """:meth:`step` without validation and ``info``: ``(obs, reward, terminated)``.

        For evaluation loops (:func:`qorl.envs.cupfinder.evaluate_policy`).
        """
        obs, reward, terminated, _ = self._advance(action)
        return obs, reward, terminated

    def _advance(self, action: int) -> tuple[int, float, bool, bool]:
        """One action on the next noise row: ``(obs, reward, terminated, bumped)``."""
        row = self._next_noise_row()
        reward, terminated, bump = move(
            self._pose, action, self._obstacles, self._target, self._p, self._noise, row
        )
        obs = self._sense(row)
        self._steps += 1
        self._last_reward = reward
        return obs, reward, terminated, bump

    def rollout_table(
        self,
        actions: IntArray | None,
        cumulative: FloatArray | None,
        seeds: Sequence[int | None],
        max_steps: int,
        rng: np.random.Generator,
    ) -> list[tuple[int, float, bool, bool, bool | None]]:
        """Run a table policy for one episode per seed (the ``TableRollout`` protocol).

        Each episode is ``reset(seed=seed)`` followed by the policy until the cup is
        bumped or ``max_steps`` actions: ``actions[obs]``, or with ``cumulative``
        (cumulative probabilities per observation) the first action whose entry
        exceeds ``rng.random() * row[-1]``, one draw per step. Returns
        ``(length, total reward, terminated, truncated, success)`` per episode, equal
        to a Python loop over :meth:`step` with the same draws; geometry perception
        runs in compiled code, camera perception steps in Python.
        """
        n_obs = self.task.n_observations
        if (actions is None) == (cumulative is None):
            raise ValueError("give exactly one of actions and cumulative")
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)):
            raise ValueError(f"max_steps must be a positive int, got {max_steps!r}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be a positive int, got {max_steps!r}")
        if actions is not None:
            table = np.ascontiguousarray(actions, dtype=np.int64)
            if table.shape != (n_obs,) or table.min() < 0 or table.max() >= N_ACTIONS:
                raise ValueError(
                    f"actions must be ({n_obs},) ints in [0, {N_ACTIONS}), got {table.shape}"
                )
            cum = np.ones((1, N_ACTIONS))
        else:
            cum = np.ascontiguousarray(cumulative, dtype=np.float64)
            if cum.shape != (n_obs, N_ACTIONS) or not np.isfinite(cum).all():
                raise ValueError(
                    f"cumulative must be a finite ({n_obs}, {N_ACTIONS}) array, got {cum.shape}"
                )
            table = np.zeros(1, dtype=np.int64)
        stochastic = cumulative is not None
        results: list[tuple[int, float, bool, bool, bool | None]] = []
        for seed in seeds:
            obs, _ = self.reset(seed=seed)
            n, total, terminated = 0, 0.0, False
            if self.perception == "geometry":
                while n < max_steps and not terminated:
                    if self._noise_row >= _NOISE_BLOCK:
                        self._noise = self.np_random.standard_normal((_NOISE_BLOCK, NOISE_PER_STEP))
                        self._noise_row = 0
                    k, total, terminated, self._noise_row = rollout_segment(
                        self._pose,
                        self._obstacles,
                        self._target,
                        self._p,
                        self._noise,
                        self._noise_row,
                        self._out,
                        self._mem,
                        self.memory,
                        table,
                        cum,
                        stochastic,
                        rng,
                        int(max_steps) - n,
                        total,
                        _NO_RECORD,
                        _NO_RECORD,
                    )
                    n += k
            else:
                while n < max_steps:
                    if stochastic:
                        row = cum[obs]
                        a = int(np.searchsorted(row, rng.random() * row[-1], side="right"))
                        a = min(a, N_ACTIONS - 1)
                    else:
                        a = int(table[obs])
                    obs, reward, terminated = self.fast_step(a)
                    n += 1
                    total += float(reward)
                    if terminated:
                        break
            self._steps = n
            results.append((n, total, terminated, not terminated, terminated))
        return results

    # ------------------------------------------------------------------ views
    @property
    def pose(self) -> FloatArray:
        """The robot pose ``(x, y, heading)`` (a copy)."""
        return self._pose.copy()

    @property
    def layout(self) -> Layout | None:
        """The current episode's layout (None before the first reset)."""
        return self._layout

    def camera_frame(self) -> UInt8Array:
        """The robot's first-person RGB frame at the current pose (always freshly rendered)."""
        return camera_frame(self._pose, self._obstacles, self._target, self._p)

    def render(self) -> UInt8Array | None:
        """Top-down view with the camera inset (``rgb_array``); ``human``: in a window."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from qorl.envs.cupfinder.render import HumanWindow, render_top_down

        image = render_top_down(self)
        if self.render_mode == "rgb_array":
            return image
        if self._renderer is None:
            self._renderer = HumanWindow(
                image.shape[1], image.shape[0], fps=int(self.metadata["render_fps"])
            )
        self._renderer.show(image)
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _check_layout(layout: object) -> None:
    """ValueError unless ``layout`` is a :class:`Layout` of finite arrays of the right shapes."""
    if not isinstance(layout, Layout):
        raise ValueError(f"options['layout'] must be a Layout, got {type(layout).__name__}")
    for name, shape in (("obstacles", (-1, 4)), ("target", (2,)), ("start", (3,))):
        arr = np.asarray(getattr(layout, name))
        ok = (
            arr.dtype.kind in "iuf"
            and arr.ndim == len(shape)
            and all(want in (-1, got) for want, got in zip(shape, arr.shape, strict=True))
        )
        if not ok or not np.isfinite(arr).all():
            raise ValueError(
                f"options['layout'].{name} must be a finite array of shape "
                f"{'(n, 4)' if name == 'obstacles' else shape}, got {arr!r}"
            )
    boxes = np.asarray(layout.obstacles, dtype=np.float64)
    if (boxes[:, 2] <= boxes[:, 0]).any() or (boxes[:, 3] <= boxes[:, 1]).any():
        raise ValueError(
            f"options['layout'].obstacles rows must be (xmin, ymin, xmax, ymax) with "
            f"xmin < xmax and ymin < ymax, got {boxes!r}"
        )
