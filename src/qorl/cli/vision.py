"""`qorl vision`: the colour-vision pipeline (calibrate a target).

Tools for the robot's colour-vision pipeline: calibrate learns a target's colour (and
size) from marked sample frames.

Example::

    qorl vision calibrate f1.png f2.png f3.png --mask m1.png m2.png m3.png --out cup.json
    qorl vision calibrate f1.png --box 40,60,18,22 --out cup.json
    qorl vision calibrate near.png mid.png far.png --mask ... --size --out cup.json

A mask is an image of the frame's size, nonzero on the target. A box ``x,y,w,h`` (one
for all frames, or one per frame) marks the pixels inside it whose colours are rarer
outside (:func:`qorl.vision.box_mask`). ``--size`` also learns the target's width per
image row from frames taken at several distances (or at one, with ``--horizon``).
The file goes to ``qorl learn``, ``qorl robot serve-sim --perception camera`` and
``examples/robot_template.py`` as ``--target FILE``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from qorl.cli._common import CliError, Subparsers, add_command, command_group


def register(sub: Subparsers) -> None:
    """Add ``qorl vision`` (with its ``calibrate`` sub-command) to ``sub``."""
    cal = add_command(command_group(sub, __name__), run)
    cal.add_argument("frames", nargs="+", type=Path, metavar="FRAME", help="sample frames")
    marks = cal.add_mutually_exclusive_group(required=True)
    marks.add_argument(
        "--mask",
        nargs="+",
        type=Path,
        metavar="MASK",
        help="one mask image per frame, nonzero on the target",
    )
    marks.add_argument(
        "--box",
        action="append",
        metavar="X,Y,W,H",
        help="the target's box in pixels: once for all frames, or once per frame",
    )
    cal.add_argument(
        "--size",
        action="store_true",
        help="also learn the target's width per image row (frames at several distances)",
    )
    cal.add_argument(
        "--horizon",
        type=float,
        default=None,
        help="the horizon's row as a fraction of the image height, if known (implies --size)",
    )
    cal.add_argument("--out", required=True, type=Path, metavar="FILE", help="target file")


def read_image(path: Path, *, grey: bool = False) -> np.ndarray:
    """An image file as RGB ``uint8`` (H, W, 3), or grey (H, W); CliError if unreadable."""
    import cv2

    if not path.is_file():
        raise CliError(f"cannot read image {str(path)!r}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR)
    if image is None:
        raise CliError(f"cannot read image {str(path)!r}: not an image OpenCV can decode")
    if grey:
        return np.asarray(image, dtype=np.uint8)
    return np.ascontiguousarray(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))


def _parse_box(text: str) -> tuple[int, int, int, int]:
    parts = text.split(",")
    try:
        values = tuple(int(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 4:
        raise CliError(f"--box must be x,y,w,h (four integers), got {text!r}")
    return values  # type: ignore[return-value]


def run(args: argparse.Namespace) -> int:
    """`qorl vision calibrate`: learn a target's colour range (and size) from marked sample frames.

    Learns a target's HSV colour range (robust quantiles of the marked pixels, checked
    against the unmarked ones) and optionally its width per image row, from sample frames
    in which the target is marked; writes it as JSON.
    """
    from qorl.vision import box_mask, calibrate, write_target

    frames = [read_image(p) for p in args.frames]
    if args.mask is not None:
        if len(args.mask) != len(frames):
            raise CliError(f"got {len(frames)} frames but {len(args.mask)} masks")
        masks = [read_image(p, grey=True) for p in args.mask]
        for frame_path, mask_path, frame, mask in zip(
            args.frames, args.mask, frames, masks, strict=True
        ):
            if mask.shape != frame.shape[:2]:
                raise CliError(
                    f"mask {str(mask_path)!r} is {mask.shape[1]}x{mask.shape[0]}, its frame "
                    f"{str(frame_path)!r} {frame.shape[1]}x{frame.shape[0]}"
                )
    else:
        boxes = [_parse_box(b) for b in args.box]
        if len(boxes) not in (1, len(frames)):
            raise CliError(f"give one --box for all frames or one per frame ({len(frames)})")
        boxes = boxes * len(frames) if len(boxes) == 1 else boxes
        masks = []
        for path, frame, box in zip(args.frames, frames, boxes, strict=True):
            try:
                masks.append(box_mask(frame, box))
            except ValueError as exc:
                raise CliError(f"{str(path)!r}: {exc}") from None
    if args.out.parent and not args.out.parent.is_dir():
        raise CliError(f"--out: directory {str(args.out.parent)!r} does not exist")
    try:
        target = calibrate(frames, masks, size=args.size, horizon=args.horizon)
    except ValueError as exc:
        message = str(exc)
        if message.startswith("frame "):  # name the file, not the index
            index, _, rest = message[len("frame ") :].partition(": ")
            if index.isdigit() and int(index) < len(args.frames):
                message = f"{str(args.frames[int(index)])!r}: {rest}"
        raise CliError(message) from None
    write_target(args.out, target)
    c = target.colour
    size = (
        ""
        if target.size is None
        else f"; width per row {target.size.width_per_row:.3f}, horizon {target.size.horizon:.3f}"
    )
    print(
        f"{args.out}: hue {c.hue_min}..{c.hue_max}, sat >= {c.sat_min}, val >= {c.val_min} "
        f"({target.samples['target_in_range']:.0%} of {target.samples['target_pixels']} target "
        f"pixels, {target.samples['background_cover']:.1%} of the background){size}",
        file=sys.stdout,
    )
    return 0
