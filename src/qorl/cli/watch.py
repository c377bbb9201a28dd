"""`qorl watch`: watch an agent learn CupFinder live.

    qorl watch [--method ps+de+tr] [--interactions 2000] [--seed 0]
               [--display auto|window|gif] [--output watch.gif] [--every 4]

``window`` shows every step in a pygame window (``pip install pygame``); ``gif`` writes
every ``--every``-th frame to an animated GIF (headless-safe); ``auto`` uses the window
when pygame can open one, else the GIF. Each finished episode prints one line.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from qorl.cli import CliError

MAX_GIF_FRAMES = 600


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the ``watch`` parser to ``sub``."""
    parser = sub.add_parser(
        "watch",
        help="watch an agent learn CupFinder live (pygame window or GIF)",
        description="Train an agent on CupFinder and show the robot, its sensors and camera "
        "frame while it learns.",
    )
    parser.add_argument("--method", default="ps+de+tr", help="q, dyna, ps, ps+de or ps+de+tr")
    parser.add_argument(
        "--interactions", type=int, default=2000, help="real interactions to train for"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the agent and the layouts")
    parser.add_argument("--max-updates", type=int, default=2000, help="value updates per step")
    parser.add_argument("--display", choices=("auto", "window", "gif"), default="auto")
    parser.add_argument("--output", default="watch.gif", help="GIF path (gif display)")
    parser.add_argument("--every", type=int, default=4, help="keep every n-th frame in the GIF")
    parser.set_defaults(func=run)


def _pygame_window_available() -> bool:
    if os.environ.get("SDL_VIDEODRIVER") == "dummy":
        return False
    try:
        import pygame  # noqa: F401
    except ImportError:
        return False
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.name == "nt")


def run(args: argparse.Namespace) -> int:
    import gymnasium as gym

    import qorl.envs  # noqa: F401  (registers the env)
    from qorl.agents.registry import canonical_method, make_agent
    from qorl.envs.cupfinder import N_ACTIONS, N_STATES, potential_table
    from qorl.training import EpisodeRecord, train

    if args.interactions < 1:
        raise CliError(f"--interactions must be at least 1, got {args.interactions}")
    if args.every < 1:
        raise CliError(f"--every must be at least 1, got {args.every}")
    if args.seed < 0:
        raise CliError(f"--seed must be non-negative, got {args.seed}")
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
        folder = Path(args.output).resolve().parent
        if not folder.is_dir():
            raise CliError(f"--output {args.output!r}: directory {str(folder)!r} does not exist")
    extra: dict[str, Any] = {"potential": potential_table()} if method == "ps+de+tr" else {}
    agent = make_agent(method, N_STATES, N_ACTIONS, seed=args.seed, **extra)
    env = gym.make("qorl/CupFinder-v0", render_mode="human" if display == "window" else "rgb_array")
    frames: list[Any] = []

    def on_step(t: int) -> None:
        if display == "gif" and t % args.every == 0 and len(frames) < MAX_GIF_FRAMES:
            frames.append(env.render())

    def on_episode(record: EpisodeRecord) -> None:
        end = "cup" if record.terminated else "time limit"
        print(
            f"episode {record.episode:4d}: {record.actions:4d} actions ({end}), "
            f"reward {record.total_reward:+.0f}, interactions {record.interactions}, "
            f"value updates {record.value_updates}",
            flush=True,
        )

    print(f"watching {method} learn CupFinder for {args.interactions} interactions ({display})")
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
    finally:
        env.close()
    if display == "gif":
        from PIL import Image

        images = [Image.fromarray(frame) for frame in frames]
        images[0].save(args.output, save_all=True, append_images=images[1:], duration=120, loop=0)
        print(f"wrote {len(images)} frames to {args.output}")
    return 0
