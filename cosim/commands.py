"""Core ``cosim`` commands: run, validate, inspect, serve, plot."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add the core commands to the ``cosim`` app."""

    @app.command()
    def version() -> None:
        """Print the version of dem-cosim."""
        from cosim import __version__

        typer.echo(__version__)
