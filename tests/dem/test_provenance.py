"""The engine digest covers every module the engine runs (a split-out module is not forgotten)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from dem.provenance import ENGINE_SOURCES, ROOT, source_digest

LOADED = """
import json, sys
from pathlib import Path
import dem.simulation
root = Path(sys.argv[1])
print(json.dumps(sorted(Path(m.__file__).resolve().relative_to(root).as_posix()
                        for n, m in sys.modules.items()
                        if (n == "dem" or n.startswith("dem.")) and getattr(m, "__file__", None))))
"""


def test_every_module_the_engine_imports_is_in_its_digest():
    out = subprocess.run([sys.executable, "-c", LOADED, str(ROOT)], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    loaded = json.loads(out.stdout)
    assert "dem/kernels/forces.py" in loaded  # the probe sees the engine's own modules
    covered = [f for f in loaded if any(f == s or f.startswith(s + "/") for s in ENGINE_SOURCES)]
    assert covered == loaded, f"add to dem.provenance.ENGINE_SOURCES: {sorted(set(loaded) - set(covered))}"


def test_the_digest_changes_with_a_file_and_not_without(tmp_path: Path):
    (tmp_path / "dem").mkdir()
    f = tmp_path / "dem" / "a.py"
    f.write_text("x = 1\n")
    before = source_digest(["dem"], tmp_path)
    assert source_digest(["dem"], tmp_path) == before
    f.write_text("x = 2\n")
    assert source_digest(["dem"], tmp_path) != before
