"""Checkpoints: the whole simulation state in one .npz, continuable bitwise in a new process.

Saved: particle arrays, forces (the next half kick needs them), neighbour rows and contact
history (both buffers), wall table and wall history, step counters, materials, and the
``state_dict`` of every geometry and interaction (pickled). Analytic walls are rebuilt from
their table rows; Python geometries and interactions are passed in fresh, in the same order,
and get their state back through ``load_state_dict``.
"""

from __future__ import annotations

import json
import os
import pickle
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dem.errors import DemError
from dem.geometry.cylinder import Cylinder
from dem.geometry.plane import AnalyticWall, Plane
from dem.kernels import forces as K
from dem.materials import Materials

FORMAT = 1


def _blob(obj) -> np.ndarray:
    return np.frombuffer(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL), dtype=np.uint8)


def save_checkpoint(sim, path) -> None:
    """Write to a path (atomically) or to a binary file object (e.g. io.BytesIO, for FMU states)."""
    st, n = sim.state, sim.state.n
    order = [("wall", sim.walls.index(g)) if g in sim.walls else ("python", type(g).__name__)
             for g in sim.geometries]
    pygeoms = [g for g in sim.geometries if g not in sim.walls]
    meta = {"format": FORMAT, "dt": sim.dt, "t0": sim._t0, "steps_done": sim.steps_done, "skin": sim.skin,
            "k": sim._k, "nchunks": sim.nchunks, "parallel": sim.parallel, "forces_ready": sim._forces_ready,
            "materials": sim.materials.state_dict(), "order": order,
            "wall_names": [w.name for w in sim.walls],
            "interactions": [type(i).__name__ for i in sim.interactions],
            "domain": None if sim.domain is None else [list(sim.domain[0]), list(sim.domain[1])]}
    arrays = {f"p_{k}": v for k, v in st.arrays().items()}
    arrays.update(nbr2=sim._nbr2[:, :n], cnt2=sim._cnt2[:, :n], ht2=sim._ht2[:, :n], hr2=sim._hr2[:, :n],
                  x0=sim._x0[:n], ctl=sim.ctl, walls=sim._wall_table, hwt=sim._hwt[:n], hwr=sim._hwr[:n],
                  wmask=sim._wmask[:n], wref=sim._wref,
                  gravity=sim.gravity, meta=np.array(json.dumps(meta)),
                  geom_state=_blob([g.state_dict() for g in pygeoms]),
                  inter_state=_blob([i.state_dict() for i in sim.interactions]))
    if hasattr(path, "write"):
        np.savez(path, **arrays)
        return
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)  # a crash mid-write never leaves a truncated checkpoint


def _wall_from_row(row: np.ndarray, name: str) -> AnalyticWall:
    kind = int(row[K.W_KIND])
    cls = Plane if kind == K.KIND_PLANE else Cylinder
    wall = cls.__new__(cls)
    AnalyticWall.__init__(wall, name, int(row[K.W_MTYPE]), kind)
    wall.row[:] = row
    return wall


def load_checkpoint(cls, path, geometries: Sequence = (), interactions: Sequence = (), threads=None):
    if not hasattr(path, "read"):
        path = Path(path)
        if not path.exists():
            raise DemError(f"{path}: no such checkpoint; write one with sim.save(path)")
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data["meta"]))
    if meta.get("format") != FORMAT:
        raise DemError(f"{path}: checkpoint format {meta.get('format')} is not {FORMAT}; re-create it")
    n_py = sum(1 for kind, _ in meta["order"] if kind == "python")
    problems = []
    if len(geometries) != n_py:
        names = [c for k, c in meta["order"] if k == "python"]
        problems.append(f"it holds {n_py} Python geometries {names}, "
                        f"{len(geometries)} were passed (geometries=...)")
    if len(interactions) != len(meta["interactions"]):
        problems.append(f"it holds interactions {meta['interactions']}, {len(interactions)} were passed "
                        "(interactions=...)")
    if problems:
        raise DemError(f"{path}: " + "; ".join(problems) + "; build them as before and pass them in order")
    materials = Materials.from_state_dict(meta["materials"])
    sim = cls(meta["dt"], materials, gravity=data["gravity"], domain=meta["domain"], skin=meta["skin"],
              threads=threads, parallel=meta.get("parallel"))
    if sim.nchunks != meta["nchunks"]:
        problems.append(f"saved with {meta['nchunks']} threads, now {sim.nchunks}: results continue, "
                        "but not bitwise (pass threads=...)")
    st = sim.state
    st.load_arrays({k[2:]: v for k, v in data.items() if k.startswith("p_")})
    py_iter = iter(geometries)
    for kind, ref in meta["order"]:
        if kind == "wall":
            sim.add_geometry(_wall_from_row(data["walls"][ref], meta["wall_names"][ref]))
        else:
            sim.add_geometry(next(py_iter))
    for inter in interactions:
        sim.add_interaction(inter)
    n = st.n
    sim._alloc(st.capacity, int(meta["k"]))
    sim._nbr2[:, :n], sim._cnt2[:, :n] = data["nbr2"], data["cnt2"]
    sim._ht2[:, :n], sim._hr2[:, :n], sim._x0[:n] = data["ht2"], data["hr2"], data["x0"]
    sim._hwt[:n], sim._hwr[:n] = data["hwt"], data["hwr"]
    if "wmask" in data:
        sim._wmask[:n], sim._wref[:] = data["wmask"], data["wref"]
    else:  # written before wall candidate masks existed: rebuild at the next step
        sim.request_rebuild()
    sim.ctl[:] = data["ctl"]
    sim._wall_table[:] = data["walls"]
    sim.steps_done, sim._t0 = int(meta["steps_done"]), float(meta["t0"])
    sim._forces_ready = bool(meta["forces_ready"])
    pyg = [g for g in sim.geometries if g not in sim.walls]
    for g, s in zip(pyg, pickle.loads(data["geom_state"].tobytes()), strict=True):
        g.load_state_dict(s)
    for i, s in zip(sim.interactions, pickle.loads(data["inter_state"].tobytes()), strict=True):
        i.load_state_dict(s)
    if problems:
        import warnings

        from dem.errors import DemWarning

        warnings.warn(f"{path}: " + "; ".join(problems), DemWarning, stacklevel=3)
    return sim
