"""What every ``qorl`` sub-command shares: the one-line error, adding a parser, and
the checks of numeric options and of the TensorBoard extra.

Sub-command modules import this module, never each other or the package
``qorl.cli`` (which re-exports :class:`CliError` for callers outside the CLI).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

Subparsers = argparse._SubParsersAction  # type: ignore[type-arg]


class CliError(Exception):
    """A problem with the user's input: printed as one line, exit code 2."""


def add_command(
    sub: Subparsers,
    name: str,
    *,
    help: str,
    description: str,
    func: Callable[[argparse.Namespace], int],
) -> argparse.ArgumentParser:
    """Add the sub-command ``name`` to ``sub`` with ``func`` as what it runs; returns
    its parser for the options."""
    parser: argparse.ArgumentParser = sub.add_parser(name, help=help, description=description)
    parser.set_defaults(func=func)
    return parser


def command_group(sub: Subparsers, name: str, *, help: str, description: str) -> Subparsers:
    """Add ``qorl NAME`` with sub-commands of its own (one required); return the
    sub-parsers to add them to (``args.NAME_command`` names the one chosen)."""
    parser = sub.add_parser(name, help=help, description=description)
    group = parser.add_subparsers(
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
