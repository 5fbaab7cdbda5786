"""Build the pythonfmu FMUs of dem-cosim into ``fmu/build/``.

An FMU made by pythonfmu carries only its slave script (and a copy of pythonfmu) in
``resources/``; it runs inside the host's Python interpreter and imports ``fmu.actuator``
and ``dem`` from the environment where dem-cosim is installed. So a change in those
packages takes effect without a rebuild; only a change of the slave script (or of the
files that shape its model description) needs one, and that is what the source hash in
``<name>.fmu.sha256`` tracks.

Every slave script has its own module name (``actuator_fmu``, ``dem_fmu``, ...): FMUs
share the host interpreter, and two scripts with one name would shadow each other.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from cosim.errors import CosimError

FMU_DIR = Path(__file__).resolve().parent
DEFAULT_OUT_DIR = FMU_DIR / "build"


class FmuBuildError(CosimError):
    """An FMU could not be built; names the script and what to do."""


@dataclass(frozen=True)
class FmuSource:
    """One FMU that ``cosim build-fmus`` writes."""

    name: str
    """File stem of the FMU in the output folder (``actuator`` -> ``actuator.fmu``)."""
    script: Path
    """The pythonfmu slave script (its module name must be unique among our FMUs)."""
    fmi_version: str = "2.0"
    depends: tuple[Path, ...] = ()
    """Further files whose change alters the model description (hashed with the script)."""


def _sources() -> dict[str, FmuSource]:
    here = FMU_DIR
    vars_ = here / "fmu_vars.py"
    actuator = (here / "actuator.py", vars_)
    return {
        "actuator": FmuSource("actuator", here / "actuator_fmu.py", "2.0", actuator),
        "dem": FmuSource("dem", here / "dem_fmu.py", "2.0", (here / "dem_scenes.py", vars_)),
        "actuator3": FmuSource("actuator3", here / "actuator_fmu3.py", "3.0",
                               (*actuator, here / "actuator_fmu.py")),
        "dem3": FmuSource("dem3", here / "dem_fmu3.py", "3.0",
                          (here / "dem_scenes.py", vars_, here / "dem_fmu.py")),
    }


FMU_SOURCES: dict[str, FmuSource] = _sources()
"""The FMUs of the project, by name; ``cosim build-fmus`` builds all of them."""

# Every FMU here keeps its whole state (the DEM FMU a checkpoint) in FMI get/set FMU
# state, serialisable so a state can cross a process boundary over zenoh: hence the
# builder's --handle-state --serialize-state in _run_builder.


def resolve_source(name_or_source: str | Path) -> FmuSource:
    """Turn an FMU name (``actuator``) or the path of a slave script into an ``FmuSource``."""
    key = str(name_or_source)
    if key in FMU_SOURCES:
        return FMU_SOURCES[key]
    path = Path(name_or_source)
    if path.suffix != ".py":
        known = ", ".join(sorted(FMU_SOURCES))
        raise FmuBuildError(
            f"unknown FMU '{key}': give one of {known} or the path of a pythonfmu slave script (*.py)"
        )
    if not path.is_file():
        raise FmuBuildError(f"{path}: no such slave script; check the path")
    text = path.read_text(encoding="utf-8")
    # FMI 3.0 if the script imports pythonfmu3 (a mention in a comment does not count)
    version = "3.0" if re.search(r"^[ \t]*(?:from|import)[ \t]+pythonfmu3\b", text, re.MULTILINE) else "2.0"
    return FmuSource(path.stem, path.resolve(), version)


def source_hash(source: FmuSource) -> str:
    """SHA-256 over the script, its description dependencies and the pythonfmu version."""
    import pythonfmu
    import pythonfmu3

    digest = hashlib.sha256()
    digest.update(f"pythonfmu {pythonfmu.__version__} pythonfmu3 {pythonfmu3.__version__}".encode())
    for path in (source.script, *source.depends):
        digest.update(path.name.encode())
        digest.update(path.read_bytes() if path.is_file() else b"<missing>")
    return digest.hexdigest()


def fmu_path(name: str, out_dir: Path | None = None) -> Path:
    """Where ``build_fmu(name)`` puts its FMU."""
    return Path(out_dir or DEFAULT_OUT_DIR) / f"{name}.fmu"


def is_up_to_date(source: FmuSource, out_dir: Path | None = None) -> bool:
    """Whether the FMU exists and was built from the current sources."""
    target = fmu_path(source.name, out_dir)
    stamp = target.with_name(target.name + ".sha256")
    return target.is_file() and stamp.is_file() and stamp.read_text().strip() == source_hash(source)


def build_fmu(name_or_source: str | Path, out_dir: Path | None = None, force: bool = False) -> Path:
    """Build one FMU (by name or script path) into ``out_dir``; skip it when up to date.

    Returns the path of the ``.fmu``. The file is written under a temporary name and
    moved into place, so a concurrent reader never sees half an archive.
    """
    source = resolve_source(name_or_source)
    out = Path(out_dir or DEFAULT_OUT_DIR)
    target = fmu_path(source.name, out)
    if not source.script.is_file():
        raise FmuBuildError(f"{source.script}: slave script of FMU '{source.name}' is missing")
    if not force and is_up_to_date(source, out):
        return target
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"build_{source.name}_") as tmp:
        staging = Path(tmp) / "src"
        staging.mkdir()
        # Stage the script alone: the builder puts the script's folder on sys.path, where
        # fmu/cli.py, fmu/build.py, ... would shadow top-level modules of the same names.
        script = staging / source.script.name
        shutil.copy2(source.script, script)
        built = _run_builder(source, script, Path(tmp) / "out")
        partial = target.with_name(f".{target.name}.{os.getpid()}.part")
        shutil.copy2(built, partial)
        os.replace(partial, target)
    target.with_name(target.name + ".sha256").write_text(source_hash(source) + "\n")
    return target


def _run_builder(source: FmuSource, script: Path, dest: Path) -> Path:
    """Build a staged copy of ``source``'s script; errors name the original script."""
    label = f"{source.script}: FMU '{source.name}'"
    return run_pythonfmu_builder(script, dest, source.fmi_version, label=label)


def run_pythonfmu_builder(script: Path, dest: Path, fmi_version: str, *, handle_state: bool = True,
                          project_files: tuple[Path, ...] = (), label: str | None = None) -> Path:
    """Run pythonfmu's (FMI 2.0) or pythonfmu3's (FMI 3.0) builder in a fresh interpreter.

    Not in this one: a pythonfmu FMU that ran here earlier has put the copy of pythonfmu
    inside its resources (which lacks the wrapper binaries) first on ``sys.path``, and a
    build through that copy silently makes an FMU with no ``binaries/`` folder. Returns the
    ``.fmu`` written into ``dest`` (created); raises ``FmuBuildError`` naming ``label``.
    """
    tool = "pythonfmu3" if fmi_version == "3.0" else "pythonfmu"
    dest.mkdir(parents=True, exist_ok=True)
    state = ["--handle-state", "--serialize-state"] if handle_state else []
    cmd = [sys.executable, "-m", tool, "build", "-f", str(script), "-d", str(dest), *state,
           *map(str, project_files)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=dest, timeout=300)
    built = sorted(dest.glob("*.fmu"))
    if proc.returncode != 0 or len(built) != 1:
        tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
        raise FmuBuildError(
            f"{label or script}: {tool} could not build it: {tail}. "
            "Import the script in Python to see the full traceback."
        )
    return built[0]


def build_all(out_dir: Path | None = None, force: bool = False,
              names: list[str] | None = None) -> dict[str, tuple[Path, bool]]:
    """Build every FMU of ``FMU_SOURCES`` (or ``names``): {name: (path, rebuilt)}."""
    results: dict[str, tuple[Path, bool]] = {}
    for name in names or list(FMU_SOURCES):
        source = resolve_source(name)
        fresh = not force and is_up_to_date(source, out_dir)
        results[name] = (build_fmu(name, out_dir, force=force), not fresh)
    return results
