"""The ``cosim`` command line.

Core commands (run, validate, inspect, serve, plot) live in ``cosim.commands``; the
other packages add theirs through a ``register(app)`` function in their own ``cli``
module, so each package owns its commands and this file stays a table of contents.
"""

from __future__ import annotations

import sys

import typer
import zenoh  # noqa: F401  # before any pythonfmu FMU loads (see fmu/particle_stream.py)

from cosim.errors import CosimError

app = typer.Typer(
    name="cosim",
    help="Co-simulation of DEM digital twins, soft-PLCs and RL agents over FMI and zenoh.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


@app.callback()
def _root() -> None:
    """Co-simulation of DEM digital twins, soft-PLCs and RL agents over FMI and zenoh."""


def _register_all() -> None:
    from agents import calibration_cli
    from agents import cli as agents_cli
    from cosim import commands
    from cosim.transport import cli as transport_cli
    from fmu import cli as fmu_cli
    from plc_emulator import cli as plc_cli

    commands.register(app)
    transport_cli.register(app)
    fmu_cli.register(app)
    plc_cli.register(app)
    agents_cli.register(app)
    calibration_cli.register(app)


_register_all()


def main() -> None:
    """Console-script entry point: our errors become one clear message and exit code 1."""
    try:
        app()
    except CosimError as exc:
        typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
        sys.exit(1)


if __name__ == "__main__":
    main()
