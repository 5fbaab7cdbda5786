"""Commands this package adds to ``cosim``: ``cosim build-fmus``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add this package's commands to the ``cosim`` app."""

    @app.command("build-fmus")
    def build_fmus(
        out_dir: Annotated[Path | None, typer.Option("--out-dir", "-o",
                                                     help="Output folder (default fmu/build/).")] = None,
        force: Annotated[bool, typer.Option("--force", "-f",
                                            help="Rebuild even when the sources are unchanged.")] = False,
        only: Annotated[list[str] | None, typer.Option("--only",
                                                       help="Build only this FMU (repeatable).")] = None,
        validate: Annotated[bool, typer.Option(help="Run fmpy's validation on every FMU written.")] = True,
    ) -> None:
        """Build the actuator and DEM FMUs (FMI 2.0, and FMI 3.0 variants) into fmu/build/."""
        from fmu.build import build_all

        results = build_all(out_dir, force=force, names=only or None)
        problems_total = 0
        for name, (path, rebuilt) in results.items():
            status = "built" if rebuilt else "up to date"
            typer.echo(f"{name:10s} {status:10s} {path}")
            if validate and rebuilt:
                from fmpy.validation import validate_fmu

                problems = validate_fmu(str(path))
                problems_total += len(problems)
                for problem in problems:
                    typer.secho(f"  {path.name}: {problem}", fg=typer.colors.RED, err=True)
        if problems_total:
            raise typer.Exit(code=1)
