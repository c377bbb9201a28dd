"""The examples of docs/cupfinder.md run as written; rendering imports pygame only for "human"."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "cupfinder.md"
BLOCKS = (
    re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    if DOC.exists()
    else []
)


def test_the_guide_has_examples() -> None:
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_example_runs(index: int, capsys: pytest.CaptureFixture[str]) -> None:
    exec(
        compile(BLOCKS[index], f"docs/cupfinder.md example {index}", "exec"),
        {"__name__": "__doc_example__"},
    )
    capsys.readouterr()


def test_pygame_is_imported_only_for_human_rendering() -> None:
    script = """
import sys
import gymnasium as gym
import qorl
env = gym.make("qorl/CupFinder-v0", render_mode="rgb_array")
env.reset(seed=0)
env.step(0)
image = env.render()
assert image.shape == (480, 800, 3), image.shape
gym.make("qorl/CupFinder-v0", render_mode="human")  # constructing does not open a window
assert "pygame" not in sys.modules, "pygame imported without human rendering"
if HUMAN:
    env = gym.make("qorl/CupFinder-v0", render_mode="human")
    env.reset(seed=0)
    assert "pygame" in sys.modules
    env.close()
print("ok")
"""
    human = importlib.util.find_spec("pygame") is not None
    env = dict(os.environ, SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy")
    out = subprocess.run(
        [sys.executable, "-c", f"HUMAN = {human}\n{script}"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
