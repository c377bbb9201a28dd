"""The optional ``extras`` of an observation: what a robot shows people, never what it learns from.

Protocol v1 allows one optional field in an ``observation`` message (additive: a
robot that does not send it, and a learner that ignores it, speak v1 as before)::

    "extras": {
        "v": 1,                          # the version of this field (EXTRAS_VERSION)
        "t": 1766361600.25,              # robot's wall clock of the reading (s), optional
        "readings": {"front": 1, "back": 0, "cell": 7},      # name -> number, optional
        "scene": {                       # top-down scene in metres, optional
            "arena": [3.0, 3.0],
            "robot": [x, y, heading, radius],
            "cup": [x, y, radius],        # or null
            "obstacles": [[xmin, ymin, xmax, ymax], ...]
        },
        "image": {"format": "jpeg", "data": "<base64>"}     # a camera frame, optional
    }

An ``extras`` of another version is ignored (a newer robot, an older learner); one
that breaks these rules makes the frame ``malformed``. The learner never feeds any of
it to the agent: the live view (``qorl learn --foxglove``) forwards the readings as
plot data, the scene as a Foxglove ``SceneUpdate`` and the image as a
``CompressedImage`` (docs/protocol.md, docs/hardware.md). ``qorl robot serve-sim
--scene [--camera]`` sends them from the simulator (:func:`cupfinder_extras`).
"""

from __future__ import annotations

import base64
import math
from typing import Any

#: Version of the ``extras`` field this side reads and writes.
EXTRAS_VERSION = 1
#: Most named readings in one ``extras``.
MAX_READINGS = 64
#: Most obstacles in one scene.
MAX_OBSTACLES = 256
#: Image formats a ``CompressedImage`` can show.
IMAGE_FORMATS = ("jpeg", "png", "webp")


def _numbers(value: Any, n: int, what: str) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise ValueError(f"{what} must be a list of {n} numbers, got {value!r:.60}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{what} must hold finite numbers, got {v!r}")
    return [float(v) for v in value]


def check_extras(value: Any) -> dict[str, Any] | None:
    """The validated ``extras`` of an observation (None if absent or of another
    version); ValueError naming the bad part otherwise."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ValueError(f"observation.extras must be an object, got {type(value).__name__}")
    version = value.get("v")
    if isinstance(version, bool) or not isinstance(version, int):
        raise ValueError(f"observation.extras.v must be an integer, got {version!r}")
    if version != EXTRAS_VERSION:
        return None
    out: dict[str, Any] = {"v": version}
    if value.get("t") is not None:
        out["t"] = _numbers([value["t"]], 1, "observation.extras.t")[0]
    readings = value.get("readings")
    if readings is not None:
        if not isinstance(readings, dict) or len(readings) > MAX_READINGS:
            raise ValueError(
                f"observation.extras.readings must be an object of at most {MAX_READINGS} numbers"
            )
        out["readings"] = {
            str(k): _numbers([v], 1, f"observation.extras.readings.{k}")[0]
            for k, v in readings.items()
        }
    scene = value.get("scene")
    if scene is not None:
        if not isinstance(scene, dict):
            raise ValueError("observation.extras.scene must be an object")
        obstacles = scene.get("obstacles", [])
        if not isinstance(obstacles, list) or len(obstacles) > MAX_OBSTACLES:
            raise ValueError(
                f"observation.extras.scene.obstacles must be a list of at most {MAX_OBSTACLES}"
            )
        cup = scene.get("cup")
        out["scene"] = {
            "arena": _numbers(scene.get("arena"), 2, "observation.extras.scene.arena"),
            "robot": _numbers(scene.get("robot"), 4, "observation.extras.scene.robot"),
            "cup": None if cup is None else _numbers(cup, 3, "observation.extras.scene.cup"),
            "obstacles": [
                _numbers(box, 4, "observation.extras.scene.obstacles[]") for box in obstacles
            ],
        }
    image = value.get("image")
    if image is not None:
        if not isinstance(image, dict) or image.get("format") not in IMAGE_FORMATS:
            raise ValueError(
                f"observation.extras.image must have a format in {IMAGE_FORMATS}, got {image!r:.60}"
            )
        data = image.get("data")
        try:
            raw = base64.b64decode(data, validate=True) if isinstance(data, str) else None
        except ValueError:
            raw = None
        if not raw:
            raise ValueError("observation.extras.image.data must be non-empty base64")
        out["image"] = {"format": image["format"], "data": data}
    return out


def cupfinder_extras(env: Any, obs: int, *, camera: bool = False, t: float | None = None) -> Any:
    """The ``extras`` of CupFinder's current state: the scene, the readings (front and
    back sonar level, camera cell) and, with ``camera``, the robot's camera frame as
    JPEG. None for an env that is not CupFinder."""
    core = getattr(env, "unwrapped", env)
    layout = getattr(core, "layout", None)
    params = getattr(core, "params", None)
    if layout is None or params is None or not hasattr(core, "pose"):
        return None
    x, y, heading = (float(v) for v in core.pose)
    size = float(params.arena_size)
    extras: dict[str, Any] = {
        "v": EXTRAS_VERSION,
        "scene": {
            "arena": [size, size],
            "robot": [x, y, heading, float(params.robot_radius)],
            "cup": [float(layout.target[0]), float(layout.target[1]), float(params.target_radius)],
            "obstacles": [[float(v) for v in box] for box in layout.obstacles],
        },
    }
    if t is not None:
        extras["t"] = float(t)
    from qorl.envs.cupfinder.codec import N_STATES, decode

    if getattr(core, "memory", 0) == 0 and 0 <= obs < N_STATES:
        front, back, cell = decode(obs)
        extras["readings"] = {"front": front, "back": back, "cell": cell}
    if camera:
        import cv2

        frame = core.camera_frame()
        ok, jpeg = cv2.imencode(".jpg", frame[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])
        if ok:
            extras["image"] = {
                "format": "jpeg",
                "data": base64.b64encode(jpeg.tobytes()).decode("ascii"),
            }
    return extras
