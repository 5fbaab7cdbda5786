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
import re
import shutil
import tempfile
import zipfile
from pathlib import Path

from cosim.errors import CosimError, Problem, ScenarioError
from cosim.participant import Participant
from cosim.scenario import ParticipantSpec, Scenario, SourceMap

_PYTHONFMU3_IMPORT = re.compile(rb"^[ \t]*(?:from|import)[ \t]+pythonfmu3\b", re.MULTILINE)

VALIDATE_CONNECT_S = 3.0
"""s, how long `cosim validate` (and a report of a broken file) waits for the server of a served
participant; a running one answers within ~0.1 s, while a run waits its transport.timeout_s."""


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
    # FMI 3.0 if the script imports pythonfmu3 (a mere mention, in a comment say, does not count)
    tool = "pythonfmu3" if _PYTHONFMU3_IMPORT.search(text) else "pythonfmu"
    from importlib.metadata import version

    # the builder's version is part of the key: its embedded wrapper binary changes with it
    digest = hashlib.sha256(text + f"{tool}=={version(tool)}".encode())
    for extra in [*project_files, *_sibling_imports(script, text, project_files)]:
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
                handle_state=_offers_state(script, text), project_files=tuple(project_files))
        except FmuBuildError as exc:
            raise BuildProblem("source", str(exc)) from exc
        part = target.with_suffix(f".{os.getpid()}.part")
        shutil.copyfile(built, part)
        os.replace(part, target)  # atomic: a parallel build of the same script is harmless
    return target


def _sibling_imports(script: Path, text: bytes, known: list[Path]) -> list[Path]:
    """Modules of the script's own package that it imports (``from fmu.fmu_vars import ...`` in
    fmu/dem_fmu.py): they shape its model description, so they belong in the build's key even
    where a spec forgets to list them as project_files (a served copy of the spec, say)."""
    import ast

    try:
        tree = ast.parse(text)
    except SyntaxError:
        return []  # the builder reports it
    package, found = script.parent, []
    for node in ast.walk(tree):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
        for name in names:
            parts = name.split(".")
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                rest = parts if name else []
            elif parts[0] == package.name and len(parts) > 1:
                rest = parts[1:]
            else:
                continue
            path = package.joinpath(*rest).with_suffix(".py")
            if path.is_file() and path not in known and path not in found and path != script:
                found.append(path)
    return sorted(found)


_STATE_PROBE = """
import importlib.util, sys
spec = importlib.util.spec_from_file_location("_cosim_state_probe", sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
def own(cls):  # defined by the script or a class it builds on, not by pythonfmu's default
    for base in cls.__mro__:
        if "_get_fmu_state" in vars(base):
            return not base.__module__.startswith(("pythonfmu", "pythonfmu3"))
    return False
slaves = [c for c in vars(module).values() if isinstance(c, type) and c.__module__ == module.__name__
          and any(b.__name__ in ("Fmi2Slave", "Fmi3Slave") for b in c.__mro__)]
print(int(any(own(c) for c in slaves)))
"""


def _offers_state(script: Path, text: bytes) -> bool:
    """Whether the script's slave class defines ``_get_fmu_state`` itself or through a base of ours.

    Asked of a fresh interpreter (importing the script here would shadow the FMU's own copy
    later); if the script cannot even be imported there, the builder will say why, so the text
    decides.
    """
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _STATE_PROBE, str(script)], capture_output=True, text=True,
                          timeout=120, cwd=script.parent)
    if proc.returncode == 0 and proc.stdout.strip() in ("0", "1"):
        return proc.stdout.strip() == "1"
    return b"def _get_fmu_state" in text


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


def _build_remote(spec: ParticipantSpec, run_id: str, connect_timeout_s: float | None) -> Participant:
    """A proxy of a served participant, which has answered ``describe`` (so it is reachable)."""
    try:
        from cosim.transport.zenoh_client import RemoteParticipant
    except ImportError as exc:
        raise BuildProblem("transport", f"the zenoh transport is not available ({exc}); "
                           "use kind: local") from None
    timeout = spec.transport.timeout_s if connect_timeout_s is None else min(connect_timeout_s,
                                                                            spec.transport.timeout_s)
    remote = RemoteParticipant(spec=spec, run_id=run_id, connect_timeout_s=timeout)
    try:
        remote.variables()
    except CosimError as exc:
        remote.close()
        raise BuildProblem("transport.endpoint", str(exc)) from None
    return remote


def build_all(scenario: Scenario, base_dir: Path, run_id: str, source: SourceMap | None = None,
              connect_timeout_s: float | None = None) -> dict[str, Participant]:
    """Build every participant; raise one ScenarioError listing each that failed (and free the rest).

    ``connect_timeout_s`` caps the wait for each served participant's server (`cosim validate`
    asks for a short one; a run waits each participant's ``transport.timeout_s``).
    """
    source = source or SourceMap("scenario", {})
    built: dict[str, Participant] = {}
    problems: list[Problem] = []
    for i, spec in enumerate(scenario.participants):
        try:
            if spec.transport.kind == "zenoh":
                built[spec.name] = _build_remote(spec, run_id, connect_timeout_s)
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
