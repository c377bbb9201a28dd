"""Soak: does the real-time learner's memory stay flat over a long run?

Usage::

    .venv/bin/python bench/soak.py [--interactions 100000] [--time-scale 400] [--method ps+de+tr]

``qorl robot serve-sim`` (CupFinder) and ``qorl learn`` run as two processes on
loopback, the robot at 0.4 s per action divided by ``--time-scale``. Every
``--every`` seconds the script reads the learner's resident set size
(``/proc/PID/status``, VmRSS) and the number of interactions in its log. It prints the
samples, and the growth in bytes per interaction fitted (least squares) over the
samples after the first ``--warm-up`` fraction of the run (the model fills up while the
robot explores; that growth is bounded by the task, not by the run's length). The
baseline is the learner's own RSS at the end of the warm-up: the script prints the
ratio of the final RSS to it. The target (``docs/benchmarks.md``) is <= 10 bytes per
interaction. It also reports the metrics files' sizes (``metrics.jsonl`` is rotated).

Benchmarks are not tests: nothing is asserted; every number printed is measured.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _loopback import free_port, logged_interactions


def rss_bytes(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--interactions", type=int, default=100_000)
    parser.add_argument("--time-scale", type=float, default=400.0)
    parser.add_argument("--method", default="ps+de+tr")
    parser.add_argument("--every", type=float, default=2.0, help="seconds between samples")
    parser.add_argument("--warm-up", type=float, default=0.2, help="fraction left out of the fit")
    args = parser.parse_args()
    load = os.getloadavg()
    print(
        f"qorl soak: {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"load average {load[0]:.1f}"
    )
    print(
        f"robot: serve-sim CupFinder at {400 / args.time_scale:.2f} ms/action; learner "
        f"`qorl learn --method {args.method}`; {args.interactions} interactions"
    )
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "run"
        address = f"tcp://127.0.0.1:{free_port()}"
        qorl = [sys.executable, "-m", "qorl"]
        robot = subprocess.Popen(
            [*qorl, "robot", "serve-sim", "--bind", address, "--time-scale",
             str(args.time_scale), "--seed", "0", "--quiet"],
        )  # fmt: skip
        learner = subprocess.Popen(
            [*qorl, "learn", "--robot", address, "--log", str(log), "--method", args.method,
             "--interactions", str(args.interactions), "--progress", "none",
             "--timeout", "5"],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        samples: list[tuple[float, int, int]] = []
        start = time.monotonic()
        try:
            while learner.poll() is None:
                time.sleep(args.every)
                rss = rss_bytes(learner.pid)
                if rss is not None:
                    samples.append((time.monotonic() - start, logged_interactions(log), rss))
            _, err = learner.communicate()
        finally:
            if learner.poll() is None:
                learner.kill()
            robot.terminate()
            robot.wait(timeout=10)
        if learner.returncode != 0:
            print(f"the learner failed (exit {learner.returncode}): {err.strip()[-500:]}")
            return
        metrics = sorted(log.glob("metrics.jsonl*"))
        sizes = ", ".join(f"{p.name} {p.stat().st_size / 1e6:.1f} MB" for p in metrics)
    print(err.strip().splitlines()[-1])
    print(f"\n{'t (s)':>7} {'interactions':>12} {'RSS (MB)':>9}")
    step = max(1, len(samples) // 20)
    for t, n, rss in samples[::step] + samples[-1:]:
        print(f"{t:7.0f} {n:12,d} {rss / 1e6:9.2f}")
    counts = np.array([n for _, n, _ in samples], dtype=float)
    rss_all = np.array([r for _, _, r in samples], dtype=float)
    keep = counts >= args.warm_up * args.interactions
    if keep.sum() < 3:
        print("too few samples after the warm-up for a fit")
        return
    slope, intercept = np.polyfit(counts[keep], rss_all[keep], 1)
    first = rss_all[keep][0]
    print(
        f"\nRSS after the warm-up ({int(counts[keep][0]):,d} interactions): {first / 1e6:.2f} MB; "
        f"at the end ({int(counts[-1]):,d}): {rss_all[-1] / 1e6:.2f} MB "
        f"(ratio {rss_all[-1] / first:.4f}); peak {rss_all.max() / 1e6:.2f} MB"
    )
    print(
        f"growth fitted over {int(keep.sum())} samples: {slope:.2f} bytes per interaction "
        "(target <= 10)"
    )
    print(f"metrics files: {sizes}")


if __name__ == "__main__":
    main()
