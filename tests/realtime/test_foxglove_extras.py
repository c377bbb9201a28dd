"""The observation's optional ``extras`` (readings, scene, camera frame): additive to
protocol v1, validated, ignored when of another version; CupFinder's as the simulator
sends them."""

from __future__ import annotations

import base64
import json
from typing import Any

import cv2
import gymnasium
import numpy as np
import pytest

import qorl.envs  # noqa: F401 - registers qorl/CupFinder-v0
from qorl.envs.cupfinder.codec import decode
from qorl.realtime.extras import EXTRAS_VERSION, check_extras, cupfinder_extras
from qorl.realtime.protocol import Observation, ProtocolError, decode_reply, encode

_OBS = Observation(
    seq=3, boot="b", step=7, obs=5, reward=-1.0, terminated=False, truncated=False, episode=1
)
_SCENE = {
    "arena": [3.0, 3.0],
    "robot": [1.0, 2.0, 0.5, 0.1],
    "cup": [2.5, 2.5, 0.05],
    "obstacles": [[0.2, 0.2, 0.5, 0.5]],
}


def _frame_with(extras: Any) -> bytes:
    body = json.loads(encode(_OBS))
    body["extras"] = extras
    return json.dumps(body).encode()


def test_an_observation_without_extras_is_the_v1_frame_it_always_was() -> None:
    frame = encode(_OBS)
    assert json.loads(frame) == {
        "v": 1,
        "type": "observation",
        "seq": 3,
        "boot": "b",
        "step": 7,
        "obs": 5,
        "reward": -1.0,
        "terminated": False,
        "truncated": False,
        "episode": 1,
        "t_robot": None,
    }
    assert decode_reply(frame) == _OBS and decode_reply(frame).extras is None


def test_extras_round_trip_and_leave_the_observation_as_it_is() -> None:
    jpeg = base64.b64encode(b"\xff\xd8 not checked beyond base64").decode()
    extras = {
        "v": EXTRAS_VERSION,
        "t": 12.5,
        "readings": {"front": 1, "sonar_mm": 412.5},
        "scene": _SCENE,
        "image": {"format": "jpeg", "data": jpeg},
    }
    sent = Observation(**{**_OBS.__dict__, "extras": extras})
    got = decode_reply(encode(sent))
    assert got.extras == {**extras, "readings": {"front": 1.0, "sonar_mm": 412.5}}
    assert Observation(**{**got.__dict__, "extras": None}) == _OBS
    # a newer robot's extras are ignored, not refused
    assert decode_reply(_frame_with({"v": EXTRAS_VERSION + 1, "hologram": [1]})).extras is None
    assert check_extras(None) is None


@pytest.mark.parametrize(
    ("extras", "needle"),
    [
        ("scene", "extras must be an object"),
        ({"readings": {}}, "extras.v must be an integer"),
        ({"v": 1, "readings": [1, 2]}, "readings must be an object"),
        ({"v": 1, "readings": {f"r{k}": k for k in range(65)}}, "at most 64"),
        ({"v": 1, "readings": {"a": "x"}}, "readings.a must hold finite numbers"),
        ({"v": 1, "scene": {**_SCENE, "robot": [1, 2]}}, "scene.robot must be a list of 4"),
        ({"v": 1, "scene": {**_SCENE, "obstacles": [[1, 2, 3]]}}, "obstacles[] must be a list"),
        ({"v": 1, "image": {"format": "bmp", "data": "AA=="}}, "must have a format in"),
        ({"v": 1, "image": {"format": "jpeg", "data": "not base64!"}}, "non-empty base64"),
        ({"v": 1, "t": True}, "extras.t must hold finite numbers"),
    ],
)
def test_malformed_extras_make_the_frame_malformed(extras: Any, needle: str) -> None:
    with pytest.raises(ProtocolError, match="observation.extras") as caught:
        decode_reply(_frame_with(extras))
    assert caught.value.code == "malformed" and needle in str(caught.value)


def test_cupfinder_extras_describe_the_simulator_state() -> None:
    env = gymnasium.make("qorl/CupFinder-v0")
    obs, _ = env.reset(seed=4)
    obs, *_ = env.step(0)
    core: Any = env.unwrapped
    extras = cupfinder_extras(env, int(obs), camera=True, t=5.0)
    assert check_extras(json.loads(json.dumps(extras))) == {
        **extras,
        "readings": {k: float(v) for k, v in extras["readings"].items()},
    }
    x, y, heading = core.pose
    assert extras["scene"]["robot"] == [x, y, heading, core.params.robot_radius]
    assert extras["scene"]["obstacles"] == core.layout.obstacles.tolist()
    assert extras["scene"]["cup"][:2] == core.layout.target.tolist()
    front, back, cell = decode(int(obs))
    assert extras["readings"] == {"front": front, "back": back, "cell": cell}
    frame = cv2.imdecode(
        np.frombuffer(base64.b64decode(extras["image"]["data"]), np.uint8), cv2.IMREAD_COLOR
    )
    assert frame.shape == (core.params.image_height, core.params.image_width, 3)
    # a frame with a camera image stays far below the protocol's frame limit
    assert len(encode(Observation(**{**_OBS.__dict__, "extras": extras}))) < 32_000
    assert cupfinder_extras(gymnasium.make("FrozenLake-v1"), 0) is None
    env.close()
