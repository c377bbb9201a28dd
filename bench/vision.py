"""Target detection on real photographs (false positives, composited targets); never a test.

    python bench/vision.py [--split test|tuning] [--figure docs/img/vision_bench.png]

Needs the ``vision-bench`` extra (scikit-image, for its photographs); matplotlib's
sample photographs are used too. Every photograph is cut into robot-camera frames of
160 x 120 (the whole photograph centre-cropped to 4:3, its four quadrants, its centre
half), each under three lightings (gain 0.7, 1.0, 1.3).

(a) **False positives**: the frames as they are (no photograph holds a target of
these colours; skimage's ``colorwheel`` holds every hue, and is kept).

(b) **Composited targets**: a cup rendered as CupFinder's camera sees one (level
camera 0.30 m high, 60 deg field of view, horizon at row 5; cylinder of radius 0.05 m
and height 0.10 m with Lambert shading and its lit top face, drawn at 4x resolution
and area-averaged down, so its edges blend into the photograph) at a random
distance (0.3..3.0 m, so its size follows its row) and column, in one of six
colours, then the whole frame under random lighting (gain 0.55..1.35, a colour cast
of 0.85..1.15 per channel) and camera noise (sigma 0..8). Found = a detection whose
centroid lies in the cup's box; right cell = the grid cell of the cup's centroid.

Detectors, side by side: the paper's fixed yellow range (:func:`qorl.vision.
detect_target`), the calibrated range with the paper's cluster rule (``detect_target``
with the calibrated colour), and the robust detector (:func:`qorl.vision.
detect_robust` with the calibrated target). Each colour is calibrated
(:func:`qorl.vision.calibrate` with ``size=True``) from 8 composites onto the
*tuning* photographs, marked by their exact masks.

**Split** (fixed before measuring): *test* = the ten photographs named in the
project's first look at real frames, minus the grey ``coins`` (astronaut, chelsea,
coffee, colorwheel, hubble_deep_field, immunohistochemistry, logo, retina, rocket);
*tuning* = every other colour photograph at hand (skimage's motorcycle_left/right,
matplotlib's grace_hopper, Minduka_Present_Blue_Pack, logo2). Calibration and
threshold choice use only the tuning split; the reported numbers only the test split.

**Threshold rule** (fixed before measuring): each bound of
:class:`qorl.vision.DetectionRules` is the 1st (lower bounds) or 99th (upper bounds)
percentile of the true targets' values, over the tuning composites whose cup covers
at least 0.1 % of the frame and CupFinder's rendered frames in which the paper's
pipeline sees the cup, rounded outward to 0.05. ``--split tuning`` prints those
percentiles.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from qorl.vision import (
    NOT_SEEN,
    YELLOW,
    TargetDetection,
    VisionTarget,
    calibrate,
    detect_robust,
    detect_target,
    grid_cell,
)

WIDTH, HEIGHT = 160, 120
FOCAL = 0.5 * WIDTH / math.tan(math.radians(30.0))  # CupFinder's 60 deg camera
HORIZON = 5.0
CAM_H, CUP_R, CUP_H = 0.30, 0.05, 0.10
SUPER = 4

#: Target colours (RGB): yellow (the paper's cup), red, blue, green, orange, magenta.
COLOURS: dict[str, tuple[int, int, int]] = {
    "yellow": (240, 205, 25),
    "red": (200, 30, 30),
    "blue": (30, 70, 200),
    "green": (40, 160, 60),
    "orange": (250, 120, 20),
    "magenta": (200, 40, 150),
}
TEST_PHOTOS = (
    "astronaut",
    "chelsea",
    "coffee",
    "colorwheel",
    "hubble_deep_field",
    "immunohistochemistry",
    "logo",
    "retina",
    "rocket",
)
TUNING_PHOTOS = (
    "motorcycle_left",
    "motorcycle_right",
    "grace_hopper",
    "Minduka_Present_Blue_Pack",
    "logo2",
)
GAINS = (0.7, 1.0, 1.3)


def _rgb(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3 and image.shape[2] == 4:  # RGBA on white
        alpha = image[..., 3:4].astype(np.float64) / 255.0
        image = image[..., :3] * alpha + 255.0 * (1.0 - alpha)
    return np.ascontiguousarray(np.clip(image, 0, 255).astype(np.uint8))


def photograph(name: str) -> np.ndarray:
    """An RGB photograph by name, from scikit-image or matplotlib's sample data."""
    if name.startswith("motorcycle_"):
        import skimage.data

        left, right, _ = skimage.data.stereo_motorcycle()
        return _rgb(left if name.endswith("left") else right)
    if name in ("grace_hopper", "Minduka_Present_Blue_Pack", "logo2"):
        import matplotlib.cbook
        from PIL import Image

        suffix = ".jpg" if name == "grace_hopper" else ".png"
        path = matplotlib.cbook.get_sample_data(name + suffix, asfileobj=False)
        return _rgb(np.asarray(Image.open(path)))
    import skimage.data

    return _rgb(getattr(skimage.data, name)())


def frames_of(photo: np.ndarray) -> list[np.ndarray]:
    """Six 160 x 120 frames of a photograph: the whole (4:3 centre crop), quadrants, centre."""
    h, w = photo.shape[:2]
    cw, ch = (w, int(w * 3 / 4)) if w * 3 <= h * 4 else (int(h * 4 / 3), h)
    x0, y0 = (w - cw) // 2, (h - ch) // 2
    whole = photo[y0 : y0 + ch, x0 : x0 + cw]
    hw, hh = cw // 2, ch // 2
    crops = [whole] + [
        whole[r : r + hh, c : c + hw] for r, c in ((0, 0), (0, hw), (hh, 0), (hh, hw))
    ]
    crops.append(whole[hh // 2 : hh // 2 + hh, hw // 2 : hw // 2 + hw])
    return [cv2.resize(c, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA) for c in crops]


def relight(
    frame: np.ndarray, gain: float, cast: tuple[float, float, float] = (1, 1, 1)
) -> np.ndarray:
    out = frame.astype(np.float64) * gain * np.asarray(cast)
    return np.clip(out, 0, 255).astype(np.uint8)


@dataclass
class Composite:
    frame: np.ndarray
    mask: np.ndarray
    colour: str
    distance: float
    cover: float
    cell: int
    box: tuple[int, int, int, int]


def draw_cup(
    frame: np.ndarray, colour: tuple[int, int, int], distance: float, u_centre: float
) -> tuple[np.ndarray, np.ndarray]:
    """Composite a shaded cup at ``distance`` whose centre column is ``u_centre``."""
    f, cv = FOCAL * SUPER, HORIZON * SUPER
    big_w, big_h = WIDTH * SUPER, HEIGHT * SUPER
    layer = np.zeros((big_h, big_w, 3), np.float64)
    alpha = np.zeros((big_h, big_w), np.float64)
    half = f * CUP_R / distance
    uc = u_centre * SUPER
    v_top = cv + f * (CAM_H - CUP_H) / distance
    v_bottom = cv + f * CAM_H / distance
    v_far = cv + f * (CAM_H - CUP_H) / (distance + CUP_R)
    base = np.asarray(colour, np.float64)
    top_colour = 0.6 * base + 0.4 * 255.0
    for u in range(max(0, int(uc - half)), min(big_w, int(math.ceil(uc + half)))):
        x = (u + 0.5 - uc) / half
        if abs(x) >= 1.0:
            continue
        lam = math.sqrt(1.0 - x * x)
        v0, v1 = max(0, int(round(v_top))), min(big_h, int(round(v_bottom)))
        layer[v0:v1, u] = base * (0.55 + 0.45 * lam)
        alpha[v0:v1, u] = 1.0
        # the top face: an ellipse between the far rim and v_top
        depth = (v_top - v_far) * math.sqrt(1.0 - x * x)
        t0 = max(0, int(round(v_top - depth)))
        layer[t0:v0, u] = top_colour
        alpha[t0:v0, u] = 1.0
    small_layer = cv2.resize(layer, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    small_alpha = cv2.resize(alpha, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    out = frame * (1.0 - small_alpha[..., None]) + small_layer
    return np.clip(out, 0, 255).astype(np.uint8), small_alpha >= 0.5


def composite(
    frame: np.ndarray,
    colour: str,
    rng: np.random.Generator,
    *,
    distance: float | None = None,
    u_centre: float | None = None,
) -> Composite | None:
    """The cup composited onto ``frame`` (random distance and column unless given), then
    the frame under random lighting and noise; None if the cup is outside the frame."""
    if distance is None:
        distance = float(rng.uniform(0.3, 3.0))
    if u_centre is None:
        u_centre = float(rng.uniform(0.0, WIDTH))
    drawn, mask = draw_cup(frame.astype(np.float64), COLOURS[colour], distance, u_centre)
    if mask.sum() < 1:
        return None
    cast = tuple(float(c) for c in rng.uniform(0.85, 1.15, 3))
    drawn = relight(drawn, float(rng.uniform(0.55, 1.35)), cast)  # type: ignore[arg-type]
    sigma = float(rng.uniform(0.0, 8.0))
    drawn = np.clip(drawn + rng.normal(0.0, sigma, drawn.shape), 0, 255).astype(np.uint8)
    rows, cols = np.nonzero(mask)
    cell = grid_cell(float(cols.mean()) + 0.5, float(rows.mean()) + 0.5, WIDTH, HEIGHT)
    box = (
        int(cols.min()),
        int(rows.min()),
        int(cols.max() - cols.min() + 1),
        int(rows.max() - rows.min() + 1),
    )
    return Composite(drawn, mask, colour, distance, float(mask.mean()), cell, box)


def found(detection: TargetDetection | None, item: Composite) -> bool:
    if detection is None:
        return False
    left, top, w, h = item.box
    return left - 1 <= detection.u <= left + w + 1 and top - 1 <= detection.v <= top + h + 1


def cell_of(detection: TargetDetection | None) -> int:
    return NOT_SEEN if detection is None else grid_cell(detection.u, detection.v, WIDTH, HEIGHT)


def calibrated(colour: str, tuning_frames: list[np.ndarray], seed: int) -> VisionTarget:
    """Calibrate ``colour`` from 8 composites onto tuning frames, at distances 0.5..2.2 m,
    under the composites' random lighting and noise (a robot's sample frames are
    taken in its room, under its light)."""
    rng = np.random.default_rng(seed)
    frames, masks = [], []
    for k, distance in enumerate(np.linspace(0.5, 2.2, 8)):
        base = tuning_frames[int(rng.integers(len(tuning_frames)))]
        u_centre = 25.0 + 110.0 * (k % 2) + float(rng.uniform(0, 10))
        item = composite(base, colour, rng, distance=float(distance), u_centre=u_centre)
        assert item is not None
        frames.append(item.frame)
        masks.append(item.mask)
    return calibrate(frames, masks, size=True)


Detector = Callable[[np.ndarray], "TargetDetection | None"]


def detectors(target: VisionTarget) -> dict[str, Detector]:
    return {
        "fixed yellow": lambda f: detect_target(f, YELLOW),
        "calibrated range": lambda f: detect_target(f, target.colour),
        "robust": lambda f: detect_robust(f, target),
    }


def blob_stats(item: Composite, target: VisionTarget) -> tuple[float, float, float] | None:
    """(fill, aspect, width ratio) of the calibrated colour's blob on the cup (None if the
    paper's cluster rule misses the cup, or its blob touches an edge)."""
    d = detect_target(item.frame, target.colour)
    if not found(d, item):
        return None
    assert d is not None
    left, top, w, h = d.bbox
    if left == 0 or top == 0 or left + w >= WIDTH or top + h >= HEIGHT:
        return None
    expected = CUP_R * 2 / CAM_H * ((top + h) - HORIZON)
    return d.fill, w / h, w / expected


def rendered_stats() -> list[tuple[float, float, float]]:
    """The same quantities on CupFinder's rendered frames where the pipeline sees the cup."""
    from qorl.envs.cupfinder import CupFinderEnv, Layout

    env = CupFinderEnv(perception="camera")
    rng = np.random.default_rng(2024)
    out = []
    for k in range(400):
        target = rng.uniform(0.6, 2.4, size=2)
        dist = rng.uniform(0.25, 2.5)
        bearing = rng.uniform(-np.pi, np.pi)
        xy = np.clip(target + dist * np.array([np.cos(bearing), np.sin(bearing)]), 0.2, 2.8)
        heading = math.atan2(target[1] - xy[1], target[0] - xy[0]) + rng.uniform(-0.5, 0.5)
        boxes = np.zeros((0, 4)) if k % 2 else np.array([[1.3, 1.3, 1.6, 1.6]])
        env.reset(
            seed=k,
            options={
                "layout": Layout(obstacles=boxes, target=target, start=np.array([*xy, heading]))
            },
        )
        d = detect_target(env.camera_frame())
        if d is None:
            continue
        left, top, w, h = d.bbox
        if left == 0 or top == 0 or left + w >= WIDTH or top + h >= HEIGHT:
            continue
        expected = CUP_R * 2 / CAM_H * ((top + h) - HORIZON)
        out.append((d.fill, w / h, w / expected))
    return out


def consecutive_jumps() -> np.ndarray:
    """How far the cup's centroid moves between consecutive CupFinder frames (fractions
    of the width): 40 episodes of 150 random actions, pairs where both frames see it."""
    from qorl.envs.cupfinder import CupFinderEnv

    env = CupFinderEnv(perception="camera")
    rng = np.random.default_rng(3)
    jumps = []
    for seed in range(40):
        env.reset(seed=seed)
        previous = detect_target(env.camera_frame())
        for _ in range(150):
            _, _, terminated, _, _ = env.step(int(rng.integers(6)))
            if terminated:
                env.reset()
            d = detect_target(env.camera_frame())
            if d is not None and previous is not None and not terminated:
                jumps.append(math.hypot(d.u - previous.u, d.v - previous.v) / WIDTH)
            previous = d
    return np.array(jumps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", choices=("test", "tuning"), default="test")
    parser.add_argument(
        "--composites", type=int, default=1200, help="per split (default %(default)s)"
    )
    parser.add_argument("--figure", type=Path, default=None)
    args = parser.parse_args()
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, opencv "
        f"{cv2.__version__}, {os.cpu_count()} cpus, {platform.machine()}"
    )
    tuning = [f for name in TUNING_PHOTOS for f in frames_of(photograph(name))]
    names = TEST_PHOTOS if args.split == "test" else TUNING_PHOTOS
    photo_frames = {name: frames_of(photograph(name)) for name in names}
    plain = [(name, frame) for name, frames in photo_frames.items() for frame in frames]
    no_target = [(name, relight(frame, g)) for name, frame in plain for g in GAINS]
    targets = {c: calibrated(c, tuning, seed=i) for i, c in enumerate(COLOURS)}
    for c, t in targets.items():
        print(f"calibrated {c:8s} {t.colour} size {t.size}")

    # (a) false positives
    print(f"\n(a) false positives, {len(no_target)} frames without a target ({args.split} split)")
    fp: dict[str, dict[str, int]] = {}
    for c, target in targets.items():
        for kind, detect in detectors(target).items():
            if kind == "fixed yellow" and c != "yellow":
                continue
            hits = [name for name, frame in no_target if detect(frame) is not None]
            fp[f"{kind} ({c})"] = {n: hits.count(n) for n in names if hits.count(n)}
            print(f"  {kind:17s} {c:8s} {len(hits):4d} / {len(no_target)}  {fp[f'{kind} ({c})']}")

    # (b) composites
    rng = np.random.default_rng(1 if args.split == "test" else 2)
    items: list[Composite] = []
    while len(items) < args.composites:
        name, frame = plain[int(rng.integers(len(plain)))]
        item = composite(frame, list(COLOURS)[len(items) % len(COLOURS)], rng)
        if item is not None:
            items.append(item)
    results: dict[str, list[tuple[bool, bool]]] = {}
    for item in items:
        for kind, detect in detectors(targets[item.colour]).items():
            d = detect(item.frame)
            results.setdefault(kind, []).append((found(d, item), cell_of(d) == item.cell))
    large = [i for i, item in enumerate(items) if item.cover >= 0.002]
    print(f"\n(b) composited targets: {len(items)} frames, {len(large)} with cover >= 0.2 %")
    for kind, res in results.items():
        hit = [i for i in large if res[i][0]]
        right = [i for i in hit if res[i][1]]
        print(
            f"  {kind:17s} found {len(hit) / len(large):6.1%}  "
            f"right cell {len(right) / max(1, len(hit)):6.1%}"
        )
        for c in COLOURS:
            sub = [i for i in large if items[i].colour == c]
            sub_hit = [i for i in sub if res[i][0]]
            print(f"      {c:8s} found {len(sub_hit) / max(1, len(sub)):6.1%} of {len(sub)}")
    robust = results["robust"]
    small = [i for i, item in enumerate(items) if item.cover < 0.002]
    print(
        f"  robust on cups < 0.2 %: found "
        f"{sum(robust[i][0] for i in small) / max(1, len(small)):.1%} of {len(small)}"
    )

    # per-frame cost: the detectors interleaved frame by frame (a loaded machine slows
    # them alike) in rotating order, the fastest of 5 passes
    frames = [f for _, f in no_target] + [it.frame for it in items[:300]]
    timed = detectors(targets["yellow"])
    best = dict.fromkeys(timed, float("inf"))
    for _ in range(5):
        spent = dict.fromkeys(timed, 0.0)
        kinds = list(timed)
        for n, f in enumerate(frames):
            # rotate who goes first: the first to touch a frame pays for loading it
            for kind in kinds[n % 3 :] + kinds[: n % 3]:
                start = time.perf_counter()
                timed[kind](f)
                spent[kind] += time.perf_counter() - start
        best = {k: min(best[k], spent[k] / len(frames)) for k in timed}
    for kind, per in best.items():
        print(
            f"  cost {kind:17s} {per * 1e6:7.1f} us / frame "
            f"({per / best['fixed yellow']:.2f} x fixed yellow)"
        )

    if args.split == "tuning":
        stats = [
            s
            for it in items
            if it.cover >= 0.001 and (s := blob_stats(it, targets[it.colour])) is not None
        ]
        rendered = rendered_stats()
        both = np.array(stats + rendered)
        print(f"\nthreshold rule: {len(stats)} composites, {len(rendered)} rendered frames")
        for j, name in enumerate(("fill", "aspect", "width ratio")):
            for label, data in (
                ("composites", np.array(stats)),
                ("rendered", np.array(rendered)),
                ("both", both),
            ):
                p1, p99 = np.percentile(data[:, j], [1, 99])
                print(f"  {name:11s} {label:10s} p1 {p1:.3f}  p99 {p99:.3f}")

        jumps = consecutive_jumps()
        p50, p99, top = np.percentile(jumps, [50, 99, 100])
        print(
            f"  centroid jump between frames ({len(jumps)} pairs): median {p50:.3f}, "
            f"p99 {p99:.3f}, max {top:.3f} of the width"
        )

    if args.figure is not None:
        figure(items, results, no_target, targets, args.figure)


def figure(items, results, no_target, targets, path: Path) -> None:  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robust = results["robust"]
    hits = [i for i, it in enumerate(items) if it.cover >= 0.002 and robust[i][0]][:4]
    misses = [i for i, it in enumerate(items) if it.cover >= 0.002 and not robust[i][0]][:4]
    fps = []
    for name, frame in no_target:
        d = detect_robust(frame, targets["yellow"])
        if d is not None:
            fps.append((name, frame, d))
    fig, axes = plt.subplots(3, 4, figsize=(12, 7.4))
    for ax in axes.flat:
        ax.axis("off")
    for col, i in enumerate(hits):
        _panel(
            axes[0, col], items[i], detect_robust(items[i].frame, targets[items[i].colour]), "found"
        )
    for col, i in enumerate(misses):
        _panel(
            axes[1, col],
            items[i],
            detect_robust(items[i].frame, targets[items[i].colour]),
            "missed",
        )
    for col, (name, frame, d) in enumerate(fps[:4]):
        ax = axes[2, col]
        ax.imshow(frame)
        left, top, w, h = d.bbox
        ax.add_patch(plt.Rectangle((left - 0.5, top - 0.5), w, h, fill=False, ec="red", lw=1.5))
        ax.set_title(f"false positive: {name}", fontsize=9)
    if not fps:
        axes[2, 0].text(
            0, 0.5, "no false positive of the robust detector\n(yellow calibration)", fontsize=10
        )
    fig.suptitle(
        "Robust detector on the test photographs: hits (top), misses (middle), false "
        "positives of the yellow calibration (bottom)\ngreen box: composited cup; "
        "red box: detection",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    print(f"figure: {path}")


def _panel(ax, item: Composite, d: TargetDetection | None, verdict: str) -> None:  # type: ignore[no-untyped-def]
    import matplotlib.pyplot as plt

    ax.imshow(item.frame)
    left, top, w, h = item.box
    ax.add_patch(plt.Rectangle((left - 0.5, top - 0.5), w, h, fill=False, ec="lime", lw=1.2))
    if d is not None:
        l2, t2, w2, h2 = d.bbox
        ax.add_patch(
            plt.Rectangle((l2 - 0.5, t2 - 0.5), w2, h2, fill=False, ec="red", lw=1.2, ls="--")
        )
    ax.set_title(f"{verdict}: {item.colour}, {item.distance:.1f} m, {item.cover:.2%}", fontsize=9)


if __name__ == "__main__":
    main()
