"""The `qorl` entry point: every sub-command is registered; usage errors are one line."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import pytest

from qorl.cli import build_parser, main

COMMANDS = (
    "demo", "reproduce", "sweep", "variants", "ceiling", "baselines", "watch", "robot", "learn",
    "vision",
)  # fmt: skip


def test_every_command_is_registered() -> None:
    help_text = build_parser().format_help()
    for command in COMMANDS:
        assert command in help_text


@pytest.mark.parametrize(
    "argv",
    [["reproduce", "--bogus"], [], ["no-such-command"], ["ceiling"], ["variants", "nope"]],
)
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


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["ceiling", "--out", "x", "--minutes", "0"], "--minutes, --batch, --learning-rate"),
        (["ceiling", "--out", "", "--minutes", "1"], "--out must name a folder"),
        (["variants", "memory", "--out", "x", "--runs", "0"], "--runs must be at least 1"),
        (["variants", "memory", "--out", "x", "--seed", "-1"], "--seed must be non-negative"),
    ],
)
def test_ceiling_and_variants_bad_input(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"qorl {argv[0]}: error: ") and message in err[0]


def test_ceiling_export_needs_a_search(
    capsys: pytest.CaptureFixture[str], tmp_path: pathlib.Path
) -> None:
    target = tmp_path / "table.npz"
    assert main(["ceiling", "--out", str(tmp_path), "--export", str(target)]) == 2
    assert "no checkpoint.npz" in capsys.readouterr().err and not target.exists()
