"""`qorl baselines` and `qorl watch` as subprocesses (headless)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from PIL import Image


def qorl(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "qorl", *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=cwd,
    )


def test_baselines() -> None:
    result = qorl("baselines", "--episodes", "8", "--seed", "3")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "8 layouts (seeds 3..10)" in lines[0]
    rows = {line.split()[0]: line.split()[1:] for line in lines[2:]}
    assert set(rows) == {"scripted", "random"}
    for mean, median, success in rows.values():
        assert 1.0 <= float(mean) <= 500.0 and 1.0 <= float(median) <= 500.0
        assert 0 <= int(success.rstrip("%")) <= 100


def test_baselines_rejects_bad_input() -> None:
    result = qorl("baselines", "--episodes", "0")
    assert result.returncode == 2
    assert (
        result.stderr.strip().splitlines()[-1]
        == "qorl baselines: error: --episodes must be at least 1, got 0"
    )


def test_watch_writes_a_gif(tmp_path: Path) -> None:
    out = tmp_path / "watch.gif"
    result = qorl(
        "watch",
        "--method",
        "ps+de+tr",
        "--interactions",
        "60",
        "--every",
        "10",
        "--max-updates",
        "200",
        "--display",
        "gif",
        "--output",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    assert "wrote 6 frames" in result.stdout
    with Image.open(out) as gif:
        assert gif.n_frames == 6 and gif.size == (800, 480)


def test_watch_rejects_unknown_method() -> None:
    result = qorl("watch", "--method", "sarsa", "--interactions", "5", "--display", "gif")
    assert result.returncode == 2 and "method" in result.stderr


def test_watch_rejects_a_gif_it_could_not_write_before_training(tmp_path: Path) -> None:
    result = qorl(
        "watch",
        "--interactions",
        "3",
        "--every",
        "4",
        "--display",
        "gif",
        "--output",
        str(tmp_path / "w.gif"),
    )
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.strip() == (
        "qorl watch: error: --interactions 3 is below --every 4: the GIF would have no frames"
    )
    missing = tmp_path / "no" / "such" / "dir" / "w.gif"
    result = qorl("watch", "--interactions", "30", "--display", "gif", "--output", str(missing))
    assert result.returncode == 2 and result.stdout == ""
    assert f"directory {str(missing.parent)!r} does not exist" in result.stderr
