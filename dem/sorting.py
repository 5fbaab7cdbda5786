"""Renumbering a simulation's particles in cell order (Simulation.sort_particles), histories kept.

Neighbours that lie near in memory make the pair pass's partner loads cache hits: a 50,000 bed
steps ~20 % faster sorted (kernels/PERFORMANCE.md). LAMMPS sorts its atoms the same way.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from dem.errors import DemError
from dem.kernels import driver, neighbours

if TYPE_CHECKING:
    from dem.simulation import Simulation


def sort_particles(sim: Simulation) -> np.ndarray:
    """Renumber sim's particles in cell order; returns ``order`` (new k is old order[k]).

    The contact and wall histories move along; see Simulation.sort_particles.
    """
    if sim._has_python_hooks:
        raise DemError("sort_particles: meshes or interactions keep particle indices; sort after "
                       "inserting the particles and before adding those")
    st, n = sim.state, sim.state.n
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    sim._sync()
    rows, partners, ht, hr = _held_histories(sim)
    skin = sim.skin if sim.skin is not None else 0.4 * float(np.max(st.radius))
    order = neighbours.bin_particles(st.x, 2.0 * float(np.max(st.radius)) + skin, 8 * n + 1000)[4]
    inv = np.empty(n, dtype=np.int64)
    inv[order] = np.arange(n)
    walls = sim._hwt[:n][order], sim._hwr[:n][order], sim._wmask[:n][order]
    st.load_arrays({name: arr[order] for name, arr in st.arrays().items()})
    sim._alloc(st.capacity, sim._k)
    for buf in (sim._nbr2, sim._cnt2, sim._ht2, sim._hr2):
        buf[:] = 0
    sim._hwt[:n], sim._hwr[:n], sim._wmask[:n] = walls
    sim.request_rebuild()
    user_skin, sim.skin = sim.skin, skin  # None stays None: the first step picks the default
    sim._rebuild()
    sim.skin = user_skin
    _restore_histories(sim, inv[rows], inv[partners], ht, hr)
    return order


def _held_histories(sim: Simulation) -> tuple[np.ndarray, ...]:
    """(rows, partners, ht, hr) of the listed pairs that hold a history (only touching ones do)."""
    n, k = sim.state.n, sim._k
    p = int(sim.ctl[driver.C_PARITY])
    rows, slots = np.nonzero(np.arange(k)[None, :] < sim._cnt2[p, :n, None])
    partners = sim._nbr2[p, rows, slots].astype(np.int64)
    ht, hr = sim._ht2[p, rows, slots], sim._hr2[p, rows, slots]
    held = np.any(ht != 0.0, axis=1) | np.any(hr != 0.0, axis=1)
    return rows[held], partners[held], ht[held], hr[held]


def _restore_histories(sim: Simulation, a: np.ndarray, b: np.ndarray, ht: np.ndarray, hr: np.ndarray) -> None:
    """Write the histories of pairs (a, b) (new indices) into the rebuilt list's slots."""
    # a pair's history is that of the lower index relative to the higher: swapped, it flips sign
    sign = np.where(a < b, 1.0, -1.0)[:, None]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    p = int(sim.ctl[driver.C_PARITY])
    match = (sim._nbr2[p, lo] == hi[:, None]) & (np.arange(sim._k)[None, :] < sim._cnt2[p, lo, None])
    slot = np.argmax(match, axis=1)
    if not np.all(match[np.arange(len(lo)), slot]):  # cannot happen: touching pairs are listed
        raise DemError("sort_particles: a touching pair is missing from the new neighbour list")
    sim._ht2[p, lo, slot] = sign * ht
    sim._hr2[p, lo, slot] = sign * hr
    sim._tm2[:] = -1  # histories written here: every slot may hold one
