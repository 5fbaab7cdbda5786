"""Looking at the PSM twin: VTK frames for ParaView and a PNG with a top and a side view.

VTK: ``film.vtp`` (spheres: radius, velocity, frozen flag), ``parcel.vtp`` and
``effector<i>.vtp`` (triangle meshes), collected over time in .pvd series by
``PsmVtkSeries``. The PNG needs only matplotlib.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dem.bodies import _matrix
from dem.vtk import PvdSeries, write_mesh, write_particles

if TYPE_CHECKING:
    from dem.scenes.psm import PsmScene

_BOX_FACES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                       [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])


def parcel_mesh(scene: PsmScene, b: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) m and faces (12, 3) of parcel b's outer box (edges drawn sharp)."""
    half = scene.parcels.core[b] + scene.parcels.rounding[b]
    signs = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                      [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=np.float64)
    verts = (signs * half) @ _matrix(scene.parcels.quat[b]).T + scene.parcels.pos[b]
    return verts, _BOX_FACES


def effector_mesh(scene: PsmScene, i: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and faces of effector i's triangles in their current pose (m)."""
    tri = scene.tri[i]
    return tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3)


def write_vtk(scene: PsmScene, directory: str | Path, tag: str = "") -> list[Path]:
    """Write the film, the parcels and the effectors of the current state; returns the files."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = [write_particles(d / f"film{tag}.vtp", scene.x, scene.radius, v=scene.v, omega=scene.omega,
                           mtype=scene.mtype, extra={"frozen": scene.flags.astype(np.int32)})]
    for b in range(len(scene.parcels)):
        out.append(write_mesh(d / f"parcel{b}{tag}.vtp", *parcel_mesh(scene, b)))
    for i in range(len(scene.mpos)):
        out.append(write_mesh(d / f"effector{i}{tag}.vtp", *effector_mesh(scene, i)))
    return out


class PsmVtkSeries:
    """Frames over time: one .pvd per part (film, parcel0, effector0, ...) in ``directory``."""

    def __init__(self, directory: str | Path):
        self.dir = Path(directory)
        self.frames = 0
        self.series: dict[str, PvdSeries] = {}

    def write(self, scene: PsmScene) -> list[Path]:
        files = write_vtk(scene, self.dir / "frames", tag=f"_{self.frames:05d}")
        for f in files:
            part = f.stem.rsplit("_", 1)[0]
            pvd = self.series.setdefault(part, PvdSeries(self.dir / f"{part}.pvd"))
            pvd.add(scene.time, f.relative_to(self.dir))
        self.frames += 1
        return files


def plot_png(scene: PsmScene, path: str | Path, title: str | None = None) -> Path:
    """Top (X-Y) and side (X-Z) views of the scene as a PNG (film coloured by height)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, side) = plt.subplots(2, 1, figsize=(11, 6.5), layout="constrained",
                                    gridspec_kw={"height_ratios": [1, 1.4]})
    x = scene.x
    sc = top.scatter(x[:, 0], x[:, 1], c=x[:, 2], s=4, cmap="viridis")
    fig.colorbar(sc, ax=[top, side], label="film z (m)", shrink=0.7)
    mid = np.abs(x[:, 1] - x[:, 1].mean()) <= 0.5 * scene.params.particle_diameter_m + 1e-9
    side.plot(x[mid, 0], x[mid, 2], ".", ms=3, color="tab:green", label="film (middle row)")
    for b in range(len(scene.parcels)):
        v, _ = parcel_mesh(scene, b)
        for ax, k in ((top, 1), (side, 2)):
            ring = v[[0, 1, 2, 3, 0]] if k == 1 else v[[0, 1, 5, 4, 0]]
            ax.plot(ring[:, 0], ring[:, k], "-", color="tab:brown", lw=1.5,
                    label="parcel" if (b == 0 and k == 2) else None)
    for i in range(len(scene.mpos)):
        pts = scene.tri[i].reshape(-1, 3)
        for ax, k in ((top, 1), (side, 2)):
            ax.plot(pts[:, 0], pts[:, k], ".", ms=1.5, color="tab:red")
        side.plot([], [], "s", color="tab:red", label="effector" if i == 0 else None)
    top.set_ylabel("y (m)")
    top.set_xlabel("x (m)")
    side.set_xlabel("x (m)")
    side.set_ylabel("z (m)")
    side.legend(loc="lower left", fontsize=8)
    for ax in (top, side):
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    top.set_title(title or f"PSM twin at t = {scene.time:.2f} s ({scene.n_film} film spheres)")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
