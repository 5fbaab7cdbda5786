"""One factory per participant kind: a ParticipantSpec in, a Participant out.

``build_participant`` builds a LOCAL participant (it is also what `cosim serve` calls on
the remote side); ``build_all`` builds a whole scenario, wrapping specs with a zenoh
transport in ``cosim.transport.zenoh_client.RemoteParticipant``, and reports every
participant that cannot be built at once. FMU sources ending in ``.py`` are pythonfmu
scripts, built once into a cache keyed by their content.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

from cosim.errors import CosimError, Problem, ScenarioError
from cosim.participant import Participant
from cosim.scenario import ParticipantSpec, Scenario, SourceMap


class BuildProblem(ValueError):
    """A participant cannot be built; ``field`` is the spec field to blame (e.g. 'source')."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def cache_dir() -> Path:
    """Where pythonfmu scripts are built: $COSIM_CACHE_DIR or ~/.cache/dem-cosim."""
    root = os.environ.get("COSIM_CACHE_DIR") or Path.home() / ".cache" / "dem-cosim"
    return Path(root) / "fmus"


def build_fmu_from_script(script: Path, project_files: list[Path] | None = None) -> Path:
    """Build a pythonfmu (FMI 2) or pythonfmu3 (FMI 3) script into the cache; reuse a current build.

    Built in a subprocess: the builder imports the script, and a module imported into the
    master's interpreter would shadow the copy inside the FMU (pythonfmu shares the host).
    The FMU offers get/set/serialize state only if the script defines ``_get_fmu_state``:
    pythonfmu's default saves the registered variables alone, which is the whole state of
    some models and silently not of others, so the script's author has to say so.
    """
    script = Path(script).resolve()
    project_files = [Path(p).resolve() for p in project_files or []]
    text = script.read_bytes()
    tool = "pythonfmu3" if b"pythonfmu3" in text else "pythonfmu"
    from importlib.metadata import version

    # the builder's version is part of the key: its embedded wrapper binary changes with it
    digest = hashlib.sha256(text + f"{tool}=={version(tool)}".encode())
    for extra in project_files:
        digest.update(extra.read_bytes() if extra.is_file() else str(extra).encode())
    target = cache_dir() / f"{script.stem}-{digest.hexdigest()[:16]}.fmu"
    if target.is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    from fmu.build import FmuBuildError, run_pythonfmu_builder

    with tempfile.TemporaryDirectory(prefix="cosim_build_") as tmp:
        try:
            built = run_pythonfmu_builder(
                script, Path(tmp), "3.0" if tool == "pythonfmu3" else "2.0",
                handle_state=b"def _get_fmu_state" in text, project_files=tuple(project_files))
        except FmuBuildError as exc:
            raise BuildProblem("source", str(exc)) from exc
        part = target.with_suffix(f".{os.getpid()}.part")
        shutil.copyfile(built, part)
        os.replace(part, target)  # atomic: a parallel build of the same script is harmless
    return target


def pythonfmu_module(path: Path) -> str | None:
    """The Python module name a pythonfmu FMU imports into the host, or None for other FMUs."""
    try:
        with zipfile.ZipFile(path) as zf:
            return zf.read("resources/slavemodule.txt").decode().strip()
    except (KeyError, zipfile.BadZipFile, OSError):
        return None


def resolve_fmu(spec: ParticipantSpec, base_dir: Path) -> Path:
    """The .fmu file of an fmu spec: the file itself, or the cached build of a .py script."""
    path = (base_dir / spec.source).resolve()
    if not path.is_file():
        raise BuildProblem("source", f"file not found: {path}; give a .fmu or a pythonfmu .py script, "
                           f"relative to {base_dir}")
    if path.suffix == ".py":
        extra = [base_dir / p for p in spec.options.get("project_files", [])]
        return build_fmu_from_script(path, extra)
    if path.suffix != ".fmu":
        raise BuildProblem("source", f"{path.name}: an fmu source ends in .fmu "
                           "(or .py for a pythonfmu script)")
    return path


def _build_fmu(spec: ParticipantSpec, base_dir: Path) -> Participant:
    from cosim.participants.fmu import FmuParticipant

    path = resolve_fmu(spec, base_dir)
    _check_platform(path)
    try:
        return FmuParticipant(spec.name, path)
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        raise BuildProblem("source", f"cannot read {path.name}: {exc}") from exc


def _check_platform(path: Path) -> None:
    """An FMU without a binary for this machine fails only at instantiation: say so before t=0."""
    import fmpy

    try:
        platforms = fmpy.supported_platforms(str(path))
    except Exception as exc:  # fmpy raises plain exceptions for broken archives
        raise BuildProblem("source", f"cannot read {path.name}: {exc}") from exc
    if fmpy.platform not in platforms:
        hint = (" (it has C sources: compile them with fmpy.util.compile_platform_binary)"
                if "c-code" in platforms else "")
        raise BuildProblem("source", f"{path.name} has no binary for this platform ({fmpy.platform}); "
                           f"it has: {', '.join(platforms) or 'none'}; build it for {fmpy.platform}{hint}")


def _build_python(spec: ParticipantSpec, base_dir: Path) -> Participant:
    from cosim.participants.python import build_python

    try:
        return build_python(spec.name, spec.source, spec.options, base_dir)
    except CosimError:
        raise
    except (ValueError, ImportError) as exc:  # ours: the message says it all
        raise BuildProblem("source", str(exc)) from exc
    except Exception as exc:  # user code: whatever it raises is a problem of this participant
        raise BuildProblem("source", f"'{spec.source}' raised {type(exc).__name__}: {exc}") from exc


def _build_from_module(module: str, cls: str, spec: ParticipantSpec, base_dir: Path) -> Participant:
    """plc and agent participants are written elsewhere; import them only when a scenario uses them."""
    try:
        factory = getattr(importlib.import_module(module), cls)
    except ModuleNotFoundError as exc:
        if exc.name != module:  # the module is there but something it imports is not
            raise BuildProblem("kind", f"kind '{spec.kind}': {module} cannot be imported: {exc}") from exc
        raise BuildProblem("kind", f"kind '{spec.kind}' needs {module}.{cls}, which is not available in "
                           "this installation yet; use another kind or update dem-cosim") from None
    except AttributeError:
        raise BuildProblem("kind", f"kind '{spec.kind}' needs {module}.{cls}, which {module} does not "
                           "define; update dem-cosim") from None
    except ImportError as exc:
        raise BuildProblem("kind", f"kind '{spec.kind}': {module} cannot be imported: {exc}") from exc
    make = getattr(factory, "from_spec", factory)
    try:
        return make(spec=spec, base_dir=base_dir)
    except CosimError:
        raise
    except (ValueError, TypeError, KeyError, OSError) as exc:
        raise BuildProblem("options", f"{type(exc).__name__}: {exc}") from exc


def build_participant(spec: ParticipantSpec, base_dir: Path, run_id: str) -> Participant:
    """Build a local participant from its spec (`cosim serve` calls this on the remote side).

    Raises ``BuildProblem`` (a ValueError naming the spec field) if it cannot be built.
    """
    del run_id  # local participants need no run id; the signature matches the remote side's
    base_dir = Path(base_dir)
    if spec.kind == "fmu":
        return _build_fmu(spec, base_dir)
    if spec.kind == "python":
        return _build_python(spec, base_dir)
    if spec.kind == "plc":
        return _build_from_module("cosim.participants.plc", "PlcParticipant", spec, base_dir)
    return _build_from_module("cosim.participants.agent", "AgentParticipant", spec, base_dir)


def _build_remote(spec: ParticipantSpec, run_id: str) -> Participant:
    try:
        from cosim.transport.zenoh_client import RemoteParticipant
    except ImportError as exc:
        raise BuildProblem("transport", f"the zenoh transport is not available ({exc}); "
                           "use kind: local") from None
    return RemoteParticipant(spec=spec, run_id=run_id)


def build_all(scenario: Scenario, base_dir: Path, run_id: str,
              source: SourceMap | None = None) -> dict[str, Participant]:
    """Build every participant; raise one ScenarioError listing each that failed (and free the rest)."""
    source = source or SourceMap("scenario", {})
    built: dict[str, Participant] = {}
    problems: list[Problem] = []
    for i, spec in enumerate(scenario.participants):
        try:
            if spec.transport.kind == "zenoh":
                built[spec.name] = _build_remote(spec, run_id)
            else:
                built[spec.name] = build_participant(spec, base_dir, run_id)
        except BuildProblem as exc:
            problems.append(source.problem(("participants", i, exc.field), str(exc)))
        except CosimError as exc:
            problems.append(source.problem(("participants", i), str(exc)))
    problems += _shared_module_names(scenario, built, source)
    if problems:
        for participant in built.values():
            participant.terminate()
        raise ScenarioError(problems)
    return built


_LOADED_MODULES: dict[str, tuple[str, bytes]] = {}
"""pythonfmu module name -> (FMU file, hash of its code) of every pythonfmu FMU built in this process."""


def _module_code_digest(path: Path, module: str) -> bytes:
    with zipfile.ZipFile(path) as zf:
        try:
            return hashlib.sha256(zf.read(f"resources/{module}.py")).digest()
        except KeyError:
            return hashlib.sha256(Path(path).read_bytes()).digest()


def _shared_module_names(scenario: Scenario, built: dict[str, Participant],
                         source: SourceMap) -> list[Problem]:
    """Two different pythonfmu FMUs with one module name would silently share code in this process.

    pythonfmu imports the FMU's script by module name into the host interpreter; once a
    module of that name is imported, a second FMU with different code gets the first one's.
    """
    owner: dict[str, tuple[str, bytes]] = {}
    problems = []
    for i, spec in enumerate(scenario.participants):
        path = getattr(built.get(spec.name), "path", None)
        module = pythonfmu_module(path) if path is not None else None
        if module is None:
            continue
        digest = _module_code_digest(path, module)
        first = owner.setdefault(module, (spec.name, digest))
        earlier = _LOADED_MODULES.get(module)
        if first[1] != digest:
            problems.append(source.problem(
                ("participants", i, "source"),
                f"pythonfmu module '{module}' is also the module of participant '{first[0]}' but the FMUs "
                "differ; pythonfmu FMUs share this interpreter, so rename one script"))
        elif earlier is not None and earlier[1] != digest:
            problems.append(source.problem(
                ("participants", i, "source"),
                f"pythonfmu module '{module}' was already loaded in this process from {earlier[0]}, with "
                "different code; pythonfmu FMUs share the interpreter, so rename one script (or use a "
                "new process)"))
    if not problems:
        for module, (name, digest) in owner.items():
            path = built[name].path
            _LOADED_MODULES.setdefault(module, (str(path), digest))
    return problems
