"""Commands this package adds to ``cosim``."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add this package's commands to the ``cosim`` app (none yet)."""
