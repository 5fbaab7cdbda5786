"""Build the compiled first-order-lag FMU (tests/resources/lag/) with gcc.

``build_lag_fmu(out_dir)`` compiles ``lag.c`` against fmpy's FMI 2.0 headers and zips it
with its modelDescription.xml into ``out_dir/lag.fmu`` (layout of the Reference FMUs:
``binaries/linux64/lag.so``, ``sources/lag.c``). The result is cached: it is rebuilt only
when the source, the model description or the compiler flags change.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import fmpy

SOURCE_DIR = Path(__file__).resolve().parent / "lag"
MODEL_IDENTIFIER = "lag"
CFLAGS = ["-O2", "-shared", "-fPIC", "-std=c99", "-Wall", "-Wextra", "-Werror"]


class FmuBuildError(RuntimeError):
    """gcc is missing or failed; the message carries its output."""


def _fingerprint() -> str:
    digest = hashlib.sha256(" ".join(CFLAGS).encode())
    for name in ("lag.c", "modelDescription.xml"):
        digest.update((SOURCE_DIR / name).read_bytes())
    return digest.hexdigest()[:16]


def build_lag_fmu(out_dir: Path) -> Path:
    """Return ``out_dir/lag.fmu``, compiling it first unless an identical build is there."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu_path = out_dir / f"{MODEL_IDENTIFIER}.fmu"
    stamp = out_dir / f"{MODEL_IDENTIFIER}.fmu.sha"
    fingerprint = _fingerprint()
    if fmu_path.exists() and stamp.exists() and stamp.read_text() == fingerprint:
        return fmu_path

    gcc = shutil.which("gcc")
    if gcc is None:
        raise FmuBuildError("gcc not found on PATH: install gcc to build tests/resources/lag/lag.c")
    headers = Path(fmpy.__file__).parent / "c-code"
    with tempfile.TemporaryDirectory() as tmp:
        library = Path(tmp) / f"{MODEL_IDENTIFIER}.so"
        cmd = [gcc, *CFLAGS, f"-I{headers}", "-o", str(library), str(SOURCE_DIR / "lag.c"), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise FmuBuildError(f"gcc failed on {SOURCE_DIR / 'lag.c'}:\n{proc.stderr}")
        partial = fmu_path.with_suffix(".fmu.part")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.write(SOURCE_DIR / "modelDescription.xml", "modelDescription.xml")
            zf.write(library, f"binaries/linux64/{MODEL_IDENTIFIER}.so")
            zf.write(SOURCE_DIR / "lag.c", f"sources/{MODEL_IDENTIFIER}.c")
        partial.replace(fmu_path)  # atomic: a concurrent reader never sees half a zip
    stamp.write_text(fingerprint)
    return fmu_path
