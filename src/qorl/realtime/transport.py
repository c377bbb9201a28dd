"""The ZeroMQ sockets of the robot link: size limits, CURVE keys, open addresses.

Both ends of the link open their socket here (:func:`open_socket`), so both get the
same limits (no lingering on close, frames above
:data:`~qorl.realtime.protocol.MAX_TRANSPORT_BYTES` dropped by ZeroMQ before they are
read) and the same security.

Security is ZeroMQ's CURVE mechanism (RFC 26, CurveZMQ: Curve25519 key exchange,
every frame encrypted and authenticated) with ZAP authentication as ``zmq.auth`` does
it. ``qorl robot keys DIR`` (:func:`make_keys`) writes two folders, one per machine::

    DIR/robot/robot.key_secret        the robot's key pair (stays on the robot)
    DIR/robot/allowed/learner.key     public keys of the learners it accepts
    DIR/learner/learner.key_secret    the learner's key pair (stays on the learner)
    DIR/learner/robot.key             the robot's public key: who the learner talks to

The robot (``serve-sim --keys DIR/robot``) completes a handshake only with a learner
whose public key is a ``*.key`` file in ``allowed/`` (checked by a
``ThreadAuthenticator``); every other peer is dropped by ZeroMQ before any message of
it reaches the server, so it can neither act, reset nor read the run's state in
``welcome``. The learner (``learn --keys DIR/learner``) completes a handshake only with
the holder of the robot's secret key, so a process that takes the robot's port after a
crash cannot pass for the robot, whatever boot id it claims.

Without keys the link is open, which is allowed only on a loopback address (the
simulator and the tests, one machine): :func:`require_keys_off_loopback` refuses a
keyless endpoint anywhere else, wildcards (``tcp://*:P``, ``tcp://0.0.0.0:P``)
included.
"""

from __future__ import annotations

import ipaddress
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zmq

from qorl.realtime.protocol import MAX_TRANSPORT_BYTES

#: Name of the robot's key pair in its folder (``robot.key`` / ``robot.key_secret``).
ROBOT_KEY = "robot"
#: Name of the learner's key pair in its folder.
LEARNER_KEY = "learner"
#: The robot folder's sub-folder of allowed learner public keys.
ALLOWED = "allowed"
#: A CURVE certificate file is a few hundred bytes; anything larger is not one.
_MAX_KEY_FILE = 4096


@dataclass(frozen=True)
class RobotKeys:
    """The robot's side: its key pair and the folder of allowed learner public keys."""

    public: bytes
    secret: bytes
    allowed: Path


@dataclass(frozen=True)
class LearnerKeys:
    """The learner's side: its key pair and the robot's public key."""

    public: bytes
    secret: bytes
    robot_public: bytes


def is_loopback(endpoint: str) -> bool:
    """Whether ``endpoint`` stays on this machine: ``ipc://``/``inproc://``, or TCP on
    127.0.0.0/8, ``::1`` or ``localhost``. Wildcards (``*``, ``0.0.0.0``, ``::``)
    and every other host are not."""
    scheme, _, rest = endpoint.partition("://")
    if scheme in ("ipc", "inproc"):
        return True
    if scheme != "tcp":
        return False
    host = rest.rpartition(":")[0]
    if ";" in host:  # tcp://SOURCE;HOST:PORT: the part after ';' is where it goes
        host = host.rpartition(";")[2]
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def require_keys_off_loopback(endpoint: str, keys: object, role: str) -> None:
    """ValueError (one line saying how to make keys) if ``endpoint`` is not loopback
    and ``keys`` is None."""
    if keys is None and not is_loopback(endpoint):
        raise ValueError(
            f"{role} {endpoint!r} is not a loopback address, and the robot link is "
            "authenticated and encrypted only with keys: make them with "
            "'qorl robot keys DIR', then pass --keys DIR/robot to the robot and "
            "--keys DIR/learner to the learner (or use tcp://127.0.0.1:PORT on one machine)"
        )


def _load(path: Path, *, secret: bool) -> tuple[bytes, bytes | None]:
    import zmq.auth

    what = "secret key" if secret else "public key"
    try:
        info = path.stat()
    except OSError as exc:
        raise ValueError(
            f"{what} {str(path)!r} cannot be read ({exc.strerror}); make keys with "
            "'qorl robot keys DIR'"
        ) from None
    if not path.is_file() or info.st_size > _MAX_KEY_FILE:
        raise ValueError(f"{what} {str(path)!r} is not a CURVE certificate file")
    try:
        public, secret_key = zmq.auth.load_certificate(path)
    except (OSError, ValueError, IndexError) as exc:
        raise ValueError(f"{what} {str(path)!r} is not a CURVE certificate: {exc}") from None
    if secret and not secret_key:
        raise ValueError(f"{str(path)!r} holds no secret key")
    return public, secret_key


def load_robot_keys(folder: str | Path) -> RobotKeys:
    """The robot's keys from a folder written by :func:`make_keys` (``DIR/robot``)."""
    folder = Path(folder)
    public, secret = _load(folder / f"{ROBOT_KEY}.key_secret", secret=True)
    allowed = folder / ALLOWED
    if not allowed.is_dir() or not any(allowed.glob("*.key")):
        raise ValueError(
            f"{str(allowed)!r} holds no learner public key (*.key): no learner could connect"
        )
    for key in sorted(allowed.glob("*.key")):
        _load(key, secret=False)
    assert secret is not None
    return RobotKeys(public=public, secret=secret, allowed=allowed)


def load_learner_keys(folder: str | Path) -> LearnerKeys:
    """The learner's keys from a folder written by :func:`make_keys` (``DIR/learner``)."""
    folder = Path(folder)
    public, secret = _load(folder / f"{LEARNER_KEY}.key_secret", secret=True)
    robot_public, _ = _load(folder / f"{ROBOT_KEY}.key", secret=False)
    assert secret is not None
    return LearnerKeys(public=public, secret=secret, robot_public=robot_public)


def make_keys(folder: str | Path) -> tuple[Path, Path]:
    """Write a robot and a learner key pair into ``folder`` (see the module docstring);
    return ``(robot folder, learner folder)``. Refuses to overwrite existing keys.
    Secret key files are readable by their owner only."""
    import zmq.auth

    folder = Path(folder)
    robot_dir, learner_dir = folder / "robot", folder / "learner"
    for existing in (robot_dir, learner_dir):
        if existing.exists():
            raise ValueError(
                f"{str(existing)!r} exists already; keys are never overwritten (choose "
                "another folder, or delete the old keys first)"
            )
    try:
        (robot_dir / ALLOWED).mkdir(parents=True)
        learner_dir.mkdir(parents=True)
        robot_pub, robot_sec = zmq.auth.create_certificates(robot_dir, ROBOT_KEY)
        learner_pub, learner_sec = zmq.auth.create_certificates(learner_dir, LEARNER_KEY)
        for secret in (robot_sec, learner_sec):
            os.chmod(secret, 0o600)
        os.replace(learner_pub, robot_dir / ALLOWED / Path(learner_pub).name)
        os.replace(robot_pub, learner_dir / Path(robot_pub).name)
    except OSError as exc:
        raise ValueError(f"cannot write keys into {str(folder)!r}: {exc.strerror}") from None
    return robot_dir, learner_dir


def open_socket(
    context: zmq.Context[Any],
    kind: int,
    endpoint: str,
    *,
    bind: bool,
    robot_keys: RobotKeys | None = None,
    learner_keys: LearnerKeys | None = None,
) -> zmq.Socket[Any]:
    """A socket of the link, bound or connected to ``endpoint``; ValueError if that fails.

    With ``robot_keys`` the socket is a CURVE server (the caller runs the
    authenticator); with ``learner_keys`` a CURVE client of that robot key."""
    sock = context.socket(kind)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.MAXMSGSIZE, MAX_TRANSPORT_BYTES)
    if robot_keys is not None:
        sock.curve_secretkey = robot_keys.secret
        sock.curve_publickey = robot_keys.public
        sock.curve_server = True
    if learner_keys is not None:
        sock.curve_secretkey = learner_keys.secret
        sock.curve_publickey = learner_keys.public
        sock.curve_serverkey = learner_keys.robot_public
    try:
        if bind:
            sock.bind(endpoint)
        else:
            sock.connect(endpoint)
    except zmq.ZMQError as exc:
        sock.close()
        what = "bind robot server to" if bind else "connect to robot address"
        raise ValueError(f"cannot {what} {endpoint!r}: {exc}") from None
    return sock
