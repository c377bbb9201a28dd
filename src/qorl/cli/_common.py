"""What every ``qorl`` sub-command shares: the one-line error, adding a parser (or a
group of them) from the command's docstring, and the checks of numeric options and of
the TensorBoard extra.

Sub-command modules import this module, never each other or the package
``qorl.cli`` (which re-exports :class:`CliError` for callers outside the CLI).
"""

from __future__ import annotations

import argparse
import inspect
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from qorl.vision.target import VisionTarget

Subparsers = argparse._SubParsersAction  # type: ignore[type-arg]


class CliError(Exception):
    """A problem with the user's input: printed as one line, exit code 2."""


#: A command's heading: "`qorl [GROUP] NAME [OPTIONS]`: one-line help." (the help may
#: wrap onto more lines, up to the first blank line).
_HEADING = re.compile(r"`qorl((?: [a-z][a-z0-9-]*)+)[^`]*`: (.+)")


def command_text(documented: object) -> tuple[str, str, str]:
    """The name, one-line help and description of a command documented by
    ``documented`` (a module or a function).

    Its docstring opens with the heading "`qorl NAME`: help." (`qorl GROUP NAME` for a
    command of a group; options may follow NAME in the backquotes), then a blank line and
    one paragraph of plain prose, the description that ``--help`` shows (argparse
    rewraps it, so it holds no code block, RST roles or Python names); what follows is
    free. A ValueError says what is missing.
    """
    paragraphs = (inspect.getdoc(documented) or "").split("\n\n")
    match = _HEADING.fullmatch(" ".join(paragraphs[0].split()))
    where = getattr(documented, "__qualname__", getattr(documented, "__name__", documented))
    if match is None:
        raise ValueError(f"{where}: the docstring does not open with '`qorl NAME`: help.'")
    description = paragraphs[1] if len(paragraphs) > 1 else ""
    if not description.strip() or description.startswith(" ") or description.endswith("::"):
        raise ValueError(f"{where}: no plain paragraph after the docstring's heading")
    name = match.group(1).split()[-1]
    return name, match.group(2).removesuffix("."), " ".join(description.split())


def add_command(
    sub: Subparsers, func: Callable[[argparse.Namespace], int]
) -> argparse.ArgumentParser:
    """Add to ``sub`` the command that ``func`` runs; returns its parser for the options.

    Its name, help and description (:func:`command_text`) come from ``func``'s
    docstring if that opens with a heading (one of several commands of a module, such as
    those of a group), else from the docstring of ``func``'s module.
    """
    documented: object = func
    if _HEADING.match(" ".join((inspect.getdoc(func) or "").split())) is None:
        documented = sys.modules[func.__module__]
    name, help, description = command_text(documented)
    parser: argparse.ArgumentParser = sub.add_parser(name, help=help, description=description)
    parser.set_defaults(func=func)
    return parser


def command_group(sub: Subparsers, module: str) -> Subparsers:
    """Add to ``sub`` the group of commands `qorl NAME ...` documented by the
    docstring of ``module`` (:func:`command_text`); returns the group's sub-parsers, to
    which :func:`add_command` adds its commands (one of them is required)."""
    name, help, description = command_text(sys.modules[module])
    parser: argparse.ArgumentParser = sub.add_parser(name, help=help, description=description)
    group: Subparsers = parser.add_subparsers(
        dest=f"{name}_command", metavar=f"{name.upper()}_COMMAND", parser_class=type(parser)
    )
    group.required = True
    return group


def require_at_least(option: str, value: Any, minimum: int) -> None:
    """A :class:`CliError` naming ``option`` unless ``value >= minimum`` (the message
    says "non-negative" for a minimum of 0)."""
    if value < minimum:
        wanted = "non-negative" if minimum == 0 else f"at least {minimum}"
        raise CliError(f"{option} must be {wanted}, got {value}")


def int_at_least(text: str, option: str, minimum: int, wanted: str | None = None) -> int:
    """``text`` as an integer >= ``minimum``, else a :class:`CliError` naming
    ``option`` and what it must be (``wanted``; by default "a positive integer" for a
    minimum of 1, "a non-negative integer" for 0)."""
    if wanted is None:
        wanted = "a positive integer" if minimum == 1 else "a non-negative integer"
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise CliError(f"{option} must be {wanted}, got {text!r}") from None
    if value < minimum:
        raise CliError(f"{option} must be {wanted}, got {value}")
    return value


def positive_int(text: str, option: str) -> int:
    """``text`` as an integer > 0, else a :class:`CliError` naming ``option``."""
    return int_at_least(text, option, 1)


def non_negative_int(text: str, option: str) -> int:
    """``text`` as an integer >= 0, else a :class:`CliError` naming ``option``."""
    return int_at_least(text, option, 0)


def positive_float(text: str, option: str) -> float:
    """``text`` as a finite float > 0, else a :class:`CliError` naming ``option``."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise CliError(f"{option} must be a positive number, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise CliError(f"{option} must be a positive number, got {text!r}")
    return value


def add_tensorboard_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--tensorboard DIR``: also write TensorBoard scalars (``what``: where in DIR)."""
    parser.add_argument(
        "--tensorboard",
        default=None,
        metavar="DIR",
        help=f"also write TensorBoard scalars{what} (needs qorl[tensorboard])",
    )


def tensorboard_available() -> None:
    """A :class:`CliError` (one line) if the TensorBoard extra is missing."""
    from qorl.tensorboard import MissingExtraError, require_writer

    try:
        require_writer()
    except MissingExtraError as exc:
        raise CliError(str(exc)) from None


def load_target(path: Path) -> VisionTarget:
    """The :class:`qorl.vision.VisionTarget` in ``path`` (CliError, one line, if unusable):
    the ``--target`` option of `qorl learn` and `qorl robot serve-sim`."""
    from qorl.vision import read_target

    try:
        return read_target(path)
    except ValueError as exc:
        raise CliError(f"--target: {exc}") from None
