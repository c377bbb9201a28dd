"""Rendering imports pygame only for "human" (as docs/cupfinder.md says).

That the guide's examples run and print what it shows is checked by
``tests/test_doc_examples.py``.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys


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
