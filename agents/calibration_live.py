"""Live DEM evaluations for the calibration, with a disk cache shared between runs (reference 5.4).

``LiveEvaluator(static_scene, drum_scene)`` is an ``Evaluate``: params -> (static, dynamic) deg.
Every result is appended to a JSON-lines file whose name is a hash of everything that decides it:
the material (particle density after the cylinder fill included), both scene configs and the
code version (a hash of the sources of the scenes, the measurement and the materials, and the
last committed version of the DEM engine). A state already simulated under the same key is
read back instead of simulated again; this saves wall time only. The calibration's evaluation
COUNT is unaffected: the per-run ``agents.calibration.CachedEvaluator`` counts every distinct
state a run asks for, whether it came from the DEM or from this file (a result another run left
here still counts for this run).
"""

from __future__ import annotations

import atexit
import hashlib
import json
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

from dem.provenance import ENGINE_SOURCES, source_digest

ROOT = Path(__file__).resolve().parents[1]
CODE_FILES = ("dem/scenes/lifting_cylinder.py", "dem/scenes/rotating_drum.py", "dem/measure.py",
              "dem/calibration_materials.py", "dem/bodies_clumps.py")
"""The calibration's own sources."""
ENGINE = ENGINE_SOURCES
"""The DEM engine the evaluations ran on."""


def code_version(files: tuple[str, ...] = CODE_FILES, engine: tuple[str, ...] = ENGINE) -> str:
    """Hash of the contents of the calibration sources and of the DEM engine, as they run
    (:func:`dem.provenance.source_digest`: an edited engine is never answered from evaluations
    made by another one)."""
    return source_digest(files + engine, ROOT)


STARTUP_VERSION = code_version()
"""The code version when this module was imported (import it before the DEM runs: the engine in a
shared tree may be edited while a long run goes on; what runs is what was imported then)."""


def _key(params: dict[str, float]) -> str:
    return json.dumps({k: round(float(v), 9) for k, v in sorted(params.items())})


def _detail(scene, params: dict[str, float]) -> tuple[dict, float]:
    """(every reading, the config's reading) of one scene run; a scene without
    ``evaluate_detail`` gives its one angle."""
    if not hasattr(scene, "evaluate_detail"):
        a = float(scene.evaluate(params))
        return {}, a
    det = scene.evaluate_detail(params)
    return det, float(det[scene.cfg.measure])


_POOL: ProcessPoolExecutor | None = None


WORKERS = 1
"""Worker processes of a concurrent evaluation: the drum runs there. The heaps stay in the calling
process one after the other: on two cores the evaluation then takes the longer of the two scenes
(51.6 CPU s of heaps against 44 of drum); heap 1 in a second worker would share the two cores
three ways and finish the drum later (~57 s)."""


def _workers() -> ProcessPoolExecutor:
    """Worker processes (spawned: a clean numba/OpenMP runtime), kept for every evaluation."""
    global _POOL
    if _POOL is None:
        _POOL = ProcessPoolExecutor(max_workers=WORKERS, mp_context=multiprocessing.get_context("spawn"))
        atexit.register(_POOL.shutdown, cancel_futures=True)
    return _POOL


def _same_code(version: str) -> None:
    """A worker must run the code this process imported (in a shared tree the engine may have been
    edited since: its fills and angles would be another engine's)."""
    if version != STARTUP_VERSION:
        raise RuntimeError(f"calibration worker process runs code version {version}, this process "
                           f"{STARTUP_VERSION}: the DEM engine or the scenes were edited after this run "
                           "started; run from a frozen checkout (git worktree) or with concurrent=False")


def _detail_and_pid(scene, params: dict[str, float]) -> tuple[dict, float, int, float, float]:
    """(readings, angle, pid, wall s, CPU s) of one scene run, in whichever process runs it."""
    t0, c0 = time.perf_counter(), time.process_time()
    det, angle = _detail(scene, params)
    return det, angle, os.getpid(), time.perf_counter() - t0, time.process_time() - c0


def _worker_detail(scene, params: dict[str, float]) -> tuple[tuple[dict, float, int, float, float], str]:
    return _detail_and_pid(scene, params), STARTUP_VERSION


class LiveEvaluator:
    """The two live scenes of one material as an ``Evaluate``, cached on disk (see the module doc).

    ``concurrent``: the drum runs in a worker process while this one runs the heaps (the scenes are
    independent fills; on two cores an evaluation then takes the longer of the two, not their
    sum). Every scene runs the serial engine either way, so the angles are the same."""

    def __init__(self, static, drum, cache_dir: Path | str = "results/calibration_cache",
                 run_id: str = "", use_cache: bool = True, concurrent: bool = False):
        self.static, self.drum = static, drum
        self.concurrent = concurrent
        self.drum_pid = 0
        """The process that ran the last drum (this one's when not ``concurrent``)."""
        self.last_times: dict[str, float] = {}
        """Wall and CPU seconds of each scene in the last simulated evaluation."""
        self.run_id = run_id or f"{os.getpid()}-{time.time():.0f}"
        self.version = STARTUP_VERSION
        blob = json.dumps({"material": static.bulk.provenance(), "static": asdict(static.cfg),
                           "dynamic": asdict(drum.cfg), "code": self.version}, sort_keys=True, default=str)
        self.key = hashlib.sha1(blob.encode()).hexdigest()[:12]
        self.path = Path(cache_dir) / f"evals_{static.bulk.name}_{self.key}.jsonl"
        self.use_cache = use_cache
        self.simulated = 0
        """Evaluations this process ran in the DEM (the rest came from the file)."""
        self.from_disk = 0
        self.wall_s = 0.0
        self._known: dict[str, tuple[float, float]] = {}
        if use_cache and not self.path.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(json.dumps({"header": json.loads(blob)}) + "\n")

    def _reload(self) -> None:
        if not (self.use_cache and self.path.exists()):
            return
        for line in self.path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:  # a line another process is still writing
                continue
            if "params" in row:
                self._known[_key(row["params"])] = (float(row["static_deg"]), float(row["dynamic_deg"]))

    def cached(self, params: dict[str, float]) -> tuple[float, float] | None:
        """The angles of ``params`` if this cache (or another process, meanwhile) has them; None otherwise."""
        k = _key(params)
        if k not in self._known:
            self._reload()
        return self._known.get(k)

    def __call__(self, params: dict[str, float]) -> tuple[float, float]:
        k = _key(params)
        if k not in self._known:
            self._reload()  # another run may have simulated it meanwhile
        if k in self._known:
            self.from_disk += 1
            return self._known[k]
        t0 = time.perf_counter()
        drum = _workers().submit(_worker_detail, self.drum, params) if self.concurrent else None
        sd, s, _, static_s, static_cpu = _detail_and_pid(self.static, params)
        if drum:
            (dd, d, self.drum_pid, drum_s, drum_cpu), version = drum.result()
            _same_code(version)
        else:
            dd, d, self.drum_pid, drum_s, drum_cpu = _detail_and_pid(self.drum, params)
        dt = time.perf_counter() - t0
        self.last_times = {"static_s": static_s, "static_cpu_s": static_cpu, "drum_s": drum_s,
                           "drum_cpu_s": drum_cpu, "wall_s": dt}
        self.simulated += 1
        self.wall_s += dt
        self._known[k] = (s, d)
        if self.use_cache:
            # every reading of both scenes (the other definitions cost nothing more), for comparisons
            other = {f"static_{k}": v for k, v in sd.items() if k != "n_particles"}
            other.update({f"dynamic_{k}": v for k, v in dd.items() if k != "n_particles"})
            row = {"params": params, "static_deg": s, "dynamic_deg": d, "wall_s": round(dt, 2),
                   "run": self.run_id, "readings": other}
            with open(self.path, "a") as fh:  # one short line per append: safe between processes
                fh.write(json.dumps(row) + "\n")
        return s, d

    def __len__(self) -> int:
        self._reload()
        return len(self._known)
