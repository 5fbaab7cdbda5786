"""The Simulation: particles, materials, walls and interactions, stepped by compiled kernels.

Each step (velocity Verlet, LIGGGHTS order): half kick + drift -> walls move -> neighbour list
rebuilt if a particle moved more than skin/2 -> pair forces -> built-in walls + gravity ->
Python geometries' add_forces -> interactions' add_forces -> closing half kick -> interactions'
integrate. Without interactions, and with triangle meshes only in constant motion (or none),
the whole loop of ``step(n)`` runs in one compiled call (kernels/driver.py, kernels/mesh_driver.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np

from dem.errors import DemError
from dem.geometry.base import Geometry
from dem.geometry.cylinder import Cylinder
from dem.geometry.plane import Plane
from dem.interaction import Interaction
from dem.kernels import clumps, driver, forces, integrate, neighbours, sync
from dem.materials import Materials
from dem.probe import PROBE_EVERY_S, probe
from dem.sorting import sort_particles
from dem.state import FROZEN, ParticleState
from dem.timestep import check_timestep

K_START = 12  # neighbour row width (a settled monodisperse bed needs <= 11); grows on overflow
PARALLEL_MIN = 1000  # below this many particles the serial kernels are faster (thread wake-up)
MESH_COMPILED_MIN = 2  # steps worth a compiled call with meshes (one step: the same either way)


class _Kernels:
    """One consistent set of compiled kernels: parallel or serial."""

    def __init__(self, parallel: bool):
        sfx = "" if parallel else "_serial"
        self.parallel = parallel
        self.advance = getattr(driver, "advance" + sfx)
        self.advance_team = driver.advance_team if parallel else None
        self.rebuild = getattr(driver, "rebuild" + sfx)
        self.pair_forces = getattr(forces, "pair_forces" + sfx)
        self.finish_forces = getattr(forces, "finish_forces" + sfx)
        self.kick_drift = getattr(integrate, "kick_drift" + sfx)
        self.kick = getattr(integrate, "kick" + sfx)


_KERNELS = {True: _Kernels(True), False: _Kernels(False)}


class Simulation:
    """A DEM simulation. Units SI: dt (s), gravity (m/s^2), domain ((lo, hi) corners, m), skin (m).

    ``skin`` defaults to 0.2 of the largest diameter at the first step. ``domain`` is optional and
    only checked when particles are added (and used by the insertion helpers). ``parallel``:
    None picks the serial kernels below PARALLEL_MIN particles, True/False forces a choice.
    ``thread_team`` (attribute, default True on x86-64 Linux: sync.TEAM_SUPPORTED): the parallel
    compiled loop runs each step(n) call as one region whose threads meet at barriers
    (driver.advance_team); False: two OpenMP regions per step (driver.advance). Both give
    bitwise the same results. ``team_pin``: True
    binds the team's threads to one CPU each for the call and waits spin sync.SPIN_CYCLES (good
    on a quiet machine or one with niced background work: a woken thread is otherwise often put
    on its partner's CPU); False leaves them free with sync.SPIN_SHORT (better when other
    processes at normal priority compete); None (default) lets the timing probe choose (True
    until it has run). ``team_spin_cycles`` (0: the mode's) overrides the spin. None changes
    results.
    """

    def __init__(self, dt: float, materials: Materials, gravity: Sequence[float] = (0.0, 0.0, -9.81),
                 domain: tuple[Sequence[float], Sequence[float]] | None = None, skin: float | None = None,
                 threads: int | None = None, parallel: bool | None = None):
        if not (dt > 0 and math.isfinite(dt)):
            raise DemError(f"Simulation: dt={dt} must be a positive number of seconds")
        self.dt = float(dt)
        self.gravity = np.asarray(gravity, dtype=float).reshape(3)
        self._materials = materials
        self.domain = None if domain is None else (np.asarray(domain[0], float), np.asarray(domain[1], float))
        self.skin = None if skin is None else float(skin)
        if threads is not None:
            numba.set_num_threads(int(threads))
        self.nchunks = numba.get_num_threads()
        self.parallel = parallel
        self._kern = _KERNELS[True]
        self._auto_parallel = True  # parallel=None: re-decided by timing every PROBE_EVERY_S
        self._probed_at = -math.inf
        self.state = ParticleState()
        self.walls: list[Geometry] = []  # built-in (compiled) walls, in wall-table order
        self.geometries: list[Geometry] = []  # every geometry, in the order added
        self.interactions: list[Interaction] = []
        self._wall_table = np.zeros((0, forces.W_WIDTH))
        self.steps_done = 0
        self._t0 = 0.0  # time at steps_done == 0 (changes when dt changes)
        self.ctl = np.zeros(4, dtype=np.int64)
        self._cap = 0
        self._k = K_START
        self._alloc(16, K_START)
        self._forces_ready = False
        self._dt_checked: tuple | None = None
        self._team_sync = np.zeros(sync.SYNC_LEN, dtype=np.int64)  # the thread team's barrier counters
        self._red = np.zeros(8 * sync.MAX_TEAM)  # the team's per-chunk displacement maxima (m^2)
        # parallel compiled steps: one region per call (driver.advance_team), where its barrier compiles
        self.thread_team = sync.TEAM_SUPPORTED
        # TSC stamps of the team's first steps per call (driver.T_*; a debug aid): set to an int64
        # array (nchunks, steps, driver.TRACE_WIDTH); the default has no room and records nothing
        self.team_trace = driver.NO_TRACE
        self.team_pin: bool | None = None
        self.team_spin_cycles = 0
        self._auto_pin = True  # team_pin=None: re-decided by the timing probe
        self.probe_costs: dict[tuple[bool, bool], float] = {}  # last probe: s/step per (parallel, pinned)
        self._hr_live = True  # the rolling histories may be non-zero (cleared when rolling is off)
        self._no_clumps = clumps.empty_pack()  # driver.advance's clump pack when there are none

    # ------------------------------------------------------------------ properties
    @property
    def time(self) -> float:
        """Simulated time, s."""
        return self._t0 + self.steps_done * self.dt

    @property
    def materials(self) -> Materials:
        return self._materials

    @property
    def pair_table(self) -> np.ndarray:
        """(T, T, 7) contact parameters, columns dem.materials.P_*."""
        return self._materials.pair_table()

    def contact_parameters(self, type_i: int, type_j: int) -> np.ndarray:
        """The contact-law parameter row of material types (i, j) (E*, G*, beta, mu, mu_r, k_c, e)."""
        return self.pair_table[type_i, type_j]

    @property
    def rolling_on(self) -> bool:
        return self._materials.rolling_on()

    @property
    def cohesion_on(self) -> bool:
        return self._materials.cohesion_on()

    @property
    def n(self) -> int:
        return self.state.n

    def set_dt(self, dt: float) -> None:
        """Change the time step (keeps the time continuous)."""
        self._t0, self.steps_done, self.dt = self.time, 0, float(dt)

    # ------------------------------------------------------------------ buffers
    def _alloc(self, cap: int, k: int) -> None:
        """(Re)allocate neighbour, history and force buffers for ``cap`` particles, rows of width k."""
        old = getattr(self, "_nbr2", None)
        nw = self._wall_table.shape[0]
        nbr2 = np.zeros((2, cap, k), dtype=np.int32)
        cnt2 = np.zeros((2, cap), dtype=np.int32)
        ht2 = np.zeros((2, cap, k, 3))
        hr2 = np.zeros((2, cap, k, 3))
        # per row, the slots that may hold a non-zero history (forces.pair_forces); all set is
        # always correct (a zero history is zeroed again once), so restores and resizes start so
        tm2 = np.full((2, cap), -1, dtype=np.int64)
        x0 = np.full((cap, 3), np.inf)  # +inf: the first check always rebuilds
        hwt = np.zeros((cap, nw, 3))
        hwr = np.zeros((cap, nw, 3))
        wmask = np.zeros(cap, dtype=np.int64)
        if old is not None:
            c, kk, w = min(self._cap, cap), min(self._k, k), min(self._hwt.shape[1], nw)
            nbr2[:, :c, :kk] = self._nbr2[:, :c, :kk]
            cnt2[:, :c] = np.minimum(self._cnt2[:, :c], kk)
            ht2[:, :c, :kk] = self._ht2[:, :c, :kk]
            hr2[:, :c, :kk] = self._hr2[:, :c, :kk]
            x0[:c] = self._x0[:c]
            hwt[:c, :w] = self._hwt[:c, :w]
            hwr[:c, :w] = self._hwr[:c, :w]
            wmask[:c] = self._wmask[:c]
        self._nbr2, self._cnt2, self._ht2, self._hr2, self._tm2, self._x0 = nbr2, cnt2, ht2, hr2, tm2, x0
        self._hwt, self._hwr, self._wmask = hwt, hwr, wmask
        self._wref = np.full((nw, 4), np.inf)  # wall points/radii at the last build: rebuild first
        self._fbuf = np.zeros((self.nchunks, cap, 3))
        self._tbuf = np.zeros((self.nchunks, cap, 3))
        self._bounds = np.full(self.nchunks + 1, -1, dtype=np.int64)  # chunks: recut at the next step
        self._cap, self._k = cap, k

    def _sync(self) -> None:
        if self.state.capacity != self._cap or self._hwt.shape[1] != self._wall_table.shape[0]:
            self._alloc(self.state.capacity, self._k)

    def request_rebuild(self) -> None:
        """Rebuild the neighbour list at the next step (after changing flags, body_id or radii)."""
        self.ctl[driver.C_REQUEST] = 1

    # ------------------------------------------------------------------ building the scene
    def add_particles(self, x, radius, mtype: int | str | Sequence[int] = 0, v=None, omega=None,
                      density=None, mass=None, flags=None, body_id=None) -> np.ndarray:
        """Add spheres at x (N,3) m with radius (N or scalar) m; returns their indices.

        Mass is density (kg/m^3, default: the material's) * 4/3 pi r^3 unless ``mass`` is given.
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        n = x.shape[0]
        radius = np.broadcast_to(np.asarray(radius, dtype=float), (n,)).copy()
        if isinstance(mtype, str):
            mtype = self._materials.index(mtype)
        mt = np.broadcast_to(np.asarray(mtype, dtype=np.int32), (n,)).copy()
        problems = []
        if x.shape != (n, 3):
            problems.append(f"x has shape {x.shape}; expected (N, 3) positions in m")
        if not np.all(np.isfinite(x)):
            problems.append(f"x has {int(np.sum(~np.isfinite(x)))} non-finite values")
        if not np.all(radius > 0):
            problems.append(f"radius: {int(np.sum(~(radius > 0)))} values are not > 0 m")
        ntypes = len(self._materials.types)
        if np.any((mt < 0) | (mt >= ntypes)):
            problems.append(f"mtype: values outside 0..{ntypes - 1} (types: "
                            f"{[t.name for t in self._materials.types]})")
        if self.domain is not None and n and (np.any(x < self.domain[0]) or np.any(x > self.domain[1])):
            problems.append(f"{int(np.sum(np.any((x < self.domain[0]) | (x > self.domain[1]), 1)))} "
                            f"positions are outside the domain {self.domain[0]}..{self.domain[1]} m")
        if problems:
            raise DemError("add_particles: " + "; ".join(problems))
        if mass is None:
            rho = self._materials.density[mt] if density is None else np.broadcast_to(density, (n,))
            mass = rho * 4.0 / 3.0 * np.pi * radius**3
        mass = np.broadcast_to(np.asarray(mass, dtype=float), (n,))
        idx = self.state.add(x, radius, mass, mt, v=v, omega=omega, flags=flags, body_id=body_id)
        self._sync()
        self.request_rebuild()
        return idx

    def freeze(self, indices) -> None:
        """Fix particles in place (they keep contact; their velocities are zeroed)."""
        st = self.state
        st.flags[indices] |= FROZEN
        st.v[indices] = 0.0
        st.omega[indices] = 0.0
        self.request_rebuild()

    def add_geometry(self, g: Geometry) -> Geometry:
        """Attach any Geometry; analytic walls join the compiled wall table."""
        if not isinstance(g, Geometry):
            raise DemError(f"add_geometry: {type(g).__name__} is not a dem.geometry.base.Geometry")
        if not 0 <= g.material_type < len(self._materials.types):
            raise DemError(f"geometry '{g.name}': material_type={g.material_type} does not exist "
                           f"(types: {[t.name for t in self._materials.types]})")
        row = g.wall_row()
        if row is not None:
            self.walls.append(g)
            table = np.vstack([self._wall_table, row.reshape(1, -1)])
            self._wall_table = table
            for k, w in enumerate(self.walls):  # the objects keep views of their rows
                w.row = table[k]
                w.index = k
            self._sync()
            self.request_rebuild()
        self.geometries.append(g)
        return g

    def add_plane(self, point, normal, material: int | str, **kw: Any) -> Plane:
        """An infinite plane; particles on the side of ``normal``. kw: velocity, omega_rad_s, name."""
        return self.add_geometry(Plane(point, normal, self._materials.index(material), **kw))  # type: ignore

    def add_box(self, lo, hi, material: int | str, top: bool = False) -> list[Plane]:
        """Five (or six, with ``top``) inward-facing planes bounding the box lo..hi (m)."""
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        out = []
        for d in range(3):
            for corner, sign, tag in ((lo, 1.0, "lo"), (hi, -1.0, "hi")):
                if d == 2 and tag == "hi" and not top:
                    continue
                nrm = np.zeros(3)
                nrm[d] = sign
                out.append(self.add_plane(corner, nrm, material, name=f"box_{'xyz'[d]}{tag}"))
        return out

    def add_cylinder(self, point, axis, radius_m: float, material: int | str, **kw: Any) -> Cylinder:
        """A cylinder wall. kw: inside (True), omega_rad_s, axial_range_m, velocity, name."""
        return self.add_geometry(Cylinder(point, axis, radius_m, self._materials.index(material), **kw))  # type: ignore

    def add_mesh(self, source, material: int | str = 0, **kw: Any) -> Geometry:
        """A triangle-mesh wall from an STL path or (vertices, faces); kw: motion, scale, name, origin
        (see dem.geometry.mesh.add_mesh)."""
        from dem.geometry.mesh import add_mesh

        return add_mesh(self, source, material_type=material, **kw)

    def add_interaction(self, interaction: Interaction) -> Interaction:
        if not isinstance(interaction, Interaction):
            raise DemError(f"add_interaction: {type(interaction).__name__} is not a "
                           "dem.interaction.Interaction")
        self.interactions.append(interaction)
        return interaction

    # ------------------------------------------------------------------ stepping
    def _args(self) -> tuple:
        st = self.state
        return (st.x, st.v, st.omega, st.force, st.torque, st.radius, st.mass, st.inertia, st.mtype,
                st.flags, st.body_id)

    def _prepare(self) -> None:
        st = self.state
        if st.n == 0:
            raise DemError("step: the simulation has no particles; call add_particles first")
        self._sync()
        if self.parallel is not None:
            self._kern = _KERNELS[bool(self.parallel)]
        elif st.n < PARALLEL_MIN:
            self._kern = _KERNELS[False]
        else:
            self._kern = _KERNELS[self._auto_parallel]
        if self.skin is None:
            self.skin = 0.4 * float(np.max(st.radius))
        if not self.rolling_on and self._hr_live:  # the kernels neither read nor write hr then
            self._hr2[:] = 0.0
            self._hwr[:] = 0.0
        self._hr_live = self.rolling_on
        key = (self.dt, st.n, len(self._materials.types))
        if self._dt_checked != key:
            check_timestep(self.dt, st.radius, st.mtype, self._materials)
            self._dt_checked = key
        if self._bounds[-1] != st.n:  # after a restore or a resize: the cut the rebuild would make
            p = int(self.ctl[driver.C_PARITY])
            neighbours.chunk_bounds(self._x0[:st.n], st.radius, self._nbr2[p, :st.n], self._cnt2[p, :st.n],
                                    self._bounds)
        if not self._forces_ready:
            self._rebuild()
            self._forces(0.0)  # setup forces with dt = 0: no history increment (as LIGGGHTS setup)
            self._python_forces()
            self._forces_ready = True

    def _rebuild(self) -> None:
        n = self.state.n
        while True:
            st = self.state
            longest = self._kern.rebuild(st.x, st.radius, st.flags, st.body_id, self._nbr2, self._cnt2,
                                         self._ht2, self._hr2, self._tm2, self._x0, self.ctl, self.skin,
                                         self._wall_table, self._wref, self._wmask, self._hwt, self._hwr,
                                         self._bounds)
            if longest <= self._k:
                return
            self._alloc(self._cap, max(longest + 4, int(1.5 * self._k)))
            assert n == self.state.n

    def _forces(self, dt: float, kick: bool = False) -> None:
        st, n, p = self.state, self.state.n, int(self.ctl[driver.C_PARITY])
        pp, rolling, coh = self.pair_table, self.rolling_on, self.cohesion_on
        self._kern.pair_forces(st.x, st.v, st.omega, st.radius, st.mass, st.mtype, st.flags,
                               self._nbr2[p, :n], self._cnt2[p, :n], self._ht2[p, :n], self._hr2[p, :n],
                               self._tm2[p, :n], self._bounds, pp, dt, rolling, coh, self._wall_table,
                               self._wmask[:n],
                               self._hwt[:n], self._hwr[:n], st.force, st.torque, self._fbuf, self._tbuf)
        hm, hw = forces.half_kicks(st.mass, st.inertia, dt)
        self._kern.finish_forces(st.x, st.v, st.omega, st.force, st.torque, st.mass, hm, hw, st.flags,
                                 self._fbuf, self._tbuf, self._bounds, self.gravity, dt, kick, False,
                                 self._x0[:n])

    def _python_forces(self) -> None:
        for g in self.geometries:
            if g.wall_row() is None:
                g.add_forces(self)
        for it in self.interactions:
            it.add_forces(self)

    @property
    def _has_python_hooks(self) -> bool:
        return bool(self.interactions) or any(g.wall_row() is None for g in self.geometries)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` time steps."""
        if n <= 0:
            return
        self._prepare()
        if self._compiled_clumps() is not None:
            advance = self._clump_steps
        elif not self._has_python_hooks:
            advance = self._advance
        else:
            compiled = n >= MESH_COMPILED_MIN and self._compiled_meshes()
            advance = self._mesh_steps if compiled else self._python_steps
        done = 0
        if (self.parallel is None and self.n >= PARALLEL_MIN or self.parallel and self.team_pin is None) \
                and n >= 9 and time.monotonic() - self._probed_at > PROBE_EVERY_S:
            done = self._probe(n, advance)
        advance(n - done)

    def _python_steps(self, n: int) -> None:
        for _ in range(n):
            self._python_step()

    def _compiled_clumps(self):
        """The ClumpSet if it is the only Python-side part and compiled (then the compiled loop of
        driver.advance runs it with the clumps' pack), else None."""
        from dem.bodies_clumps import ClumpSet

        its = self.interactions
        if len(its) != 1 or not isinstance(its[0], ClumpSet) or not its[0].compiled:
            return None
        return None if any(g.wall_row() is None for g in self.geometries) else its[0]

    def _clump_steps(self, n: int) -> None:
        """n steps of the compiled loop with the clumps' update (driver.advance's clump pack)."""
        self._advance(n, self.interactions[0])

    def _compiled_meshes(self) -> list:
        """The Python-side geometries if they are all plain triangle meshes and there are no
        interactions (then the compiled loop can run them), else an empty list."""
        from dem.geometry.mesh import TriangleMesh

        py = [g for g in self.geometries if g.wall_row() is None]
        plain = all(isinstance(g, TriangleMesh) and type(g).add_forces is TriangleMesh.add_forces
                    and type(g).update is TriangleMesh.update for g in py)
        return py if py and plain and not self.interactions else []

    def _mesh_steps(self, n: int) -> None:
        """n steps with triangle meshes: compiled while their velocities are constant, a Python
        step where a motion function or the end of a set_pose move needs one."""
        from dem.kernels import mesh_driver

        meshes = self._compiled_meshes()
        done = 0
        while done < n:
            k = min(m.compiled_steps(self.dt, n - done) for m in meshes)
            if k < MESH_COMPILED_MIN:  # a motion function, or few steps to the end of a move
                for _ in range(max(k, 1)):
                    self._python_step()
                done += max(k, 1)
                continue
            packed = [m._pack(self) for m in meshes]
            kern = mesh_driver.advance_meshes if self._kern.parallel else mesh_driver.advance_meshes_serial
            steps, status = kern(k, *self._args(), self._nbr2, self._cnt2, self._ht2, self._hr2, self._tm2,
                                 self._x0,
                                 self.ctl, self._wall_table, self._wref, self._wmask, self._hwt, self._hwr,
                                 self._bounds, self.pair_table, self.gravity, self.dt, self.skin,
                                 self.rolling_on, self.cohesion_on, self._fbuf, self._tbuf, tuple(packed))
            for m, pk in zip(meshes, packed, strict=True):
                m._unpack(pk, steps + status, self.dt, self.n)
            self.steps_done += steps
            done += steps
            if status == 1:  # a row overflowed after the drift and pose update: grow, finish the step
                st = self.state
                self._rebuild()
                self._forces(self.dt)
                self._python_forces()
                self._kern.kick(st.v, st.omega, st.force, st.torque, st.mass, st.inertia, st.flags, self.dt)
                self.steps_done += 1
                done += 1

    def _probe(self, n: int, advance) -> int:
        """Time the kernels' modes in a call of n steps, keep the fastest (dem/probe.py); returns the
        steps done."""
        return probe(self, n, advance, _KERNELS)

    def _advance(self, n: int, clump_set=None) -> None:
        """n steps of the compiled loop (no Python hooks but, optionally, a compiled ClumpSet)."""
        done = 0
        team = self._kern.advance_team is not None and self.thread_team and \
            1 < self.nchunks <= sync.MAX_TEAM and numba.get_num_threads() >= self.nchunks
        pack = clump_set.pack() if clump_set is not None else self._no_clumps
        while done < n:
            if team:
                pin = self._auto_pin if self.team_pin is None else self.team_pin
                self._team_sync[sync.PIN_AT] = 0 if pin else -1
                self._team_sync[sync.SPIN_AT] = self.team_spin_cycles or (0 if pin else sync.SPIN_SHORT)
                k, status = self._kern.advance_team(*self._advance_args(n - done, pack), self._team_sync,
                                                    self._red, self.team_trace)
            else:
                k, status = self._kern.advance(*self._advance_args(n - done, pack))
            self.steps_done += k
            done += k
            if status == 1:  # a row overflowed after the drift: grow, rebuild, finish this step
                self._rebuild()
                self._forces(self.dt, kick=True)
                if clump_set is not None:
                    clump_set.integrate(self, self.dt)
                self.steps_done += 1
                done += 1

    def _advance_args(self, n: int, pack: tuple | None = None) -> tuple:
        """The arguments of driver.advance for n steps (pack: the clumps', by default none)."""
        return (n, *self._args(), self._nbr2, self._cnt2, self._ht2, self._hr2, self._tm2, self._x0, self.ctl,
                self._wall_table, self._wref, self._wmask, self._hwt, self._hwr, self._bounds,
                self.pair_table, self.gravity, self.dt, self.skin, self.rolling_on, self.cohesion_on,
                self._fbuf, self._tbuf, self._no_clumps if pack is None else pack)

    def team_wait_fraction(self) -> list[float]:
        """Per chunk, the fraction of the last thread-team call (driver.advance_team) spent waiting
        at barriers for the other chunks: the load imbalance (plus a descheduled partner)."""
        w = self._team_sync
        return [float(w[sync.WAITED + 8 * t]) / max(float(w[sync.WAITED + 8 * t + 1]), 1.0)
                for t in range(self.nchunks)]

    def _python_step(self) -> None:
        st, n, dt = self.state, self.state.n, self.dt
        d2 = self._kern.kick_drift(st.x, st.v, st.omega, st.force, st.torque, st.mass, st.inertia, st.flags,
                                  self._x0[:n], dt)
        integrate.move_walls(self._wall_table, dt)
        for g in self.geometries:
            if g.wall_row() is None:
                g.update(self.time, dt)
        moved = d2 > 0.25 * self.skin**2 or forces.wall_shift(self._wall_table, self._wref) > 0.5 * self.skin
        if moved or self.ctl[driver.C_REQUEST]:
            self._rebuild()
        self._forces(dt)
        self._python_forces()
        self._kern.kick(st.v, st.omega, st.force, st.torque, st.mass, st.inertia, st.flags, dt)
        for it in self.interactions:
            it.integrate(self, dt)
        self.steps_done += 1

    def compute_forces(self) -> None:
        """Evaluate sim.state.force/torque at the current positions without advancing time.

        The compiled part uses dt = 0, so contact histories do not change.
        """
        self._forces_ready = False
        self._prepare()

    def run(self, duration_s: float) -> int:
        """Advance by ``duration_s`` seconds (rounded to whole steps); returns the steps taken."""
        n = int(round(duration_s / self.dt))
        self.step(n)
        return n

    def sort_particles(self) -> np.ndarray:
        """Renumber the particles in cell order, so that neighbours lie near in memory (a 50,000
        bed steps ~20% faster); returns ``order``: new particle k is old particle order[k].

        Contact and wall histories move along (the run continues, not bitwise). Indices held
        elsewhere change: call it after inserting and before anything records particle indices
        (LAMMPS sorts its atoms the same way). Refused with meshes or interactions attached.
        """
        return sort_particles(self)

    # ------------------------------------------------------------------ queries
    def neighbour_list(self) -> tuple[np.ndarray, np.ndarray]:
        """Current half list: (nbr (N, K) int32, cnt (N,) int32); row i lists partners j > i."""
        p, n = int(self.ctl[driver.C_PARITY]), self.state.n
        return self._nbr2[p, :n], self._cnt2[p, :n]

    def neighbours_of_points(self, points, radius_m: float) -> list[np.ndarray]:
        """For each point, the indices of particles whose sphere comes within radius_m of it."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        st = self.state
        cell = max(2.0 * float(np.max(st.radius, initial=0.0)), radius_m, 1e-9)
        ptr, idx = neighbours.points_query(st.x, st.radius, pts, float(radius_m), cell)
        return [idx[ptr[q]:ptr[q + 1]] for q in range(len(pts))]

    def memory_bytes(self) -> int:
        """Bytes held by the particle, neighbour, history and force buffers (at capacity)."""
        arrays = [*self.state._buf.values(), self._nbr2, self._cnt2, self._ht2, self._hr2, self._tm2,
                  self._x0,
                  self._hwt, self._hwr, self._fbuf, self._tbuf]
        return int(sum(a.nbytes for a in arrays))

    def kinetic_energy(self) -> float:
        """Translational plus rotational kinetic energy, J."""
        return sum(self.state.kinetic_energy())

    # ------------------------------------------------------------------ checkpoints
    def save(self, path) -> None:
        """Write the whole state (particles, history, walls, lists, interactions) to one .npz."""
        from dem.io import save_checkpoint

        save_checkpoint(self, path)

    @classmethod
    def load(cls, path, geometries: Sequence[Geometry] = (), interactions: Sequence[Interaction] = (),
             threads: int | None = None) -> Simulation:
        """Restore a checkpoint; pass freshly built Python geometries/interactions in the same order."""
        from dem.io import load_checkpoint

        return load_checkpoint(cls, path, geometries, interactions, threads)
