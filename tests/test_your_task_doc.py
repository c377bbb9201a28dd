"""docs/your-task.md: every example prints what the guide shows after it."""

from __future__ import annotations

import contextlib
import io
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "your-task.md"
PAIRS = re.findall(
    r"```(python|bash)\n(.*?)```\n\n```text\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S
)


def _matches(expected: str, actual: str) -> bool:
    """Line by line; ``...`` in an expected line stands for any text (a wall time)."""
    want, got = expected.rstrip("\n").splitlines(), actual.rstrip("\n").splitlines()
    if len(want) != len(got):
        return False
    for line, seen in zip(want, got, strict=True):
        pattern = ".*".join(re.escape(part) for part in line.split("..."))
        if not re.fullmatch(pattern, seen.rstrip()):
            return False
    return True


def test_the_guide_has_its_examples() -> None:
    assert len(PAIRS) >= 8
    assert _matches("took ... s\nend", "took 1.25 s\nend")
    assert not _matches("took ... s\nend", "took 1.25 s\nEND")
    assert not _matches("a\nb", "a")


@pytest.mark.parametrize("index", range(len(PAIRS)))
def test_example_prints_what_the_guide_shows(index: int) -> None:
    kind, code, expected = PAIRS[index]
    if kind == "python":
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, f"docs/your-task.md example {index}", "exec"), {"__name__": "doc"})
        actual = out.getvalue()
    else:
        argv = shlex.split(code.strip())
        assert argv[0] == "qorl"
        done = subprocess.run(
            [sys.executable, "-m", "qorl", *argv[1:]], capture_output=True, text=True, timeout=300
        )
        actual = done.stdout + done.stderr
    assert _matches(expected, actual), f"expected:\n{expected}\ngot:\n{actual}"
