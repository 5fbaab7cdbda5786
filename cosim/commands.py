"""Core ``cosim`` commands: run, validate, inspect, plot (serve lives in cosim.transport.cli)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from cosim.errors import CosimError, Problem, ScenarioError

if TYPE_CHECKING:  # the CLI imports the heavy modules only inside the commands
    from cosim.master import Cosimulation
    from cosim.scenario import Scenario, SourceMap


def _fail(message: str) -> None:
    typer.secho(f"error: {message}", err=True, fg=typer.colors.RED)
    raise typer.Exit(1)


def _with_overrides(scenario: Scenario, stop_time: float | None) -> Scenario:
    """The scenario with command-line overrides, validated again like the file."""
    from cosim.scenario import with_overrides

    if stop_time is None:
        return scenario
    return with_overrides(scenario, {"stop_time": stop_time}, "--stop-time")


def exit_without_finalising(code: int = 0) -> None:
    """Exit with ``code`` now that every recorder is closed, every participant terminated and
    run.json and the plot are written (``run_scenario`` returned).

    FMUs built with pythonfmu run inside this interpreter next to zenoh's and numba's native
    runtimes; the interpreter's own finalisation then sometimes corrupts the heap ("corrupted
    double-linked list" or "free(): corrupted unsorted chunks", exit -6, after the work was done:
    seen in fresh-clone fast suites, in `cosim run` and `cosim serve`). The same abort after a
    finished simulation is reported upstream for pythonfmu FMUs loaded by fmpy (NTNU-IHB/PythonFMU
    issue 228, open); a pythonfmu FMI 2 FMU alone, with or without zenoh and numba imported, exited
    cleanly 24 times out of 24 here, so the trigger needs more than that (seen with the DEM FMU 3.0
    and a pythonfmu3 array FMU). Only our own streams are left to flush.
    """
    import logging
    import os
    import sys

    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def run_scenario(path: Path, results: Path, quiet: bool, real_time: bool, real_time_factor: float | None,
                 stop_time: float | None) -> int:
    """Run a scenario into results/<name>/<timestamp>/; return the exit code (0 ok, 1 failed, 130 Ctrl-C)."""
    from cosim.master import Cosimulation
    from cosim.recorders import CsvRecorder, Hdf5Recorder
    from cosim.results import new_run_dir, plot, write_run_json
    from cosim.salvage import load_or_explain
    from cosim.scenario import scenario_to_yaml

    scenario, source = load_or_explain(path)
    scenario = _with_overrides(scenario, stop_time)
    run_dir = new_run_dir(results, scenario.name)
    (run_dir / "scenario.yaml").write_text(scenario_to_yaml(scenario, path.parent), encoding="utf-8")
    series = run_dir / ("timeseries.h5" if scenario.recording.format == "hdf5" else "timeseries.csv")
    recorder = Hdf5Recorder(series) if scenario.recording.format == "hdf5" else CsvRecorder(series)
    try:
        sim = Cosimulation.from_scenario(scenario, path.parent, source, [recorder])
    except ScenarioError as exc:
        write_run_json(run_dir, path, None, "invalid", str(exc))
        raise
    for warning in sim.warnings:
        typer.secho(str(warning), err=True, fg=typer.colors.YELLOW)  # says "warning:" itself
    rtf = real_time_factor or (1.0 if real_time else None)
    status, error = "ok", None
    try:
        sim.run(progress=not quiet, real_time_factor=rtf)
    except CosimError as exc:
        status, error = "failed", str(exc)
    except KeyboardInterrupt:
        status, error = "interrupted", "interrupted by the user"
    summary = getattr(sim, "summary", None)
    write_run_json(run_dir, path, summary, status, error, series.name)
    if series.is_file() and summary is not None and summary.steps > 0:
        plot(series, run_dir / "plot.png")
    if status != "ok":
        typer.secho(f"error: {error}", err=True, fg=typer.colors.RED)
        typer.echo(f"results up to t={summary.sim_time_s + scenario.start_time:.9g} s in {run_dir}", err=True)
        return 130 if status == "interrupted" else 1  # 130: the shell's code for Ctrl-C
    if not quiet:
        typer.echo(f"{summary.steps} steps in {summary.wall_time_s:.3g} s "
                   f"({summary.steps_per_s:.4g} steps/s, real-time factor {summary.real_time_factor:.3g})")
    typer.echo(str(run_dir))
    return 0


def _init_problem(sim: Cosimulation, source: SourceMap, exc: Exception) -> Problem:
    """Where an initialisation failure belongs: the failing participant's entry, if named."""
    from cosim.errors import ParticipantError

    names = [spec.name for spec in sim.scenario.participants]
    who = getattr(exc, "participant", None) if isinstance(exc, ParticipantError) else None
    path = ("participants", names.index(who)) if who in names else ()
    return source.problem(path, f"initialisation failed: {exc}")


def _report(exc: ScenarioError) -> int:
    """Print every problem (errors red, warnings yellow) and the count; return exit code 1."""
    for problem in exc.problems:
        colour = typer.colors.RED if problem.severity == "error" else typer.colors.YELLOW
        typer.secho(str(problem), fg=colour)
    errors = sum(p.severity == "error" for p in exc.problems)
    typer.secho(f"{errors} error(s), {len(exc.problems) - errors} warning(s)", fg=typer.colors.RED)
    return 1


def validate_file(path: Path, initialise: bool = True) -> int:
    """`cosim validate`: a scenario (see :func:`validate_scenario`), or a training, RL-PLC or
    calibration config under scenarios/, checked by its own model; return the exit code."""
    from cosim.configs import file_kind, validate_config

    kind = file_kind(path)
    if kind == "scenario":
        return validate_scenario(path, initialise)
    try:
        summary = validate_config(path, kind)
    except ScenarioError as exc:
        return _report(exc)
    typer.echo(f"{path}: ok, {summary}")
    return 0


def validate_scenario(path: Path, initialise: bool = True) -> int:
    """Everything `cosim run` does up to t=0; print every problem; return the exit code."""
    from cosim.build import VALIDATE_CONNECT_S
    from cosim.master import Cosimulation
    from cosim.salvage import load_or_explain

    try:
        scenario, source = load_or_explain(path)
        sim = Cosimulation.from_scenario(scenario, path.parent, source, connect_timeout_s=VALIDATE_CONNECT_S)
        if initialise:
            try:
                sim.reset()  # instantiate, set parameters and start values, enter/exit initialisation
            except CosimError as exc:
                raise ScenarioError([*sim.warnings, _init_problem(sim, source, exc)]) from None
            finally:
                sim.close()
    except ScenarioError as exc:
        return _report(exc)
    for warning in sim.warnings:
        typer.secho(str(warning), fg=typer.colors.YELLOW)
    sim.close()
    s = sim.scenario
    typer.echo(f"{path}: ok ({len(s.participants)} participants, {len(s.connections)} connections, "
               f"{len(s.events)} events, {s.n_steps} steps of {s.step_size:g} s, {s.algorithm}; "
               f"{len(sim.warnings)} warning(s){'; initialised at t=0' if initialise else ''})")
    return 0


def inspect_fmu(path: Path) -> None:
    """Print an FMU's variables (a pythonfmu .py script is built first, as `cosim run` would)."""
    from rich.console import Console
    from rich.table import Table

    from cosim.build import BuildProblem, build_fmu_from_script
    from cosim.participants.fmu import fmu_variables, read_model

    if not path.is_file():
        _fail(f"{path}: no such file; give the path to a .fmu or a pythonfmu .py script")
    if path.suffix == ".py":
        try:
            path = build_fmu_from_script(path)
        except BuildProblem as exc:
            _fail(str(exc))
    try:
        md = read_model(path)
    except Exception as exc:  # fmpy raises plain exceptions for broken archives
        _fail(f"{path}: cannot read the FMU: {exc}")
    cs = md.coSimulation
    table = Table(title=f"{md.modelName} (FMI {md.fmiVersion}, {cs.modelIdentifier})")
    for col in ("name", "causality", "type", "unit", "start", "description"):
        table.add_column(col)
    for v in fmu_variables(md):
        kind = f"{v.type}[{', '.join(map(str, v.shape))}]" if v.shape else v.type  # an array: its dimensions
        start = "" if v.start is None else repr(v.start)
        if v.shape and isinstance(v.start, list) and len(set(v.start)) == 1:
            start = f"{v.start[0]!r} (all {v.size})"  # not 64 zeros in a row
        table.add_row(v.name, v.causality, kind, v.unit or "", start, v.description)
    console = Console(width=max(100, Console().width))
    console.print(table)
    console.print(f"can get/set state: {bool(cs.canGetAndSetFMUstate)}, "
                  f"can serialize state: {bool(cs.canSerializeFMUstate)}")


def register(app: typer.Typer) -> None:
    """Add the core commands to the ``cosim`` app."""

    @app.command()
    def version() -> None:
        """Print the version of dem-cosim."""
        from cosim import __version__

        typer.echo(__version__)

    @app.command()
    def run(
        scenario: Annotated[Path, typer.Argument(help="Scenario YAML, e.g. scenarios/msd_jacobi.yaml.")],
        results: Annotated[Path, typer.Option(help="Root folder of results.")] = Path("results"),
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar, no summary.")] = False,
        real_time: Annotated[bool, typer.Option("--real-time", help="Pace to wall-clock time.")] = False,
        real_time_factor: Annotated[float | None, typer.Option(help="Pace to n x wall time.")] = None,
        stop_time: Annotated[float | None, typer.Option(help="Override stop_time (s).")] = None,
    ) -> None:
        """Run a scenario; write results/<scenario>/<timestamp>/ (series, scenario, run.json, plot.png)."""
        code = run_scenario(scenario, results, quiet, real_time, real_time_factor, stop_time)
        exit_without_finalising(code)

    @app.command()
    def validate(
        scenarios: Annotated[list[Path], typer.Argument(
            help="Scenario YAMLs to check (or training, RL-PLC or calibration configs), "
            "e.g. scenarios/*.yaml.")],
        init: Annotated[bool, typer.Option("--init/--no-init", help="Also initialise at t=0.")] = True,
    ) -> None:
        """Check scenarios up to t=0 (participants built and initialised) and list every problem.

        Training (`algo:`), RL-PLC (`kind: plc_grid`) and calibration (`material:`) configs are
        checked by their own models. Exits 1 if any file has an error."""
        codes = [validate_file(path, init) for path in scenarios]
        if any(codes):
            if len(scenarios) > 1:
                bad = [str(path) for path, code in zip(scenarios, codes, strict=True) if code]
                typer.secho(f"{len(bad)} of {len(scenarios)} files have errors: {', '.join(bad)}",
                            fg=typer.colors.RED)
            raise typer.Exit(1)

    @app.command()
    def inspect(fmu: Annotated[Path, typer.Argument(help="An FMU file or a pythonfmu script.")]) -> None:
        """Print an FMU's inputs, outputs and parameters."""
        inspect_fmu(fmu)

    @app.command("plot")
    def plot_cmd(
        run_dir: Annotated[Path, typer.Argument(help="A run folder or its series file.")],
        out: Annotated[Path | None, typer.Option(help="PNG to write (default: plot.png).")] = None,
    ) -> None:
        """Plot the recorded variables of a run again."""
        from cosim.results import plot

        try:
            typer.echo(str(plot(run_dir, out)))
        except FileNotFoundError as exc:
            _fail(str(exc))

