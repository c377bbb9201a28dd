"""`qorl baselines`: placeholder until its issue lands (registers nothing yet)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add this sub-command's parser to ``sub`` (nothing yet)."""
