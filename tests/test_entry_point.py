"""The `qorl` entry point: every sub-command is registered; usage errors are one line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from qorl.cli import build_parser, main

COMMANDS = ("demo", "reproduce", "sweep", "baselines", "watch", "robot", "learn", "vision")


def test_every_command_is_registered() -> None:
    help_text = build_parser().format_help()
    for command in COMMANDS:
        assert command in help_text


@pytest.mark.parametrize("argv", [["reproduce", "--bogus"], [], ["no-such-command"]])
def test_usage_errors_are_one_line_with_exit_code_2(argv: list[str]) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "qorl", *argv], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0] and "--help" in lines[0]
    assert "Traceback" not in proc.stderr


def test_value_errors_become_exit_code_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--interactions", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "interactions" in err[0]
