"""Wire protocol v1: exact encodings, round trips, and every kind of bad frame."""

from __future__ import annotations

import json

import pytest
from hypothesis import given
from hypothesis import strategies as st

from qorl.realtime.protocol import (
    PROTOCOL_VERSION,
    Act,
    Error,
    Hello,
    Observation,
    ProtocolError,
    Reset,
    Welcome,
    decode_reply,
    decode_request,
    encode,
)


def test_version_is_one() -> None:
    assert PROTOCOL_VERSION == 1


def test_act_encoding_is_the_documented_frame() -> None:
    # the example in docs/protocol.md, byte for byte
    assert (
        encode(Act(seq=7, step=41, action=2, run="c0ffee"))
        == b'{"v":1,"type":"act","seq":7,"step":41,"action":2,"run":"c0ffee"}'
    )
    assert encode(Reset(seq=3, seed=None)) == b'{"v":1,"type":"reset","seq":3,"seed":null}'


def test_observation_encoding_is_the_documented_frame() -> None:
    obs = Observation(
        seq=7,
        boot="5f2c9a1e0b7d4c33",
        step=41,
        obs=118,
        reward=-1.0,
        terminated=False,
        truncated=False,
        episode=3,
        t_robot=None,
    )
    assert encode(obs) == (
        b'{"v":1,"type":"observation","seq":7,"boot":"5f2c9a1e0b7d4c33","step":41,"obs":118,'
        b'"reward":-1.0,"terminated":false,"truncated":false,"episode":3,"t_robot":null}'
    )


@pytest.mark.parametrize(
    "message",
    [
        Hello(seq=1, client="qorl-learner"),
        Reset(seq=2, seed=17),
        Reset(seq=2, seed=None),
        Act(seq=3, step=0, action=5),
        Act(seq=3, step=0, action=5, run="abc"),
    ],
)
def test_request_round_trip(message: Hello | Reset | Act) -> None:
    assert decode_request(encode(message)) == message


@pytest.mark.parametrize(
    "message",
    [
        Welcome(
            seq=1,
            robot="cupfinder-sim",
            boot="ab",
            n_observations=189,
            n_actions=6,
            action_time=0.4,
            last_run=None,
            last_step=None,
            episode=None,
            episode_active=False,
            obs=None,
        ),
        Welcome(
            seq=1,
            robot="r",
            boot="ab",
            n_observations=189,
            n_actions=6,
            action_time=0.01,
            last_run="r1",
            last_step=12,
            episode=3,
            episode_active=True,
            obs=188,
        ),
        Observation(
            seq=9,
            boot="ab",
            step=None,
            obs=0,
            reward=0.0,
            terminated=False,
            truncated=False,
            episode=0,
            t_robot=12.5,
        ),
        Observation(
            seq=9,
            boot="ab",
            step=4,
            obs=17,
            reward=1.0,
            terminated=True,
            truncated=False,
            episode=2,
        ),
        Error(seq=None, code="malformed", message="x"),
        Error(seq=4, code="needs_reset", message="send reset"),
    ],
)
def test_reply_round_trip(message: Welcome | Observation | Error) -> None:
    assert decode_reply(encode(message), n_observations=189) == message


@given(seq=st.integers(0, 2**53), step=st.integers(0, 2**53), action=st.integers(0, 2**31))
def test_act_round_trip_property(seq: int, step: int, action: int) -> None:
    assert decode_request(encode(Act(seq=seq, step=step, action=action))) == Act(seq, step, action)


def _frame(**fields: object) -> bytes:
    return json.dumps(fields).encode()


@pytest.mark.parametrize(
    ("frame", "code", "fragment"),
    [
        (b"\xff\xfe", "malformed", "not a JSON message"),
        (b"hello robot", "malformed", "not a JSON message"),
        (b"[1, 2]", "malformed", "JSON object"),
        (_frame(type="act", seq=1, step=0, action=1), "malformed", "'v'"),
        (_frame(v=2, type="act", seq=1, step=0, action=1), "bad_version", "version 2"),
        (_frame(v="1", type="act", seq=1, step=0, action=1), "bad_version", "'1'"),
        (_frame(v=True, type="act", seq=1, step=0, action=1), "bad_version", "True"),
        (_frame(v=1, type="jump", seq=1), "bad_type", "'jump'"),
        (_frame(v=1, type="act", seq=1, step=0), "malformed", "'action'"),
        (_frame(v=1, type="act", seq=1, step=0, action=1.5), "malformed", "act.action"),
        (_frame(v=1, type="act", seq=1, step=True, action=1), "malformed", "act.step"),
        (_frame(v=1, type="act", seq=-1, step=0, action=1), "malformed", "act.seq"),
        (_frame(v=1, type="reset", seq=1, seed="x"), "malformed", "reset.seed"),
        (_frame(v=1, type="act", seq=1, step=0, action=1, run=5), "malformed", "act.run"),
    ],
)
def test_bad_requests_are_named(frame: bytes, code: str, fragment: str) -> None:
    with pytest.raises(ProtocolError) as info:
        decode_request(frame)
    assert info.value.code == code
    assert fragment in str(info.value)


def _obs(**over: object) -> bytes:
    body: dict[str, object] = {
        "v": 1,
        "type": "observation",
        "seq": 5,
        "boot": "b",
        "step": 3,
        "obs": 10,
        "reward": 0.0,
        "terminated": False,
        "truncated": False,
        "episode": 0,
    }
    body.update(over)
    return json.dumps(body).encode()


@pytest.mark.parametrize(
    ("frame", "code", "fragment"),
    [
        (_obs(obs=189), "obs_out_of_range", "observation 189"),
        (_obs(obs=-1), "obs_out_of_range", "observation -1"),
        (_obs(reward="1"), "malformed", "observation.reward"),
        (
            b'{"v":1,"type":"observation","seq":5,"boot":"b","step":3,"obs":1,"reward":NaN,'
            b'"terminated":false,"truncated":false,"episode":0}',
            "malformed",
            "NaN",
        ),
        (_obs(terminated=1), "malformed", "observation.terminated"),
        (_obs(v=0), "bad_version", "version 0"),
        (_obs(type="act"), "bad_type", "'act'"),
    ],
)
def test_bad_replies_are_named(frame: bytes, code: str, fragment: str) -> None:
    with pytest.raises(ProtocolError) as info:
        decode_reply(frame, n_observations=189)
    assert info.value.code == code
    assert fragment in str(info.value)


def test_observation_range_needs_the_space_size() -> None:
    assert decode_reply(_obs(obs=500)).obs == 500  # type: ignore[union-attr]
    with pytest.raises(ProtocolError):
        decode_reply(_obs(obs=500), n_observations=189)


def test_every_example_in_the_protocol_document_is_valid() -> None:
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "protocol.md").read_text()
    blocks = re.findall(r"```json\n(.*?)```", doc, flags=re.S)
    kinds = []
    for block in blocks:
        frame = " ".join(block.split()).encode()
        body = json.loads(frame)
        message = (
            decode_request(frame)
            if body["type"] in ("hello", "reset", "act")
            else decode_reply(frame, n_observations=189)
        )
        kinds.append(message.type)
        assert json.loads(encode(message)) == body  # nothing lost or added by a round trip
    assert kinds == ["hello", "reset", "act", "welcome", "observation", "error"]


def test_the_documented_error_codes_are_exactly_the_implemented_ones() -> None:
    import re
    from pathlib import Path

    from qorl.realtime.protocol import ERROR_CODES

    doc = (Path(__file__).resolve().parents[2] / "docs" / "protocol.md").read_text()
    table = re.findall(r"^\| `([a-z_]+)` \|", doc.split("Codes:")[1], flags=re.M)
    assert tuple(table) == ERROR_CODES
    assert f"(version {PROTOCOL_VERSION})" in doc.splitlines()[0]
