"""Which engine made a result: a digest of the DEM engine's sources, for cache keys.

Contents, not git objects: an edited engine (committed or not, in a checkout or an installed copy)
must never be answered from a checkpoint or an evaluation made by another one.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENGINE_SOURCES = ("dem/__init__.py", "dem/errors.py", "dem/simulation.py", "dem/state.py", "dem/io.py",
                  "dem/materials.py", "dem/insertion.py", "dem/interaction.py", "dem/timestep.py",
                  "dem/probe.py", "dem/sorting.py", "dem/geometry", "dem/contact", "dem/kernels")
"""The files and folders (relative to the checkout) whose code steps, fills or sorts a simulation:
at least every module ``import dem.simulation`` loads (tests/dem/test_provenance.py)."""


def source_digest(paths: Iterable[str], root: Path = ROOT) -> str:
    """12 hex digits of SHA-1 over the path and contents of every ``.py`` file under ``paths``."""
    h = hashlib.sha1()
    for name in paths:
        p = root / name
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            if f.exists():
                h.update(f.relative_to(root).as_posix().encode())
                h.update(f.read_bytes())
    return h.hexdigest()[:12]


@functools.cache
def engine_version() -> str:
    """The digest of :data:`ENGINE_SOURCES` as this process runs them (read once)."""
    return source_digest(ENGINE_SOURCES)
