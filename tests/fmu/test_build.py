"""`cosim build-fmus` and fmu.build: builds, skips unchanged sources, rebuilds changed ones.

    fmu/*_fmu*.py --pythonfmu(3)--> <out>/<name>.fmu + <name>.fmu.sha256
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from fmu.build import FMU_SOURCES, FmuBuildError, FmuSource, build_fmu, is_up_to_date, source_hash


def test_cli_builds_every_fmu_then_reports_them_up_to_date(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "cosim.cli", "build-fmus", "--out-dir", str(tmp_path)]
    first = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    for name in FMU_SOURCES:
        assert validate_fmu(str(tmp_path / f"{name}.fmu")) == []
        assert f"{name}" in first.stdout
    assert first.stdout.count(" built ") == len(FMU_SOURCES)
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0 and second.stdout.count("up to date") == len(FMU_SOURCES)


def test_a_changed_script_is_rebuilt_and_an_unchanged_one_is_not(tmp_path: Path) -> None:
    script = tmp_path / "src" / "actuator_fmu.py"
    script.parent.mkdir()
    shutil.copy2(FMU_SOURCES["actuator"].script, script)
    source = FmuSource("act", script, "2.0")
    out = tmp_path / "out"
    loaded = sys.modules.get("actuator_fmu")  # an FMU run earlier in this process may have imported it
    path = build_fmu(script, out_dir=out)
    assert path == out / "actuator_fmu.fmu" and is_up_to_date(FmuSource("actuator_fmu", script), out)
    stamp = path.stat().st_mtime_ns
    assert build_fmu(script, out_dir=out).stat().st_mtime_ns == stamp  # skipped
    before = source_hash(source)
    script.write_text(script.read_text() + "\n# a comment changes the hash\n")
    assert source_hash(source) != before
    assert not is_up_to_date(FmuSource("actuator_fmu", script), out)
    assert build_fmu(script, out_dir=out).stat().st_mtime_ns != stamp  # rebuilt
    import zipfile

    with zipfile.ZipFile(path) as zf:  # with its wrapper binary, even after FMUs ran in this process
        assert "binaries/linux64/ActuatorFmu.so" in zf.namelist()
    assert sys.modules.get("actuator_fmu") is loaded  # the builder's import did not leak into this process


def test_bad_names_and_paths_say_what_to_give() -> None:
    with pytest.raises(FmuBuildError, match="unknown FMU 'dme': give one of actuator, actuator3, dem, dem3"):
        build_fmu("dme")
    with pytest.raises(FmuBuildError, match="no such slave script"):
        build_fmu("missing/slave.py")


def test_a_stale_model_description_is_refused_at_instantiation(fmu_dir: Path, tmp_path: Path) -> None:
    """An FMU whose modelDescription.xml no longer matches the installed variable table."""
    import zipfile

    unzip = tmp_path / "stale"
    with zipfile.ZipFile(fmu_dir / "actuator.fmu") as zf:
        zf.extractall(unzip)
    md_path = unzip / "modelDescription.xml"
    md_path.write_text(md_path.read_text().replace('name="at_rest"', 'name="at_rest_old"'))
    code = (
        "import fmpy, sys\n"
        "from fmpy.fmi2 import FMU2Slave\n"
        "md = fmpy.read_model_description(sys.argv[1] + '/modelDescription.xml')\n"
        "f = FMU2Slave(guid=md.guid, unzipDirectory=sys.argv[1],\n"
        "              modelIdentifier=md.coSimulation.modelIdentifier, instanceName='a')\n"
        "try:\n"
        "    f.instantiate(loggingOn=True)\n"
        "    print('INSTANTIATED')\n"
        "except Exception as exc:\n"
        "    print('REFUSED', exc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(unzip)], capture_output=True, text=True,
                          timeout=120)
    assert "REFUSED" in proc.stdout and "INSTANTIATED" not in proc.stdout
    assert "actuator_fmu.py: this FMU was built from another variable table" in proc.stdout + proc.stderr
