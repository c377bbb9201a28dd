"""Robot-side template: a real CupFinder robot speaking the qorl wire protocol.

Run this on the robot (or on the computer wired to it); run the learner anywhere,
with the keys of ``qorl robot keys KEYS`` (copy ``KEYS/robot`` to the robot and
``KEYS/learner`` to the learner's machine; the link is then authenticated and
encrypted, docs/hardware.md)::

    python examples/robot_template.py --bind tcp://ROBOT-IP:5555 --keys KEYS/robot --camera 0
    qorl learn --robot tcp://ROBOT-IP:5555 --keys KEYS/learner --method ps+de+tr \
        --interactions 4000 --log runs/robot1 --reset-timeout 300

Without ``--keys`` the robot binds only a loopback address (the default,
``tcp://127.0.0.1:5555``: learner and robot on one computer).

Fill in the four hardware hooks of :class:`Hardware` (``read_sonar``, ``grab_frame``,
``execute`` and ``bumped``) for your robot; everything else -- the protocol
(docs/protocol.md), idempotent retries, the 189-state encoding, the reward -- is done
here. ``--fake`` replaces the hardware by a stand-in (random sonar, a blank camera)
to try the link without a robot. See docs/hardware.md.

The protocol's limits (docs/protocol.md, "Limits") apply to what this robot says:
``--action-time`` in (0, 60] s, rewards within +-10^6 (here -1, 0, +1), one ``boot``
id per process. The server side comes from :class:`qorl.realtime.robot_server.RobotServer`:
every request is bounded before it is parsed, and a request it cannot handle (or a
hardware hook that raises) gets an ``error`` reply while the robot keeps serving.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from qorl.envs.cupfinder.codec import (
    ACTION_NAMES,
    HORIZON,
    SONAR_BUMP,
    SONAR_FAR,
    SONAR_NEAR,
    SightingMemory,
    decode,
    encode,
    task_spec,
)
from qorl.envs.discretize import BoxEncoder
from qorl.realtime.robot_server import RobotServer, main_print
from qorl.realtime.transport import load_robot_keys, require_keys_off_loopback
from qorl.vision import (
    NOT_SEEN,
    YELLOW,
    ColourRange,
    VisionTarget,
    frame_to_cell,
    read_target,
    robust_cell,
)

#: Sonar thresholds of the paper (metres, measured from the robot's surface).
BUMP_M = 0.16  # the 15 cm safety margin, counted as "bump" at the margin itself
NEAR_M = 0.30
#: Truncate an episode after this many actions (as the simulator does).
MAX_ACTIONS = HORIZON
#: The cup's colour (OpenCV HSV box) without ``--target``; better: calibrate your cup in
#: your room (``qorl vision calibrate``) and pass the file as ``--target``, docs/hardware.md.
COLOUR: ColourRange = YELLOW


def quantize(distance_m: float) -> int:
    """Ultrasound reading -> far (> 0.30 m), near (0.15-0.30 m) or bump (at the margin)."""
    if distance_m <= BUMP_M:
        return SONAR_BUMP
    if distance_m <= NEAR_M:
        return SONAR_NEAR
    return SONAR_FAR


# --- Another robot: continuous sensors -------------------------------------------------
# CupFinder's 189 states come from the quantized sonar and the camera cell above. A robot
# whose state is a few real-valued readings instead cuts each reading at chosen edges
# (BOXES-style; a reading beyond the outer edges falls into the outer box) with qorl's
# plain encoder, whose ``encode`` needs neither Gymnasium nor numpy, and serves
# ``spaces.Discrete(READINGS.n_states)`` as its observation space. For example a
# distance (m) and a turn rate (rad/s): 3 x 4 = 12 states.
READINGS = BoxEncoder([[0.16, 0.30], [-0.2, 0.0, 0.2]])


def encode_readings(distance_m: float, turn_rate: float) -> int:
    """The state 0 .. READINGS.n_states - 1 of two continuous readings
    (``READINGS.bounds(state)`` gives the readings it stands for)."""
    return READINGS.encode((distance_m, turn_rate))


# ----------------------------------------------------------------------------------------
class Hardware:
    """The robot's sensors and motors. Replace the bodies marked HARDWARE."""

    def __init__(self, camera: int | str) -> None:
        import cv2

        self.capture = cv2.VideoCapture(camera)  # HARDWARE: your camera index or URL
        if not self.capture.isOpened():
            raise SystemExit(f"cannot open camera {camera!r}")

    def read_sonar(self, which: str) -> float:
        """Distance in metres from the robot's surface, ``which`` in {"front", "back"}."""
        raise NotImplementedError("HARDWARE: read your ultrasound sensor here")

    def grab_frame(self) -> Any:
        """The current camera frame as an RGB uint8 array (H, W, 3)."""
        import cv2

        self.capture.grab()  # drop the frame buffered during the motion
        ok, bgr = self.capture.read()
        if not ok:
            raise RuntimeError("camera read failed")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def execute(self, action: int) -> None:
        """Run motion primitive ``action`` (0..5, see ACTION_NAMES) to completion (~0.4 s).

        forward / backward ~20 cm; turn left / right ~20 deg; left+forward,
        right+forward. Stop a forward/backward motion early when the sonar in the
        direction of motion reaches the bump margin.
        """
        raise NotImplementedError(f"HARDWARE: drive the motors for {ACTION_NAMES[action]!r}")

    def bumped(self, action: int) -> str | None:
        """After ``execute``: "target" if the cup was bumped, "obstacle" for a wall or
        obstacle (motion stopped at the margin), None otherwise."""
        raise NotImplementedError("HARDWARE: decide from the sonar / bumper / camera")

    def wait_for_operator(self) -> None:
        """A new episode: e.g. wait until the operator has placed robot and cup."""
        print("reset: place the robot and the cup, then press Enter", file=sys.stderr)
        sys.stdin.readline()


class FakeHardware(Hardware):
    """A stand-in to test the link: random sonar, blank camera, never bumps the cup."""

    def __init__(self, camera: int | str, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def read_sonar(self, which: str) -> float:
        return float(self.rng.uniform(0.1, 1.2))

    def grab_frame(self) -> Any:
        return np.zeros((120, 160, 3), dtype=np.uint8)

    def execute(self, action: int) -> None:
        time.sleep(0.02)

    def bumped(self, action: int) -> str | None:
        return "obstacle" if self.rng.random() < 0.05 else None

    def wait_for_operator(self) -> None:
        pass


class RobotEnv(gymnasium.Env[Any, Any]):
    """The real robot as a Gymnasium env: ``step`` blocks for the motion (~0.4 s).

    Observation = encode(front sonar, back sonar, visual cell) in 0..188, exactly as
    the simulator's; reward -1 for an obstacle bump, +1 (terminal) for the cup, else 0.
    """

    def __init__(self, hardware: Hardware, target: VisionTarget | None = None) -> None:
        self.hw = hardware
        self.target = target  # a calibrated target: the robust detector (qorl.vision)
        task = task_spec(memory=0)  # CupFinder's sizes, from the simulator's codec
        self.observation_space = spaces.Discrete(task.n_observations)
        self.action_space = spaces.Discrete(task.n_actions)
        self.actions = 0

    def _observe(self) -> int:
        front = quantize(self.hw.read_sonar("front"))
        back = quantize(self.hw.read_sonar("back"))
        frame = self.hw.grab_frame()
        # qorl.vision: 0..19 or NOT_SEEN (20)
        cell = (
            frame_to_cell(frame, COLOUR) if self.target is None else robust_cell(frame, self.target)
        )
        assert 0 <= cell <= NOT_SEEN
        return encode(front, back, cell)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self.hw.wait_for_operator()
        self.actions = 0
        return self._observe(), {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        self.hw.execute(int(action))
        self.actions += 1
        event = self.hw.bumped(int(action))
        reward = {"target": 1.0, "obstacle": -1.0, None: 0.0}[event]
        terminated = event == "target"
        truncated = not terminated and self.actions >= MAX_ACTIONS
        return self._observe(), reward, terminated, truncated, {}


# --- Observation memory (opt-in, --memory K): the simulator's `memory=K` option -------
class MemoryRobotEnv(gymnasium.Wrapper):  # type: ignore[type-arg]
    """The robot with the simulator's observation memory (``memory=K``): while the cup
    is not in view, the observation tells on which side of the image it was last seen,
    if that was within the last K actions (216 observations; see
    ``qorl.envs.cupfinder.codec``). The same :class:`SightingMemory` rule as in the
    simulator, applied to the robot's own percepts."""

    def __init__(self, env: RobotEnv, steps: int) -> None:
        super().__init__(env)
        self.memory = SightingMemory(steps)
        self.observation_space = spaces.Discrete(task_spec(memory=steps).n_observations)

    def _with_memory(self, obs: int, first: bool) -> int:
        return self.memory.observe(*decode(obs), first=first)

    def reset(self, **kwargs: Any) -> tuple[int, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        return self._with_memory(obs, True), info

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._with_memory(obs, False), reward, terminated, truncated, info


# --------------------------------------------------------------------------------------


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bind", default="tcp://127.0.0.1:5555")
    parser.add_argument(
        "--keys", default=None, help="robot key folder of 'qorl robot keys' (KEYS/robot)"
    )
    parser.add_argument("--camera", default="0", help="OpenCV capture index or URL")
    parser.add_argument(
        "--action-time",
        type=float,
        default=0.4,
        help="nominal seconds per action, reported to the learner",
    )
    parser.add_argument("--fake", action="store_true", help="use FakeHardware (no robot)")
    parser.add_argument(
        "--memory", type=int, default=0, help="observation memory K (0 = off, 189 states)"
    )
    parser.add_argument(
        "--target", default=None, help="calibrated target file (qorl vision calibrate)"
    )
    args = parser.parse_args()
    try:
        keys = None if args.keys is None else load_robot_keys(args.keys)
        require_keys_off_loopback(args.bind, keys, "--bind")
        target = None if args.target is None else read_target(args.target)
    except ValueError as exc:
        print(f"robot_template: error: {exc}", file=sys.stderr)
        return 2
    camera: int | str = int(args.camera) if args.camera.isdigit() else args.camera
    hardware = FakeHardware(camera) if args.fake else Hardware(camera)
    # The server loop, caches and idempotency are the simulator's; the env's step
    # takes the real motion's time, so no artificial delay is added.
    env: Any = RobotEnv(hardware, target)
    if args.memory > 0:
        env = MemoryRobotEnv(env, args.memory)  # 216 observations
    server = RobotServer(
        args.bind,
        env=env,
        action_time=args.action_time,
        simulate_delay=False,
        name="cupfinder-robot",
        log=main_print,
        keys=keys,
    )
    try:
        server.serve()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
