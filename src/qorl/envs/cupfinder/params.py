"""Every number of the CupFinder task, as one frozen dataclass.

Values from the paper ("Quasi-online reinforcement learning for robots", ICRA 2006,
Sec. IV) are marked *paper*; values
the paper does not give are marked *[chosen]* (SPEC.md Sec. 4) and explained in
``docs/cupfinder.md``. Every field can be overridden through
``gymnasium.make("qorl/CupFinder-v0", field=value)``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from qorl.envs.cupfinder.codec import GRID_COLS, GRID_ROWS, N_STATES


@dataclass(frozen=True)
class CupFinderParams:
    """Parameters of the simulated CupFinder world (lengths in metres, angles in degrees)."""

    # --- arena and objects --------------------------------------------------------
    arena_size: float = 3.0
    """[chosen] Side of the square fenced arena [0, L] x [0, L]."""
    robot_radius: float = 0.10
    """[chosen] Radius of the robot disc."""
    target_radius: float = 0.05
    """[chosen] Radius of the round target (the yellow cup)."""
    target_height: float = 0.10
    """[chosen] Height of the cup (only the camera frame uses it)."""
    n_obstacles: int = 3
    """[chosen] Number of square obstacles ("several" in the paper)."""
    obstacle_size: float = 0.30
    """[chosen] Side of each axis-aligned square obstacle."""
    obstacle_height: float = 0.40
    """[chosen] Height of obstacles and walls: above the camera, so they hide what is behind."""
    min_start_distance: float = 0.60
    """[chosen] Smallest distance between the robot's start centre and the cup centre."""

    # --- actions (paper: forward/backward ~20 cm, turns ~20 deg, ~0.4 s each) ---------
    step_distance: float = 0.20
    """*paper* Nominal distance of a forward/backward move (~20 cm)."""
    turn_angle: float = 20.0
    """*paper* Nominal turn of a turning action (~20 deg)."""
    distance_noise: float = 0.05
    """[chosen] Standard deviation of the moved distance, as a fraction of it (~5 %)."""
    heading_noise: float = 2.0
    """[chosen] Standard deviation of the heading change of every action (~2 deg)."""
    safety_margin: float = 0.15
    """*paper* Motion stops when the robot's surface would come within this distance (15 cm)."""

    # --- ultrasound (paper: front + back, 3 categories, range ~1 m) ------------------
    sonar_near: float = 0.30
    """*paper* Readings at or below this are "obstacle near" (0.30 m)."""
    sonar_bump: float = 0.16
    """[chosen] Readings at or below this are "bump". The paper's boundary is 0.15 m, but
    motion stops exactly at the 0.15 m margin, so the bump category must include the
    margin itself plus sensor noise (SPEC Sec. 4, lessons of the prototype)."""
    sonar_range: float = 1.0
    """*paper* Maximum range; anything farther reads "no obstacle" (~1 m)."""
    sonar_cone: float = 30.0
    """[chosen] Half-angle of the sonar cone (+-30 deg; +-15 deg let 31 % of "free"
    forward moves bump in the prototype)."""
    sonar_noise: float = 0.02
    """[chosen] Standard deviation of a reading, as a fraction of the distance (2 %)."""
    sonar_detects_target: bool = False
    """[chosen] Whether the *front* ultrasound echoes off the small round cup. The paper
    uses the sonar for bumps into "objects (walls) other than the target object"; off by
    default. The back sonar always echoes off it: no camera looks backwards, so behind
    the robot the cup is just an object, and reversing into it is a bump."""

    # --- camera (paper: forward camera, 5 x 4 grid, simulated FOV 60 deg) -------------
    camera_fov: float = 60.0
    """*paper* Horizontal field of view of the simulated camera (60 deg)."""
    image_width: int = 160
    """[chosen] Width of the synthetic camera frame in pixels."""
    image_height: int = 120
    """[chosen] Height of the synthetic camera frame in pixels."""
    grid_cols: int = GRID_COLS
    """*paper* Columns of the regular image grid (5)."""
    grid_rows: int = GRID_ROWS
    """*paper* Rows of the regular image grid (4)."""
    camera_height: float = 0.30
    """[chosen] Height of the camera's optical centre above the floor (below the obstacles'
    top, so they hide what is behind them)."""
    camera_horizon_row: float = 5.0
    """[chosen] Image row of the horizon (the principal point's row): a level camera with a
    shifted principal point, i.e. the lower part of a taller image. With the height above,
    the cup's centroid is in the bottom row from the bump distance to 0.43 m (centre to
    centre), then in rows 2, 1, 0 up to 0.65 m, 1.40 m and the far corner of the arena."""
    camera_noise: float = 2.0
    """[chosen] Standard deviation (pixels per metre of distance) of the noise added to the
    target's image position: noise grows with distance, as on the real robot."""

    def _set_real(self, name: str, what: str, ok: Callable[[float], bool]) -> None:
        """Field ``name`` as a float if it is finite and ``ok``, else ValueError saying
        it must be ``what``."""
        value = _real(name, getattr(self, name), what)
        if not (math.isfinite(value) and ok(value)):
            raise ValueError(f"{name} must be {what}, got {getattr(self, name)!r}")
        object.__setattr__(self, name, value)

    def __post_init__(self) -> None:
        # numbers may come from numpy or a config file: accept any real (never a bool)
        # and normalise to float / int, so that the kernels and repr see plain values
        positive = (
            "arena_size",
            "robot_radius",
            "target_radius",
            "target_height",
            "obstacle_size",
            "obstacle_height",
            "step_distance",
            "turn_angle",
            "safety_margin",
            "sonar_near",
            "sonar_bump",
            "sonar_range",
            "sonar_cone",
            "camera_fov",
            "camera_height",
        )
        for name in positive:
            self._set_real(name, "a positive finite number", lambda v: v > 0)
        non_negative = (
            "distance_noise",
            "heading_noise",
            "sonar_noise",
            "camera_noise",
            "min_start_distance",
        )
        for name in non_negative:
            self._set_real(name, "a non-negative finite number", lambda v: v >= 0)
        horizon = _real("camera_horizon_row", self.camera_horizon_row, "a finite number")
        if not math.isfinite(horizon):
            raise ValueError(
                f"camera_horizon_row must be a finite number, got {self.camera_horizon_row!r}"
            )
        object.__setattr__(self, "camera_horizon_row", horizon)
        for name in ("n_obstacles", "image_width", "image_height", "grid_cols", "grid_rows"):
            value = getattr(self, name)
            if (
                isinstance(value, (bool, np.bool_))
                or not isinstance(value, (int, np.integer))
                or value < 0
            ):
                raise ValueError(f"{name} must be a non-negative int, got {value!r}")
            object.__setattr__(self, name, int(value))
        if not isinstance(self.sonar_detects_target, (bool, np.bool_)):
            raise ValueError(
                f"sonar_detects_target must be a bool, got {self.sonar_detects_target!r}"
            )
        object.__setattr__(self, "sonar_detects_target", bool(self.sonar_detects_target))
        if (self.grid_cols, self.grid_rows) != (GRID_COLS, GRID_ROWS):
            raise ValueError(
                f"grid_cols x grid_rows must be {GRID_COLS} x {GRID_ROWS} (the "
                f"{N_STATES}-state encoding), got {self.grid_cols} x {self.grid_rows}"
            )
        if self.image_width < self.grid_cols or self.image_height < self.grid_rows:
            raise ValueError(
                f"image_width x image_height must be at least the 5 x 4 grid, got "
                f"{self.image_width} x {self.image_height}"
            )
        if not self.sonar_bump < self.sonar_near:
            raise ValueError(f"sonar_bump must be below sonar_near, got {self.sonar_bump!r}")
        if not self.sonar_cone < 90.0:
            raise ValueError(f"sonar_cone must be below 90 degrees, got {self.sonar_cone!r}")
        if not self.camera_fov < 180.0:
            raise ValueError(f"camera_fov must be below 180 degrees, got {self.camera_fov!r}")
        if not self.camera_height < self.obstacle_height:
            raise ValueError(
                f"camera_height must be below obstacle_height (obstacles hide what is behind), "
                f"got {self.camera_height!r}"
            )
        if self.n_obstacles * self.obstacle_size**2 > 0.5 * self.arena_size**2:
            raise ValueError(
                f"n_obstacles={self.n_obstacles} squares of {self.obstacle_size} m cover more "
                f"than half of the {self.arena_size} m arena"
            )
        if self.obstacle_size >= self.arena_size:
            raise ValueError(f"obstacle_size must be below arena_size, got {self.obstacle_size!r}")
        inflated = self.robot_radius + self.safety_margin
        if self.arena_size <= 2 * inflated + 2 * self.target_radius:
            raise ValueError(f"arena_size {self.arena_size!r} is too small for the robot")
        # the robot centre keeps `inflated` from the fence: no start is farther from the cup
        farthest = math.sqrt(2.0) * (self.arena_size - inflated - self.target_radius)
        if not self.min_start_distance < farthest:
            raise ValueError(
                f"min_start_distance must be below {farthest:.3f} m (the arena's "
                f"diagonal less the margins), got {self.min_start_distance!r}"
            )

    # --- derived quantities ---------------------------------------------------------
    @property
    def focal_length(self) -> float:
        """Focal length in pixels: f = (W / 2) / tan(fov / 2)."""
        return 0.5 * self.image_width / math.tan(math.radians(self.camera_fov) / 2)

    @property
    def inflated_radius(self) -> float:
        """Robot radius plus safety margin: the robot centre keeps this far from everything."""
        return self.robot_radius + self.safety_margin

    def replace(self, **overrides: Any) -> CupFinderParams:
        """A copy with some fields changed (validated); unknown names raise ValueError."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(f"unknown CupFinder parameter(s) {unknown}; known: {sorted(names)}")
        return dataclasses.replace(self, **overrides)


def _real(name: str, value: object, what: str) -> float:
    """``value`` as a float if it is a real number (not a bool), else ValueError naming it."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return float(value)
