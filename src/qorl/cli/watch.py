"""`qorl watch`: watch an agent learn CupFinder live (pygame window or GIF).

Trains an agent on CupFinder and shows the robot, its sensors and camera frame while it
learns: --display window shows every step in a pygame window (pip install pygame), gif
writes every --every-th frame to an animated GIF (headless-safe), auto uses the window
when pygame can open one, else the GIF. Each finished episode prints one line.

Usage::

    qorl watch [--method ps+de+tr] [--interactions 2000] [--seed 0]
               [--display auto|window|gif] [--output watch.gif] [--every 4]

The GIF is streamed to disk frame by frame (:class:`GifStream`: constant memory,
whatever the number of frames, at most :data:`MAX_GIF_FRAMES`); its path is checked
before training starts and announced, and it is written to a temporary file renamed
into place when it is complete: an interrupted ``watch`` still keeps the frames it has,
and never leaves a truncated GIF.
"""

from __future__ import annotations

import argparse
import io
import os
import struct
import sys
import uuid
from pathlib import Path
from typing import IO, Any

from qorl.cli._common import CliError, Subparsers, add_command, require_at_least

MAX_GIF_FRAMES = 600


def register(sub: Subparsers) -> None:
    """Add the ``watch`` parser to ``sub``."""
    parser = add_command(sub, run)
    parser.add_argument(
        "--method",
        default="ps+de+tr",
        help="q, dyna, ps, ps+de or ps+de+tr (default %(default)s)",
    )
    parser.add_argument(
        "--interactions",
        type=int,
        default=2000,
        help="real interactions to train for (default %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the agent and the layouts (default %(default)s)",
    )
    parser.add_argument(
        "--max-updates", type=int, default=2000, help="value updates per step (default %(default)s)"
    )
    parser.add_argument(
        "--display",
        choices=("auto", "window", "gif"),
        default="auto",
        help="a pygame window, a GIF file, or auto: the window if one can open, else the "
        "GIF (default %(default)s)",
    )
    parser.add_argument(
        "--output",
        default="watch.gif",
        help="GIF file written by the gif display (default %(default)s, in the current folder)",
    )
    parser.add_argument(
        "--every",
        type=int,
        default=4,
        help=f"keep every n-th frame in the GIF, at most {MAX_GIF_FRAMES} (default %(default)s)",
    )


def _pygame_window_available() -> bool:
    if os.environ.get("SDL_VIDEODRIVER") == "dummy":
        return False
    try:
        import pygame  # noqa: F401
    except ImportError:
        return False
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.name == "nt")


def _check_output(text: str) -> Path:
    """The GIF path, if a GIF can be written there (else a one-line CliError)."""
    if not str(text).strip():
        raise CliError("--output must name a .gif file, got ''")
    path = Path(text)
    if path.is_dir():
        raise CliError(f"--output {text!r} is a directory; name a .gif file in it")
    if path.suffix.lower() != ".gif":
        raise CliError(f"--output {text!r} must end in .gif")
    folder = path.resolve().parent
    if not folder.is_dir():
        raise CliError(f"--output {text!r}: directory {str(folder)!r} does not exist")
    probe = folder / f".qorl-write-test-{uuid.uuid4().hex}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise CliError(
            f"--output {text!r}: cannot write in {str(folder)!r} ({exc.strerror or exc})"
        ) from None
    return path


class GifStream:
    """An animated GIF written one frame at a time (constant memory).

    Pillow's multi-frame writer holds every frame until the end; here each frame is
    encoded alone by Pillow (palette + LZW) and its image block is appended to the file
    with its palette as the frame's local colour table, after a graphic control
    extension carrying the delay. ``close()`` adds the trailer and renames the
    temporary file to ``path``; ``discard()`` deletes it.
    """

    def __init__(self, path: Path, *, delay_ms: int = 120) -> None:
        self.path = path
        self.tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        self.delay = max(0, delay_ms // 10)
        self.frames = 0
        self._fh: IO[bytes] | None = open(self.tmp, "wb")

    def add(self, rgb: Any) -> None:
        """Append one RGB frame (H, W, 3 uint8)."""
        from PIL import Image

        assert self._fh is not None
        image = Image.fromarray(rgb).quantize(256, Image.Quantize.FASTOCTREE)
        buf = io.BytesIO()
        image.save(buf, format="GIF")
        data = buf.getvalue()
        width, height, packed = struct.unpack_from("<HHB", data, 6)
        pos = 13
        table = b""
        if packed & 0x80:
            size = 3 * (2 ** ((packed & 0x07) + 1))
            table, pos = data[pos : pos + size], pos + size
        while data[pos] == 0x21:  # skip Pillow's own extensions
            pos += 2
            while data[pos]:
                pos += data[pos] + 1
            pos += 1
        assert data[pos] == 0x2C, "Pillow wrote no image block"
        left, top, w, h, local = struct.unpack_from("<HHHHB", data, pos + 1)
        body = data[pos + 10 : data.rindex(b"\x3b")]
        if self.frames == 0:
            self._fh.write(b"GIF89a" + struct.pack("<HHBBB", width, height, 0, 0, 0))
            self._fh.write(b"\x21\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00")  # loop forever
        self._fh.write(b"\x21\xf9\x04\x04" + struct.pack("<H", self.delay) + b"\x00\x00")
        if table and not local & 0x80:  # the global table becomes this frame's local one
            local = (local & 0x40) | 0x80 | (packed & 0x07)  # keep the interlace bit
            body = table + body
        self._fh.write(b"\x2c" + struct.pack("<HHHHB", left, top, w, h, local) + body)
        self.frames += 1

    def close(self) -> None:
        """Finish the file and move it into place."""
        if self._fh is None:
            return
        self._fh.write(b"\x3b")
        self._fh.close()
        self._fh = None
        os.replace(self.tmp, self.path)

    def discard(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        self.tmp.unlink(missing_ok=True)


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import qorl.envs  # noqa: F401  (registers the env)
    from qorl.agents.registry import canonical_method, make_agent
    from qorl.envs.cupfinder.codec import task_spec
    from qorl.experiments.config import paper_agent_kwargs
    from qorl.training import EpisodeRecord, train

    require_at_least("--interactions", args.interactions, 1)
    require_at_least("--every", args.every, 1)
    require_at_least("--seed", args.seed, 0)
    method = canonical_method(args.method)
    display = args.display
    if display == "auto":
        display = "window" if _pygame_window_available() else "gif"
    elif display == "window" and not _pygame_window_available():
        raise CliError("--display window needs pygame and a display (pip install pygame)")
    if display == "gif":  # fail before training, not after it
        if args.interactions < args.every:
            raise CliError(
                f"--interactions {args.interactions} is below --every {args.every}: "
                f"the GIF would have no frames"
            )
        _check_output(args.output)
    # the paper's task with the paper experiment's settings (docs/defaults.md: on this
    # partially observable task they do better than the library's defaults)
    extra: dict[str, Any] = paper_agent_kwargs(method)
    task = task_spec()
    if method == "ps+de+tr":
        extra["potential"] = task.potential
    agent = make_agent(method, task.n_observations, task.n_actions, seed=args.seed, **extra)
    env = gym.make("qorl/CupFinder-v0", render_mode="human" if display == "window" else "rgb_array")
    gif = GifStream(Path(args.output)) if display == "gif" else None

    def on_step(t: int) -> None:
        if gif is not None and t % args.every == 0 and gif.frames < MAX_GIF_FRAMES:
            gif.add(env.render())

    def on_episode(record: EpisodeRecord) -> None:
        end = "cup" if record.terminated else "time limit"
        print(
            f"episode {record.episode:4d}: {record.actions:4d} actions ({end}), "
            f"reward {record.total_reward:+.0f}, interactions {record.interactions}, "
            f"value updates {record.value_updates}",
            flush=True,
        )

    print(f"watching {method} learn CupFinder for {args.interactions} interactions ({display})")
    if display == "gif":
        kept = min(MAX_GIF_FRAMES, args.interactions // args.every)
        print(f"the GIF ({kept} frames, every {args.every}th step) goes to {args.output}")
    interrupted = False
    try:
        train(
            agent,
            env,
            interactions=args.interactions,
            max_updates_per_step=args.max_updates,
            seed=args.seed,
            on_step=on_step,
            on_episode=on_episode,
        )
    except KeyboardInterrupt:
        interrupted = True
    except BaseException:
        if gif is not None:
            gif.discard()
        raise
    finally:
        env.close()
    if gif is not None:
        if gif.frames == 0:
            gif.discard()
        else:
            try:
                gif.close()
            except OSError as exc:
                gif.discard()
                raise CliError(f"cannot write {args.output!r} ({exc.strerror or exc})") from None
            size = Path(args.output).stat().st_size / 1e6
            print(f"wrote {gif.frames} frames ({size:.1f} MB) to {args.output}")
    if interrupted:
        print("qorl watch: interrupted", file=sys.stderr)
        return 130
    return 0
