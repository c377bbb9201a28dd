"""Where the run's channels go: a Foxglove WebSocket server, an MCAP file, or both.

Written with the official ``foxglove-sdk`` (the optional extra ``qorl[viz]``; the
package is imported only here, and a missing one is one line saying how to install
it). Each sink gets its own ``foxglove.Context`` holding the channels of
:mod:`qorl.realtime.channels`, so a message can go to the live clients without being
written twice into the file: the run's settings (``/qorl/run``) are recorded once,
and re-sent to the live clients whenever one subscribes to that topic (a client that
connects in the middle of a run still sees them).

The server speaks the Foxglove WebSocket protocol (subprotocol
``foxglove.websocket.v1``): it advertises the channels with their JSON schemas, and a
client subscribes and receives binary message-data frames. The SDK keeps a bounded
backlog per client (:data:`CLIENT_BACKLOG` messages; the oldest data message is
dropped when it is full), so a slow client costs the server memory that is bounded,
and never blocks the caller of ``log``.
"""

from __future__ import annotations

import base64
import math
import os
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from qorl.realtime.channels import CAMERA, RUN, SCENE, SCHEMAS, encode

#: How to install what this module needs.
INSTALL_HINT = "pip install 'qorl[viz]'"
#: Outgoing messages the server buffers per client (the SDK's backlog).
CLIENT_BACKLOG = 1024
#: The live view's default address: loopback only.
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


class MissingVizError(ImportError):
    """The optional packages behind the Foxglove view and MCAP files are not installed."""


def require_foxglove() -> Any:
    """The ``foxglove`` module; :class:`MissingVizError` (one line) if it is missing."""
    try:
        import foxglove
    except ImportError:
        raise MissingVizError(
            f"the Foxglove view and MCAP files need the optional package foxglove-sdk: "
            f"{INSTALL_HINT}"
        ) from None
    return foxglove


def parse_endpoint(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` (or ``":PORT"``, ``"HOST"``, ``""``: the defaults) -> ``(host,
    port)``; ValueError if bad."""
    host, sep, port_text = str(text).rpartition(":")
    if not sep:
        host, port_text = str(text), str(DEFAULT_PORT)
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"expected HOST:PORT, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"port must be in 0..65535, got {port} in {text!r}")
    return host, port


class _ChannelSet:
    """One ``foxglove.Context`` with every channel of the run."""

    def __init__(self, foxglove: Any) -> None:
        self.context = foxglove.Context()
        self.json = {
            topic: foxglove.Channel(topic, schema=schema, context=self.context)
            for topic, schema in SCHEMAS.items()
        }
        from foxglove.channels import CompressedImageChannel, SceneUpdateChannel

        self.scene = SceneUpdateChannel(SCENE, context=self.context)
        self.camera = CompressedImageChannel(CAMERA, context=self.context)

    def log(self, topic: str, data: bytes, log_time: int) -> None:
        self.json[topic].log(data, log_time=log_time)

    def close(self) -> None:
        for channel in self.json.values():
            channel.close()
        self.scene.close()
        self.camera.close()


class FoxgloveSinks:
    """The run's channels on a live server and/or in an MCAP file.

    Args:
        server: ``(host, port)`` of the WebSocket server (port 0: any free one), or None.
        mcap: path of an MCAP file to record into, or None. The file is written as
            ``PATH.part`` and renamed into place by :meth:`close`, so ``PATH`` only
            ever holds a finished file; an existing ``PATH`` is refused unless
            ``replace``.
        replace: allow :meth:`close` to replace an existing ``mcap`` file.
        name: the server's name shown by Foxglove.

    :meth:`log` and :meth:`log_scene` are called from one thread (the publisher's).
    """

    def __init__(
        self,
        *,
        server: tuple[str, int] | None = None,
        mcap: str | Path | None = None,
        replace: bool = False,
        name: str = "qorl learn",
    ) -> None:
        if server is None and mcap is None:
            raise ValueError("FoxgloveSinks needs a server address or an MCAP path")
        foxglove = require_foxglove()
        self._foxglove = foxglove
        self.path = None if mcap is None else Path(mcap)
        self._part: Path | None = None
        self.live: _ChannelSet | None = None
        self.record: _ChannelSet | None = None
        self.server: Any = None
        self.host: str | None = None
        self._writer: Any = None
        self._run: bytes | None = None
        self._lock = threading.Lock()
        self.subscriptions = 0
        try:
            if self.path is not None:
                if self.path.is_dir():
                    raise ValueError(f"{str(self.path)!r} is a directory; name an .mcap file")
                if self.path.exists() and not replace:
                    raise ValueError(f"{str(self.path)!r} exists; choose another file")
                if not self.path.parent.is_dir():
                    raise ValueError(f"the folder of {str(self.path)!r} does not exist")
                self._part = self.path.with_name(f".{self.path.name}.{os.getpid()}.part")
                self.record = _ChannelSet(foxglove)
                try:
                    self._writer = foxglove.open_mcap(
                        self._part, allow_overwrite=True, context=self.record.context
                    )
                except Exception as exc:  # the SDK's errors carry the OS reason
                    raise ValueError(f"cannot write {str(self.path)!r}: {exc}") from None
            if server is not None:
                host, port = server
                self.host = host
                self.live = _ChannelSet(foxglove)
                try:
                    self.server = foxglove.start_server(
                        name=name,
                        host=host,
                        port=port,
                        context=self.live.context,
                        server_listener=self._Listener(self),
                        message_backlog_size=CLIENT_BACKLOG,
                    )
                except Exception as exc:
                    raise ValueError(
                        f"cannot serve the Foxglove view on {host}:{port}: {exc}"
                    ) from None
        except BaseException:
            self.close(discard=True)
            raise

    class _Listener:
        """Re-send the run's settings to the live clients when one subscribes to them."""

        def __init__(self, sinks: FoxgloveSinks) -> None:
            self._sinks = sinks

        def on_subscribe(self, client: Any, channel: Any) -> None:
            sinks = self._sinks
            with sinks._lock:
                sinks.subscriptions += 1
                run, live = sinks._run, sinks.live
            if channel.topic == RUN and run is not None and live is not None:
                live.log(RUN, run, _now())

        def on_unsubscribe(self, client: Any, channel: Any) -> None:
            with self._sinks._lock:
                self._sinks.subscriptions -= 1

    @property
    def port(self) -> int | None:
        """The server's port (the one chosen if 0 was asked), None without a server."""
        return None if self.server is None else int(self.server.port)

    def log_run(self, message: Mapping[str, Any], log_time: int) -> None:
        """Publish ``/qorl/run`` (recorded once; re-sent to each new live subscriber)."""
        data = encode(message)
        with self._lock:
            self._run = data
        self.log(RUN, data, log_time)

    def log(self, topic: str, data: bytes, log_time: int) -> None:
        """Publish one JSON message (``data`` from :func:`qorl.realtime.channels.encode`)."""
        if self.live is not None:
            self.live.log(topic, data, log_time)
        if self.record is not None:
            self.record.log(topic, data, log_time)

    def log_scene(self, scene: Mapping[str, Any], log_time: int) -> None:
        """Publish a ``foxglove.SceneUpdate`` of the arena (see :func:`scene_update`)."""
        update = scene_update(scene, log_time)
        for channels in (self.live, self.record):
            if channels is not None:
                channels.scene.log(update, log_time=log_time)

    def log_image(self, image: Mapping[str, Any], log_time: int) -> None:
        """Publish a ``foxglove.CompressedImage`` from an ``extras`` image (base64)."""
        from foxglove.messages import CompressedImage

        message = CompressedImage(
            timestamp=_timestamp(log_time),
            frame_id="camera",
            data=base64.b64decode(image["data"]),
            format=str(image["format"]),
        )
        for channels in (self.live, self.record):
            if channels is not None:
                channels.camera.log(message, log_time=log_time)

    def close(self, *, discard: bool = False) -> None:
        """Stop the server and finish the MCAP file (renamed into place unless
        ``discard``: then the partial file is deleted). Idempotent."""
        if self.server is not None:
            try:
                self.server.stop()
            finally:
                self.server = None
        for channels in (self.live, self.record):
            if channels is not None:
                channels.close()
        self.live = None
        self.record = None
        writer, self._writer = self._writer, None
        part, self._part = self._part, None
        if writer is not None:
            try:
                writer.close()
            except Exception:
                discard = True
                raise
            finally:
                if part is not None and not discard and self.path is not None:
                    os.replace(part, self.path)
                elif part is not None:
                    part.unlink(missing_ok=True)
        elif part is not None:
            part.unlink(missing_ok=True)


def _now() -> int:
    return time.time_ns()


def _timestamp(log_time: int) -> Any:
    from foxglove.messages import Timestamp

    return Timestamp(sec=log_time // 1_000_000_000, nsec=log_time % 1_000_000_000)


def scene_update(scene: Mapping[str, Any], log_time: int) -> Any:
    """A ``foxglove.SceneUpdate`` (frame ``arena``, metres, z up) of an ``extras`` scene
    (:mod:`qorl.realtime.extras`): the floor, the obstacles as boxes, the cup, the robot
    as a disc with an arrow along its heading."""
    from foxglove.messages import (
        ArrowPrimitive,
        Color,
        CubePrimitive,
        CylinderPrimitive,
        Pose,
        Quaternion,
        SceneEntity,
        SceneUpdate,
        Vector3,
    )

    stamp = _timestamp(log_time)

    def pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> Any:
        return Pose(
            position=Vector3(x=x, y=y, z=z),
            orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
        )

    def box(x0: float, y0: float, x1: float, y1: float, h: float, colour: Any) -> Any:
        return CubePrimitive(
            pose=pose((x0 + x1) / 2, (y0 + y1) / 2, h / 2),
            size=Vector3(x=x1 - x0, y=y1 - y0, z=h),
            color=colour,
        )

    def disc(x: float, y: float, r: float, h: float, colour: Any) -> Any:
        return CylinderPrimitive(
            pose=pose(x, y, h / 2),
            size=Vector3(x=2 * r, y=2 * r, z=h),
            bottom_scale=1.0,
            top_scale=1.0,
            color=colour,
        )

    width, height = (float(v) for v in scene["arena"])
    x, y, heading, radius = (float(v) for v in scene["robot"])
    grey = Color(r=0.35, g=0.35, b=0.4, a=1.0)
    cubes = [box(0.0, 0.0, width, height, 0.005, Color(r=0.92, g=0.92, b=0.9, a=1.0))]
    for x0, y0, x1, y1 in scene.get("obstacles", ()):
        cubes.append(box(float(x0), float(y0), float(x1), float(y1), 0.4, grey))
    cup = scene.get("cup")
    red = Color(r=0.9, g=0.1, b=0.1, a=1.0)
    cups = [] if cup is None else [disc(float(cup[0]), float(cup[1]), float(cup[2]), 0.1, red)]
    arrow = ArrowPrimitive(
        pose=pose(x, y, 0.16, heading),
        shaft_length=1.2 * radius,
        shaft_diameter=0.25 * radius,
        head_length=0.5 * radius,
        head_diameter=0.6 * radius,
        color=Color(r=1.0, g=1.0, b=1.0, a=1.0),
    )
    return SceneUpdate(
        entities=[
            SceneEntity(timestamp=stamp, frame_id="arena", id="arena", cubes=cubes, cylinders=cups),
            SceneEntity(
                timestamp=stamp,
                frame_id="arena",
                id="robot",
                cylinders=[disc(x, y, radius, 0.15, Color(r=0.1, g=0.4, b=0.9, a=1.0))],
                arrows=[arrow],
            ),
        ]
    )
