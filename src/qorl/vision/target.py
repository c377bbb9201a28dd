"""What the robust detector knows about one target: colour, shape rules, size per row.

A :class:`VisionTarget` is what ``qorl vision calibrate`` learns from marked sample
frames and writes to a small JSON file (:func:`write_target`, :func:`read_target`);
``qorl learn``, ``qorl robot serve-sim --perception camera`` and
``examples/robot_template.py`` take such a file with ``--target FILE``.

**Size per image row** (:class:`SizeModel`). A level pinhole camera at height ``h``
above a flat floor (focal length ``f`` pixels, horizon at row ``v0``) sees a floor
point at depth ``Z`` in row ``v = v0 + f h / Z``. An upright target of width ``w``
standing on the floor at that depth is ``f w / Z = (w / h) (v - v0)`` pixels wide: in
image-height units, with ``y = v / H``,

    width / H = (w / h) * (y_bottom - y0),

independent of the focal length. A blob whose bottom row is ``y_bottom`` can be the
target only if its width is near this value (``size_min``..``size_max`` times it), and
only if its bottom lies below the horizon. ``width_per_row`` is ``w / h``;
CupFinder's camera gives ``2 * 0.05 / 0.30 = 1/3`` and ``y0 = 5 / 120``
(``qorl.envs.cupfinder.camera.vision_target``); a real robot's comes from marked frames
at several distances (``qorl vision calibrate --size``).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from qorl.vision.colour import YELLOW, ColourRange

#: The ``format`` field of a target file.
TARGET_FORMAT = "qorl-vision-target"
#: The version of the target file's layout; files of a later version are refused.
TARGET_VERSION = 1


def _fraction(name: str, value: object, *, low: float = 0.0, high: float = 1.0) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not (math.isfinite(number) and low <= number <= high):
        raise ValueError(f"{name} must be in [{low:g}, {high:g}], got {value!r}")
    return number


@dataclass(frozen=True)
class SizeModel:
    """The target's width per image row: ``width / H = width_per_row * (y_bottom - horizon)``."""

    horizon: float
    """Row of the horizon as a fraction of the image height (0 = top edge; may be < 0 or
    > 1 for a tilted camera whose horizon is out of the frame)."""
    width_per_row: float
    """Target width over camera height (``w / h``): its pixel width per row below the
    horizon, in image-height units."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "horizon", _fraction("horizon", self.horizon, low=-2, high=2))
        width = _fraction("width_per_row", self.width_per_row, low=0, high=100)
        if width <= 0:
            raise ValueError(f"width_per_row must be > 0, got {self.width_per_row!r}")
        object.__setattr__(self, "width_per_row", width)


@dataclass(frozen=True)
class DetectionRules:
    """Which blobs of target colour can be the target (:mod:`qorl.vision.robust`).

    Every default is a measurement of ``bench/vision.py --split tuning``
    (docs/benchmarks.md, "Vision on photographs"), chosen by the rule written there
    before measuring: each bound is the 1st or 99th percentile of the true targets'
    values (394 composites onto the tuning photographs covering >= 0.1 % of the frame,
    and 307 of CupFinder's rendered frames), rounded outward to 0.05.
    """

    min_fill: float = 0.50
    """Lowest ``area / bounding-box area``: a cup is one filled blob; textures, print and
    wedges are sparser (1st percentile of the true targets: 0.536)."""
    aspect_min: float = 0.60
    """Lowest ``width / height`` of a blob that touches no image edge (1st percentile
    0.628: an upright cup, also one partly hidden behind an obstacle's edge)."""
    aspect_max: float = 1.20
    """Highest ``width / height`` of such a blob (99th percentile 1.200)."""
    size_min: float = 0.80
    """Lowest ``width / expected width`` (:class:`SizeModel`; 1st percentile 0.800)."""
    size_max: float = 1.25
    """Highest ``width / expected width`` (99th percentile 1.227: the blob's edge pixels
    and the top face's rim)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _fraction(f.name, getattr(self, f.name), high=100))
        if self.min_fill > 1:
            raise ValueError(f"min_fill must be in [0, 1], got {self.min_fill!r}")
        if not self.aspect_min <= self.aspect_max:
            raise ValueError(
                f"aspect_min {self.aspect_min} must not exceed aspect_max {self.aspect_max}"
            )
        if not self.size_min <= self.size_max:
            raise ValueError(f"size_min {self.size_min} must not exceed size_max {self.size_max}")


@dataclass(frozen=True)
class VisionTarget:
    """A target for the robust detector: its colour range, shape rules and (optional) size."""

    colour: ColourRange = YELLOW
    rules: DetectionRules = field(default_factory=DetectionRules)
    size: SizeModel | None = None
    """The size per image row; None: no size or position rule."""
    samples: dict[str, Any] = field(default_factory=dict)
    """What calibration saw (frames, target pixels, background cover); informative."""

    def __post_init__(self) -> None:
        if not isinstance(self.colour, ColourRange):
            raise ValueError(f"colour must be a ColourRange, got {type(self.colour).__name__}")
        if not isinstance(self.rules, DetectionRules):
            raise ValueError(f"rules must be a DetectionRules, got {type(self.rules).__name__}")
        if self.size is not None and not isinstance(self.size, SizeModel):
            raise ValueError(f"size must be a SizeModel or None, got {type(self.size).__name__}")

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (see :func:`write_target`)."""
        return {
            "format": TARGET_FORMAT,
            "version": TARGET_VERSION,
            "colour": asdict(self.colour),
            "rules": asdict(self.rules),
            "size": None if self.size is None else asdict(self.size),
            "samples": dict(self.samples),
        }

    @classmethod
    def from_dict(cls, data: object) -> VisionTarget:
        """Read the JSON form; ValueError naming the first bad field."""
        if not isinstance(data, dict) or data.get("format") != TARGET_FORMAT:
            raise ValueError(f'not a qorl vision target (no "format": "{TARGET_FORMAT}")')
        version = data.get("version")
        if isinstance(version, bool) or not isinstance(version, int) or version < 1:
            raise ValueError(f"target version must be a positive int, got {version!r}")
        if version > TARGET_VERSION:
            raise ValueError(
                f"target version {version} is newer than this qorl reads ({TARGET_VERSION})"
            )

        def section(name: str, kind: type[Any], required: bool) -> Any:
            value = data.get(name)
            if value is None and not required:
                return None
            if not isinstance(value, dict):
                raise ValueError(f"target {name!r} must be an object, got {value!r}")
            known = {f.name for f in fields(kind)}
            unknown = sorted(set(value) - known)
            if unknown:
                raise ValueError(f"target {name!r} has unknown field {unknown[0]!r}")
            try:
                return kind(**value)
            except TypeError as exc:  # a missing field
                raise ValueError(f"target {name!r}: {exc}") from None

        samples = data.get("samples", {})
        if not isinstance(samples, dict):
            raise ValueError(f"target 'samples' must be an object, got {samples!r}")
        return cls(
            colour=section("colour", ColourRange, True),
            rules=section("rules", DetectionRules, True),
            size=section("size", SizeModel, False),
            samples=samples,
        )


def write_target(path: str | os.PathLike[str], target: VisionTarget) -> None:
    """Write ``target`` as JSON to ``path`` atomically (a temporary file, then a rename)."""
    path = Path(path)
    text = json.dumps(target.to_dict(), indent=2) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def read_target(path: str | os.PathLike[str]) -> VisionTarget:
    """Read a target file; ValueError (one line, naming the file) if it is unusable."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ValueError(f"cannot read target file {str(path)!r}: {reason}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"target file {str(path)!r} is not JSON: {exc}") from None
    try:
        return VisionTarget.from_dict(data)
    except ValueError as exc:
        raise ValueError(f"target file {str(path)!r}: {exc}") from None
