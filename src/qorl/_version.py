"""The version of qorl: the one place it is written (``pyproject.toml`` reads it)."""

__version__ = "0.5.0"
