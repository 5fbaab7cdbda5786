"""``cosim serve``: serve one participant (or several from one process) over zenoh until SIGTERM."""

from __future__ import annotations

import logging
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from cosim.commands import exit_without_finalising
from cosim.errors import ScenarioError

READY_PREFIX = "cosim serve: ready"
"""The one line printed when the server answers queries (tests and scripts wait for it)."""


def register(app: typer.Typer) -> None:
    """Add ``cosim serve`` to the ``cosim`` app."""

    @app.command()
    def serve(
        participant_yaml: Annotated[list[Path], typer.Argument(
            help="The participant's YAML (one participant spec); several files: serve them all from "
            "this one process, on one endpoint (a fan-out step of the master steps them in one "
            "callback and gets one reply).")],
        endpoint: Annotated[str | None, typer.Option(
            help="zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (default: the file's "
            "transport.endpoint, else tcp/127.0.0.1:7447). Another host needs an explicit address, "
            "e.g. tcp/0.0.0.0:7447.")] = None,
        run: Annotated[str | None, typer.Option(
            help="Answer only the master of this run id (default: any run).")] = None,
        once: Annotated[bool, typer.Option(
            help="Exit after the first run ends (terminated, or its master died).")] = False,
        cpu: Annotated[str | None, typer.Option(
            help="Run only on these CPUs, e.g. 1 or 0,2 (default: any). Serving two participants "
            "from two processes on a busy host, give each its own CPU: a server woken on the "
            "master's CPU otherwise waits there for the other (README, transport).")] = None,
    ) -> None:
        """Serve one participant (or several) to a master in another process or on another host."""
        from cosim.transport.session import use_runtime

        if cpu is not None:
            pin_to_cpus(cpu)
        use_runtime()  # a server's zenoh runtimes (cosim.transport.session), before its first session
        serve_files(participant_yaml, endpoint=endpoint, run=run, once=once)
        exit_without_finalising(0)  # pythonfmu next to zenoh: see cosim.commands


def pin_to_cpus(text: str) -> set[int]:
    """Restrict this process (and the threads it starts from now on) to the CPUs ``text`` lists
    (``"1"``, ``"0,2"``); a CPU this process may not use is refused naming ``--cpu``."""
    allowed = os.sched_getaffinity(0)
    try:
        cpus = {int(part) for part in text.split(",") if part.strip()}
    except ValueError:
        cpus = set()
    if not cpus or not cpus <= allowed:
        raise typer.BadParameter(f"'{text}' is not a list of CPUs this process may use: give one or "
                                 f"more of {','.join(map(str, sorted(allowed)))}, comma-separated",
                                 param_hint="--cpu")
    os.sched_setaffinity(0, cpus)  # before zenoh starts its threads, which inherit it
    return cpus


def serve_file(path: Path, *, endpoint: str | None = None, run: str | None = None,
               once: bool = False) -> None:
    """Load a participant YAML and serve it until SIGTERM/SIGINT (or the end of its first run if ``once``)."""
    serve_files([path], endpoint=endpoint, run=run, once=once)


def serve_files(paths: list[Path], *, endpoint: str | None = None, run: str | None = None,
                once: bool = False) -> None:
    """Serve the participants of ``paths`` from this process on one endpoint (default: the first
    file's ``transport.endpoint``) until SIGTERM/SIGINT (or, ``once``, the end of their first run)."""
    from cosim.transport.server_group import ServerGroup
    from cosim.transport.session import DEFAULT_ENDPOINT, check_endpoint, is_loopback

    _log_to_stderr()
    specs = [_load_spec(Path(path), run) for path in paths]
    names = [spec.name for spec, _ in specs]
    for k, name in enumerate(names):
        if name in names[:k]:
            first = paths[names.index(name)]
            raise ScenarioError([_problem(Path(paths[k]), f"participant '{name}' is served by {first} "
                                          "already: give it another name", "name")])
    endpoint = check_endpoint(endpoint or specs[0][0].transport.endpoint or DEFAULT_ENDPOINT)
    servers = [_server(spec, builder, endpoint, run, once) for spec, builder in specs]
    server = servers[0] if len(servers) == 1 else ServerGroup(servers, endpoint, once=once)
    if not is_loopback(endpoint):
        typer.secho(f"warning: listening beyond loopback on {endpoint}: anyone who reaches it can drive "
                    f"participant{'s' if len(names) > 1 else ''} {', '.join(repr(n) for n in names)}",
                    err=True, fg=typer.colors.YELLOW)
    previous = {sig: signal.signal(sig, lambda *_: server.stop()) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        with server:
            typer.echo(f"{READY_PREFIX} participant={','.join(names)} endpoint={endpoint} "
                       f"keys={server.key_expr}")
            sys.stdout.flush()
            server.serve_forever()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    typer.echo(f"cosim serve: stopped participant={','.join(names)}")


def _load_spec(path: Path, run: str | None) -> tuple[Any, Callable[[str], Any]]:
    """A participant file's spec and a builder ``run_id -> Participant`` of it; a bad file is
    refused here, naming it (the participant is built once up front for that)."""
    from cosim.build import BuildProblem, build_participant
    from cosim.scenario import load_participant_spec

    if not path.is_file():
        raise ScenarioError([_problem(path, "file not found: give the participant's YAML file")])
    spec = load_participant_spec(path)
    base_dir = path.resolve().parent

    def build(run_id: str):
        try:
            return build_participant(spec, base_dir, run_id)
        except BuildProblem as exc:
            raise ScenarioError([_problem(path, str(exc), exc.field)]) from None

    prebuilt = [build(run or "default")]  # so that a bad file fails here, not at the master's first call

    def factory(run_id: str):
        return prebuilt.pop() if prebuilt else build(run_id)

    return spec, factory


def _server(spec: Any, factory: Callable[[str], Any], endpoint: str, run: str | None, once: bool) -> Any:
    """The ParticipantServer of one participant file (its parameters and start values as defaults)."""
    from cosim.transport.zenoh_server import ParticipantServer

    defaults = {**spec.parameters, **spec.start_values}
    return ParticipantServer(factory, spec.name, endpoint=endpoint, run=run, once=once, defaults=defaults)


def _log_to_stderr() -> None:
    """The server's own messages (runs set up and terminated, failed calls) on stderr; other
    libraries' logging is left as it is (asyncua, for one, is chatty at INFO)."""
    logger = logging.getLogger("cosim.transport")
    if not logger.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("cosim serve: %(message)s"))
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)


def _problem(path: Path, message: str, field: str = "(file)"):
    from cosim.errors import Problem

    return Problem(str(path), field, message)
