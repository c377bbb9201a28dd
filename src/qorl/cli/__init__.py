"""The ``qorl`` command line.

Each sub-command lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable
``(args) -> int``. A command is written down once, in its module's docstring: the
heading "`qorl NAME`: one-line help." and the plain paragraph after it are the command's
name, its line in ``qorl --help`` and the description of ``qorl NAME --help``
(``add_command(sub, run)``; a group of commands such as ``qorl robot`` is
``command_group(sub, __name__)``, each of its commands documented by its own ``run``
function's docstring, "`qorl GROUP NAME`: ..."). Bad input is reported by raising
:class:`CliError` (or ``ValueError`` from the library's validating API): one line on
stderr, exit code 2, no traceback. What the sub-commands share lives in ``_common.py``
(every command) and ``_experiment.py`` (the experiment commands); they never import each
other.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from qorl.cli._common import CliError

__all__ = ["CliError", "build_parser", "main"]

#: Sub-command modules, in the order ``qorl --help`` lists them.
_COMMAND_MODULES: tuple[str, ...] = (
    "qorl.cli.demo",
    "qorl.cli.reproduce",
    "qorl.cli.sweep",
    "qorl.cli.variants",
    "qorl.cli.ceiling",
    "qorl.cli.baselines",
    "qorl.cli.watch",
    "qorl.cli.robot",
    "qorl.cli.learn",
    "qorl.cli.log",
    "qorl.cli.vision",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # one line, like every other bad-input message of the CLI
        print(f"{self.prog}: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(2)


def _version() -> str:
    """The installed package's version (the source tree's if it is not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("qorl")
    except PackageNotFoundError:  # pragma: no cover - running from a plain checkout
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="qorl",
        description="Quasi-online reinforcement learning for robots.",
    )
    parser.add_argument("--version", action="version", version=f"qorl {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in _COMMAND_MODULES:
        module = importlib.import_module(name)
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except (CliError, ValueError) as exc:
        print(f"qorl {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"qorl {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
