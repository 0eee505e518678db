"""The DEM engine: particle fields, cell list, neighbour list, contact-history tables
and the step kernels.

Data layout
-----------
* particles: structure of arrays (x, v, w, f, tq, r, m, inv_m, inv_i, mat, kind),
  ``kind`` = 1 mobile, 2 frozen (not integrated, real mass in m*), 0 removed, 3 waiting to
  be inserted (a poured particle before it enters: parked like a removed one until insert()).
* contact-history table: one dense, preallocated table of rows, one row per neighbour
  candidate (a pair (i, j) within r_i + r_j + b_i + b_j, stored once by its lower index i, so
  both bodies see the same branch of the law: pair-once). A row holds the partner j, a
  touching flag, the pair's R* and m* (set at the rebuild: loaded, they keep two divisions off
  each contact's chain of dependent operations), the ContactModel.State record, and the slot
  of j's inbox that receives the force and torque the contact puts on j. Particle i owns the
  contiguous rows ``row_start[i] : row_start[i] + row_count[i]``; the rows are packed (no
  gaps) at every neighbour rebuild, which carries each touching contact's state over to its
  new row by matching (i, j). The pair loop therefore reads and writes the table
  sequentially. On the CPU j's inbox is the contiguous range ``inbox_start[j] : inbox_start[j] +
  inbox_count[j]`` (one slot per row whose partner is j), which the pair loop fills with
  scattered stores and j then sums with sequential loads: every force accumulation is a
  plain store by the thread that owns the particle, no float atomics. (Taichi turns
  ``field[i] += v`` in a parallel loop into an atomic, so the kernels write
  ``field[i] = field[i] + v`` where only i's thread writes.) On a GPU
  the pair loop adds j's share to j's force atomically, and there is no inbox
  (``partner_atomics``, epdem.kernels.backend).
  Capacities: particle i may have at most ``M_i`` candidates (a Kepler-density bound,
  epdem.runner.slot_capacities) and own at most ``K_i`` touching contacts (its contact slots);
  the table holds ½ Σ M_i rows (each pair once).
* wall table: ``wstate[N, C]``, one column per wall (a wall with a gap offers one nearest point),
  then MESH_CONTACTS columns per mesh wall (a mesh touches a particle at up to that many places;
  epdem.kernels.engine.mesh_contacts), whose own column stays unused; ``column_wall`` maps a
  column to its wall. A mesh's triangles are binned in a grid of their own (mesh_grid); for a mesh at
  rest each rebuild lists the triangles each particle may touch until the next (``mesh_cand``).
* neighbour (Verlet) list: rebuilt from a uniform-grid cell list (counting sort + scan)
  when a particle has moved more than its displacement budget b_i since the last build:
  candidates are collected per particle (scratch ``cand``), counted, scanned into row offsets,
  and the rows re-made. A pair that is no candidate is at least b_i + b_j from touching, so
  no contact is missed while every particle keeps within its budget. Each build sizes b_i to
  last ``budget_steps`` steps at the particle's speed then, between ``budget_floor`` and
  skin/2: a bed at rest keeps candidates ≈ contacts, and the few fast spheres (falling
  below a hopper's orifice) no longer force a rebuild every ~15 steps.
* periodic axes (compiled in only when the domain has one): distances use the minimum
  image, the grid wraps, positions are wrapped back into the box at each rebuild and
  ``image`` counts the box lengths a particle has crossed (its unwrapped position, for
  the work of gravity and for output).
Errors (slot overflow) are flagged on the device and raised by the host with the
particle, the capacity and the fix.
"""
import math
from types import SimpleNamespace

import numpy as np
import taichi as ti

from . import runtime
from .engine import contacts, integrate, mesh_contacts, neighbours, probes
from .engine.constants import (
    AFTER_KICK, AFTER_KICK_DRIFT, AFTER_NOTHING, CENSUS_NORMAL_CODES, CENSUS_TANGENTIAL_CODES, ERR_CONTACT_SLOTS,
    ERR_NEIGHBOUR_SLOTS, ERR_NONE, LEDGER_TERMS, MAX_WALLS, NO_CLAIM, W_DAMPING, W_INFLOW, W_NORMAL,
    W_OUTFLOW, W_ROLLING, W_TANGENTIAL, W_WALL)
from .engine.context import make_context
from .engine.mesh_contacts import MESH_CANDIDATES, MESH_CONTACTS
from .engine.mesh_grid import bin_triangles, bounding_spheres
from .engine.reset import make_reset_for_load
from .laws import registry
from .pair_table import pair_struct
from .walls import wall_triangles
from .walls.frames import moves
from .walls.mesh_file import unit_normals

KIND_WAITING = 3
# the engine's codes live in epdem.kernels.engine.constants; epdem.kernels.dem exports them with the engine
__all__ = ["DEMEngine", "KIND_WAITING", "SERIAL_STEPS_MAX_N", "SERIAL_CHOICES", "SERIAL_HELP", "GRAPH_STEPS",
           "ERR_NONE", "ERR_CONTACT_SLOTS", "ERR_NEIGHBOUR_SLOTS", "W_NORMAL", "W_DAMPING", "W_TANGENTIAL", "W_WALL",
           "W_OUTFLOW", "W_ROLLING", "W_INFLOW", "LEDGER_TERMS", "MAX_WALLS", "NO_CLAIM",
           "AFTER_NOTHING", "AFTER_KICK", "AFTER_KICK_DRIFT", "CENSUS_NORMAL_CODES",
           "CENSUS_TANGENTIAL_CODES"]
# on the CPU, engines of at most this many particles (or with one thread) step on one thread,
# the steps between two rebuilds in one launch: a launch and its parallel loops cost ~100 µs,
# and Taichi runs a loop of ≤ 512 indices on one thread anyway. Measured crossover with 2
# threads (benchmarks/bed.py --serial on off): ~1500 spheres elastoplastic, ~3000 hertz-mindlin
# (docs/performance.md, small scenes). Not on a GPU (epdem.kernels.backend).
SERIAL_STEPS_MAX_N = 1000
# command-line spellings of DEMEngine(serial=...) for the benchmarks
SERIAL_CHOICES = {"auto": None, "on": True, "off": False}
SERIAL_HELP = (f"step on one thread, the steps between two rebuilds in one launch (DEMEngine serial): on, off, "
               f"or auto (on the CPU with one thread or at most {SERIAL_STEPS_MAX_N} particles)")
# a parallel engine launches the steps of a step() call in compute graphs of up to this many
# stepping kernels (DEMEngine._advance): one Python call and one read of the progress field per
# graph instead of a Python launch with a return value per step (0.12-0.15 ms of a 1.46 ms hopper
# step, benchmarks/phases.py); after a step that calls for a rebuild, the graph's later kernels do nothing
GRAPH_STEPS = 8


class DEMEngine:
    def __init__(self, model, *, n, contact_slots, neighbour_slots, pair_constants, n_materials,
                 wall_specs, wall_pair_index, domain_min, domain_max, gravity, dt, skin, r_max,
                 budget_steps=0, budget_floor=None,
                 periodic=(False, False, False), tracked=0, track_first_yielding=False, track_buffer=256,
                 branch_census=False, serial=None, partner_atomics=None):
        """contact_slots / neighbour_slots: one capacity for every particle, or one per particle.
        skin: the largest pair skin (cells of 2 r_max + skin); each particle's displacement budget
        b_i = |v_i| · budget_steps · dt at a rebuild, within [budget_floor, skin/2] (default: a
        budget of skin/2 for every particle, the classic uniform Verlet skin).
        branch_census: count the contact-steps per (normal, tangential) branch code (branch_census()).
        serial: run the steps between rebuilds in one launch on one thread (the same results);
        None: on the CPU when n ≤ SERIAL_STEPS_MAX_N or Taichi runs one thread.
        partner_atomics: add a pair's force on its partner atomically instead of through the
        partner's inbox (the same results to round-off); None: the backend's choice (a GPU)."""
        self.model = model
        self.ledger = model.ledger
        self.tracked = int(tracked)
        self.track_first_yielding = bool(track_first_yielding)
        self.census_on = bool(branch_census)
        backend = runtime.backend()
        if serial is None:
            serial = backend.serial_stepping and (n <= SERIAL_STEPS_MAX_N or backend.cpu_threads == 1)
        self.serial = bool(serial)
        self.partner_atomics = backend.partner_atomics if partner_atomics is None else bool(partner_atomics)
        self.rebuilds = 0
        f = model.vec3.dtype
        self.wide = backend.accumulator_float(f)
        vec3 = model.vec3
        self.n = n
        self.k_slots = np.broadcast_to(np.asarray(contact_slots, np.int64), (n,)).copy()
        self.m_slots = np.broadcast_to(np.asarray(neighbour_slots, np.int64), (n,)).copy()
        if self.k_slots.min() < 1 or self.m_slots.min() < 1:
            raise ValueError("every particle needs at least one contact slot and one neighbour slot")
        self.n_walls = len(wall_specs)
        self._plan_meshes(wall_specs, r_max, skin)
        self.dt = dt
        self.skin = skin
        self.budget_steps = int(budget_steps)
        self.budget_floor = 0.5 * skin if budget_floor is None else float(budget_floor)
        if not 0.0 < self.budget_floor <= 0.5 * skin:
            raise ValueError(f"budget_floor {self.budget_floor!r} must lie in (0, skin/2 = {0.5 * skin!r}]")
        self.domain_min = np.asarray(domain_min, float)
        self.domain_max = np.asarray(domain_max, float)
        self.periodic = tuple(bool(p) for p in periodic)
        self._set_grid(r_max, skin)
        mbase = np.concatenate([[0], np.cumsum(self.m_slots)[:-1]])
        total_m = int(self.m_slots.sum())
        if total_m >= 2**31:
            raise ValueError(f"{total_m} neighbour slots exceed the 32-bit index range")
        # each pair is one row of its lower index, and a sphere has at most M_i candidates:
        # the pairs within reach number at most ½ Σ M_i
        self.n_rows = max(1, total_m // 2)

        self._allocate_particles(backend)
        self._allocate_tables(backend, mbase, total_m)
        self._allocate_cells(backend)
        self._allocate_pair_constants(backend, n_materials)
        self._allocate_probes(backend, track_buffer)
        self.gravity = vec3(*gravity)
        self._pair_table = self._constants_table(pair_constants, self.pairs.shape)
        self._wall_pair_table = self._constants_table(wall_pair_index, self.wall_pairs.shape)
        self._walls = wall_specs
        self._build()

    def _plan_meshes(self, wall_specs, r_max, skin):
        """The mesh walls: their triangles binned in grids of their own with cells of r_max
        (epdem.kernels.engine.mesh_grid; a particle's cell lists every triangle within r_max + skin of
        its centre: all it can touch until the next rebuild), their contact columns of the wall table
        after one column per wall, and for a mesh at rest the index of its candidate lists."""
        self.meshes, triangles, starts, items = [], [], [], []
        self.n_listed = 0
        column_wall = list(range(self.n_walls))
        n_tri = n_items = n_start = 0
        for wi, wspec in enumerate(wall_specs):
            tri = wall_triangles(wspec)
            if tri is None:
                continue
            grid = bin_triangles(tri, r_max + skin, r_max)
            at_rest = not moves(wspec)
            self.meshes.append(SimpleNamespace(
                listed=self.n_listed if at_rest else -1,
                wall=wi, col0=len(column_wall), origin=tuple(grid.origin), cell=grid.cell, dims=grid.dims,
                start0=n_start, velocity=tuple(wspec.get("velocity", (0.0, 0.0, 0.0))),
                center=tuple(wspec.get("center", (0.0, 0.0, 0.0))),
                angular_velocity=tuple(wspec.get("angular_velocity", (0.0, 0.0, 0.0)))))
            column_wall += [wi] * MESH_CONTACTS
            self.n_listed += at_rest
            triangles.append(tri)
            starts.append(grid.start + n_items)
            items.append(grid.items + n_tri)
            n_tri, n_items, n_start = n_tri + len(tri), n_items + len(grid.items), n_start + len(grid.start)
        self.column_wall = np.asarray(column_wall, np.int64)
        self.n_columns = max(1, len(column_wall))
        if self.meshes:
            self._mesh_arrays = (np.concatenate(triangles), np.concatenate(starts), np.concatenate(items))

    def _allocate_meshes(self, backend):
        """The mesh walls' triangles (corners, unit normals, bounding spheres), their grids' cell lists,
        the particles' lists of nearby triangles, the contact normals of the mesh columns and the
        contacts a step claims (mesh_contacts)."""
        tri, start, items = self._mesh_arrays
        vec3, real = self.model.vec3, runtime.real_numpy()
        for k, name in enumerate(("tri_a", "tri_b", "tri_c")):
            setattr(self, name, vec3.field(shape=len(tri)))
            getattr(self, name).from_numpy(tri[:, k].astype(real))
        self.tri_n = vec3.field(shape=len(tri))
        self.tri_n.from_numpy(unit_normals(tri).astype(real))
        centre, radius = bounding_spheres(tri)  # the first test of a triangle against a particle
        self.tri_centre = vec3.field(shape=len(tri))
        self.tri_centre.from_numpy(centre.astype(real))
        self.tri_radius = ti.field(vec3.dtype, shape=len(tri))
        self.tri_radius.from_numpy(radius.astype(real))
        self.mesh_start = backend.i32_field(len(start))
        self.mesh_start.from_numpy(start.astype(np.int32))
        self.mesh_items = backend.i32_field(max(1, len(items)))
        if len(items):
            self.mesh_items.from_numpy(items.astype(np.int32))
        if self.n_listed:  # per particle and mesh at rest: the triangles it may touch until the next rebuild
            self.mesh_cand = backend.i32_field(self.n * self.n_listed * MESH_CANDIDATES)
            self.mesh_cand_count = backend.i32_field((self.n, self.n_listed))  # −1: more than fit
        shape = (self.n, self.n_columns)
        self.wnormal = vec3.field(shape=shape)  # a mesh column's contact normal of the last step, mesh frame
        self.claim = backend.i32_field(shape)   # this step: the column holds a contact
        self.claim_d = ti.field(vec3.dtype, shape=shape)  # its distance from the centre
        self.claim_n = vec3.field(shape=shape)  # its normal

    def wall_contact_counts(self) -> np.ndarray:
        """(N,): each particle's touching contacts with the walls that are on."""
        if not self.n_walls:
            return np.zeros(self.n, np.int64)
        touch = self.wtouch.to_numpy()[:, :len(self.column_wall)] == 1
        on = self.wall_on.to_numpy()[self.column_wall] == 1
        return np.sum(touch[:, on], axis=1)

    def _set_grid(self, r_max, skin):
        """The neighbour-search grid over the domain: cells of at least 2 r_max + skin per axis,
        a whole number of them (at least 3) along a periodic axis."""
        box = self.domain_max - self.domain_min
        cell_min = 2.0 * r_max + skin
        dims = np.maximum(1, np.floor(box / cell_min * (1.0 + 1e-9)).astype(int))
        for ax in range(3):
            if self.periodic[ax] and dims[ax] < 3:
                raise ValueError(f"periodic {'xyz'[ax]} length {box[ax]:.6g} m holds fewer than 3 cells of "
                                 f"2 r_max + skin = {cell_min:.6g} m (make the domain at least {3 * cell_min:.6g} m long)")
        self.cell = box / dims  # ≥ cell_min per axis; a whole number of cells along periodic axes
        self.grid = tuple(int(d) for d in dims)
        self.n_cells = int(np.prod(dims))

    def _allocate_particles(self, backend):
        """The per-particle fields: kinematics, displacement budgets, mass properties, material
        and kind, and the stepping kernel's progress flag."""
        n, vec3 = self.n, self.model.vec3
        f = vec3.dtype
        self.x = vec3.field(shape=n)
        self.v = vec3.field(shape=n)
        self.w = vec3.field(shape=n)
        self.f = vec3.field(shape=n)
        self.tq = vec3.field(shape=n)
        self.x_ref = vec3.field(shape=n)
        self.budget = ti.field(f, shape=n)  # b_i: how far i may move before the next rebuild
        self.inv_budget2 = ti.field(f, shape=n)  # 1/b_i², for the rebuild test in the drift
        # the parallel stepping kernel's progress: bit 0, a rebuild is due (a particle has moved
        # further than its budget since the last one); bits 1 and up, how many launches have stepped
        self.progress = backend.i32_field(())
        self._graphs = {}  # compute graphs of k stepping kernels (_advance), built on first use
        self.r = ti.field(f, shape=n)
        self.m = ti.field(f, shape=n)
        self.inv_m = ti.field(f, shape=n)
        self.inv_i = ti.field(f, shape=n)
        self.mat = backend.i32_field(n)
        self.kind = backend.i32_field(n)

    def _allocate_tables(self, backend, mbase, total_m):
        """The contact-history table, its staging copy and (without partner atomics) the partner
        inbox, the candidate scratch, the periodic images and the wall table (module docstring: data
        layout)."""
        n, model = self.n, self.model
        f, vec3 = model.vec3.dtype, model.vec3
        self.kcap = backend.i32_field(n)  # K_i: touching contacts particle i may own
        self.mbase = backend.i32_field(n)
        self.mcap = backend.i32_field(n)  # M_i: its neighbour candidates
        self.kcap.from_numpy(self.k_slots.astype(np.int32))
        self.mbase.from_numpy(mbase.astype(np.int32))
        self.mcap.from_numpy(self.m_slots.astype(np.int32))
        self.cand = backend.i32_field(total_m)  # rebuild scratch: i's candidates j > i
        self.n_cand = backend.i32_field(n)
        # the contact-history table (module docstring) and the staging copy a rebuild
        # carries the history through
        links = dict(j=ti.i32, touch=ti.i32)
        if not self.partner_atomics:
            links["slot"] = ti.i32  # the row's slot in its partner's inbox
        if backend.row_padding and len(links) % 2:
            links["pad"] = ti.i32  # the 8-byte alignment of the members behind (epdem.kernels.backend)
        self.Row = ti.types.struct(**links, r_star=f, m_star=f, st=model.State)
        self.rows = self.Row.field(shape=self.n_rows)
        self.staged = ti.types.struct(**links, st=model.State).field(shape=self.n_rows)
        self.row_start = backend.i32_field(n)
        self.row_count = backend.i32_field(n)
        self.new_start = backend.i32_field(n + 1)
        if not self.partner_atomics:
            # the partner inbox: the force and torque each row's contact puts on its partner j, stored
            # at the row's slot in j's contiguous range inbox_start[j] : inbox_start[j] + inbox_count[j]
            # (j's inbox range: the rows of the particles i < j whose partner it is)
            self.inbox = ti.types.struct(f=vec3, t=vec3).field(shape=self.n_rows)
            self.inbox_start = backend.i32_field(n + 1)
            self.inbox_count = backend.i32_field(n)
            self.inbox_fill = backend.i32_field(n)
        if any(self.periodic):
            self.image = backend.i32_field(n, components=3)
        w_slots = max(1, self.n_walls)
        self.wstate = model.State.field(shape=(n, self.n_columns))
        self.wtouch = backend.i32_field((n, self.n_columns))
        self.wall_on = backend.i32_field(w_slots)
        if self.meshes:
            self._allocate_meshes(backend)
        if self.n_walls > MAX_WALLS:
            raise ValueError(f"{self.n_walls} walls: the engine handles at most {MAX_WALLS}")
        self.wnear = backend.i32_field(n)  # bit w: wall w within reach at the last rebuild

    def _allocate_cells(self, backend):
        """The cell lists of the neighbour search and the scratch of their prefix scan."""
        n = self.n
        self.cell_count = backend.i32_field(self.n_cells)
        self.cell_start = backend.i32_field(self.n_cells + 1)
        self.cell_fill = backend.i32_field(self.n_cells)
        self.cell_items = backend.i32_field(n)
        self.scan_block = backend.scan_block
        scan_blocks = (max(n, self.n_cells) + self.scan_block - 1) // self.scan_block
        self.scan_total = backend.i32_field(scan_blocks)
        self.scan_offset = backend.i32_field(scan_blocks + 1)
        if not backend.serial_scan_totals:  # the other buffer of the parallel passes over the totals
            self.scan_swap = backend.i32_field(scan_blocks)
        self.pcell = backend.i32_field(n)

    def _allocate_pair_constants(self, backend, n_materials):
        """The pair constants per pair of materials and per material and wall, the error flag
        and the clock."""
        f = self.model.vec3.dtype
        w_slots = max(1, self.n_walls)
        self.n_materials = max(1, n_materials)
        # the pair constants of the laws registered when the engine is built (epdem.kernels.laws.registry)
        self.pair_fields = registry.pair_fields()
        pairs_type = pair_struct()
        self.pairs = pairs_type.field(shape=(max(1, n_materials), max(1, n_materials)))
        self.wall_pairs = pairs_type.field(shape=(max(1, n_materials), w_slots))
        self.error = backend.i32_field(2)  # (code, particle)
        self.time = ti.field(f, shape=())

    def _allocate_probes(self, backend, track_buffer):
        """The fields of the ledger, the tracked contacts and the branch census (each only when
        compiled in) and the removal counters."""
        n, wide = self.n, self.wide
        f = self.model.vec3.dtype
        # energy ledger (compiled in only when model.ledger): per particle, the W_* terms above
        if self.ledger:
            self.work = ti.Vector.field(LEDGER_TERMS, wide, shape=n)
        # tracked contacts (compiled and allocated only when asked for): which contacts, and one
        # sample per step (overlap, P, tangential displacement and Q along the contact's first
        # sliding direction, Q*, valid) in a buffer the host drains every check interval
        if self.tracked:
            self.track_pair = ti.Vector.field(2, ti.i32, shape=self.tracked)  # (owner i, j or −1 − wall)
            self.track_count = backend.i32_field(())
            self.track_dir = ti.Vector.field(3, wide, shape=self.tracked)
            self.track_disp = ti.field(wide, shape=self.tracked)
            self.track_samples = ti.field(wide, shape=(self.tracked, track_buffer, 6))
            self.track_step = backend.i32_field(())
            self.track_buffer = track_buffer
            if self.track_first_yielding:
                # a particle's first contact on its first plastic virgin step, held for the claim
                # pass (claim_yielding): the partner code (NO_CLAIM: none) and that step's sample
                self.yield_code = backend.i32_field(n)
                self.yield_code.fill(NO_CLAIM)
                self.yield_dx = ti.Vector.field(3, wide, shape=n)
                self.yield_ft = ti.Vector.field(3, wide, shape=n)
                self.yield_sample = ti.Vector.field(3, wide, shape=n)  # overlap, P, Q*
        # the branch census (compiled and allocated only when asked for): contact-steps per
        # (normal branch code, tangential branch code) of the laws (epdem.kernels.normal_laws, tangential_laws)
        if self.census_on:
            if backend.arch == "vulkan":  # an 8-byte count behind unpadded f32 fields (epdem.kernels.backend)
                raise ValueError("the branch census runs on the CPU and CUDA only")
            self.census = ti.field(ti.i64, shape=(CENSUS_NORMAL_CODES, CENSUS_TANGENTIAL_CODES))
        self.removed_mass = ti.field(f, shape=())
        self.removed_count = backend.i32_field(())
        # the kinetic energy the removed particles carried out (the blow-up check counts it:
        # a blow-up can throw every particle out of the domain)
        self.removed_kinetic = ti.field(wide, shape=())

    def _constants_table(self, constants, shape):
        """{(a, b): {name: value}} as an array (shape + (len(pair_fields),)) for _reset_for_load, in
        the run's float: rounded here as the kernel would round it, so that an f32 run compiles no
        f64-to-f32 assignment."""
        table = np.zeros(tuple(shape) + (len(self.pair_fields),))
        for key, c in constants.items():
            for name, val in c.items():
                table[key][self.pair_fields.index(name)] = val
        return table.astype(runtime.real_numpy())

    # ---------------------------------------------------------------- setup
    def load(self, position, velocity, angular_velocity, radius, density_of_material, material, frozen,
             waiting=None):
        """waiting: particles that enter later through insert() (kind 3, parked outside the grid)."""
        r = np.asarray(radius, float)
        rho = np.asarray(density_of_material, float)[material]
        m = rho * 4.0 / 3.0 * math.pi * r**3
        kind = np.where(frozen, 2, 1).astype(np.int32)
        still = np.asarray(frozen, bool).copy()
        if waiting is not None:
            kind[waiting] = KIND_WAITING
            still |= waiting
        position = np.where(kind[:, None] == KIND_WAITING, self.domain_min - 10.0 * self.cell, position)
        # computed in f64, rounded to the run's float here (as from_numpy would, but without its
        # f64-to-f32 assignment warnings in an f32 run)
        real = runtime.real_numpy()
        self.x.from_numpy(np.asarray(position, float).astype(real))
        self.v.from_numpy(np.where(still[:, None], 0.0, velocity).astype(real))
        self.w.from_numpy(np.where(still[:, None], 0.0, angular_velocity).astype(real))
        self.r.from_numpy(r.astype(real))
        self.m.from_numpy(m.astype(real))
        self.inv_m.from_numpy(np.where(frozen, 0.0, 1.0 / m).astype(real))
        self.inv_i.from_numpy(np.where(frozen, 0.0, 1.0 / (0.4 * m * r * r)).astype(real))
        self.mat.from_numpy(np.asarray(material, np.int32))
        self.kind.from_numpy(kind)
        if self.tracked:
            self._drained = -1
            self._pending_tracked = []
        self._reset_for_load(self._pair_table, self._wall_pair_table)
        self.rebuild()
        self._initial_forces()

    def set_wall(self, index: int, on: bool):
        self.wall_on[index] = 1 if on else 0

    # ---------------------------------------------------------------- kernels
    def _build(self):
        """Build the kernels from the components of epdem.kernels.engine: each builder receives the
        fields and constants it reads (make_context) and the funcs of the components it calls,
        and returns its own funcs and kernels."""
        vec3 = self.model.vec3
        self.wall_velocity = ti.Vector.field(3, vec3.dtype, shape=max(1, self.n_walls))
        for wi, wspec in enumerate(self._walls):
            self.wall_velocity[wi] = vec3(*wspec.get("velocity", (0.0, 0.0, 0.0)))
        self.after_step = runtime.backend().i32_field(())  # what forces_and_kick does after the forces
        self._after_step_mode = -1  # the value last written (a field write is a launch)
        ctx = make_context(self)

        geo = neighbours.make_geometry(ctx)
        params = contacts.make_params(ctx)
        wall_gap = contacts.make_wall_gap(ctx)
        ledger = probes.make_ledger(ctx)
        tracking = probes.make_tracking(ctx)
        inertia = contacts.make_inertia(ctx)
        contact_step = contacts.make_contact_step(ctx, ledger, tracking)
        add_force = contacts.make_add_force(ctx)
        pair_forces, gather_partner_forces = contacts.make_pair_forces(
            ctx, geo.min_image, params.pair_params, contact_step, inertia.rolling_inertia, ledger.account_end,
            add_force)
        touch_wall, leave_wall = contacts.make_wall_contact(ctx, params.wall_params, contact_step,
                                                            inertia.inv_contact_point_inertia, ledger.account_end,
                                                            add_force)
        wall_forces = contacts.make_wall_forces(ctx, wall_gap, touch_wall, leave_wall)
        mesh_forces, gather_triangles = (mesh_contacts.make_mesh_contacts(ctx, touch_wall, leave_wall) if self.meshes
                                         else (None, None))
        verlet = integrate.make_verlet(ctx)
        make_step_body, make_force_kernel = integrate.make_stepping(
            ctx, pair_forces, wall_forces, mesh_forces, tracking.claim_yielding, gather_partner_forces, verlet)

        self.observe_kernel = probes.make_observe(ctx, geo, wall_gap)
        self.observe_ledger_kernel = probes.make_observe_ledger(ctx, geo, params) if self.ledger else None
        self._reset_for_load = make_reset_for_load(ctx)
        self._remove_escaped, self._insert = neighbours.make_domain_kernels(ctx, geo.unwrapped)
        self._bin = neighbours.make_bin_particles(ctx, geo)
        near_walls = neighbours.make_near_walls(ctx, wall_gap)
        self._build_neighbours = neighbours.make_build_neighbours(ctx, geo, near_walls, gather_triangles)
        self._stepping_kernel = make_force_kernel(slip=1.0)
        self._forces_and_kick = self._first_forces_and_kick
        # compiled on first use: by a serial engine only
        self._serial_steps = integrate.make_serial_steps(ctx, make_step_body(1.0), verlet.opening_kick_drift)
        self._make_force_kernel = make_force_kernel
        self._forces_no_slip = None  # compiled on first use (compute_forces)
        self._kick_drift = verlet.kick_drift

    def _first_forces_and_kick(self):
        """The parallel stepping kernel's first launch, which compiles it with Taichi's CFG
        optimization (runtime.full_optimization: 1-2 % of a large run; every other kernel
        compiles without it); later launches call the kernel itself."""
        with runtime.full_optimization():
            out = self._stepping_kernel()
        self._forces_and_kick = self._stepping_kernel
        return out

    # ---------------------------------------------------------------- stepping
    def rebuild(self):
        """Remove escaped particles and rebuild the cell and neighbour lists (no force evaluation:
        the contact history advances only in step())."""
        self._remove_escaped()
        self._bin()
        self._build_neighbours()
        self.rebuilds += 1

    def insert(self, indices, positions, velocities):
        """Waiting particles (kind 3) ``indices`` enter at ``positions`` with ``velocities``
        (ndarrays; placed clear of every other particle by the caller), then the neighbour
        list is rebuilt so that it sees them."""
        idx = np.ascontiguousarray(indices, np.int32)
        if not idx.size:
            return
        if np.any(self.kind.to_numpy()[idx] != KIND_WAITING):
            raise ValueError("insert(): only waiting particles (kind 3) can be inserted")
        self._insert(idx, np.ascontiguousarray(positions, np.float64).reshape(-1, 3),
                     np.ascontiguousarray(velocities, np.float64).reshape(-1, 3))
        self.rebuild()

    def _set_after_step(self, mode: int):
        if mode != self._after_step_mode:
            self.after_step[None] = mode
            self._after_step_mode = mode

    def compute_forces(self):
        """Forces at the current positions without advancing any tangential history (slip = 0):
        what the first half-kick needs after load(). The slip-0 kernel is a second compilation
        of the contact laws, built on first use."""
        if self._forces_no_slip is None:
            self._forces_no_slip = self._make_force_kernel(slip=0.0)
        self._set_after_step(AFTER_NOTHING)
        self._forces_no_slip()

    def force_pass(self):
        """The stepping kernel's force evaluation alone (no kick, no drift): it advances the contact
        history as a step does. For timing the force kernel (benchmarks/phases.py)."""
        self._set_after_step(AFTER_NOTHING)
        if self.serial:
            self._serial_steps(1, 0)
        else:
            self._forces_and_kick()

    def _initial_forces(self):
        """compute_forces() for load(); while nothing moves (particles and walls at rest) the slip
        cannot matter, as it only scales the relative velocity, so the stepping kernel serves and
        a start from rest compiles the contact laws once."""
        moving = bool(np.any(self.v.to_numpy()) or np.any(self.w.to_numpy())
                      or any(np.any(spec.get("velocity", 0.0)) or np.any(spec.get("angular_velocity", 0.0))
                             for spec in self._walls))
        if moving:
            self.compute_forces()
        else:
            self.force_pass()

    def step(self, n_steps: int = 1):
        """Velocity Verlet: kick–drift, (rebuild if needed), forces, kick. Within a call, a
        step's closing kick and the next step's kick–drift share one launch (a launch costs
        ~30 µs from Python, ~50 µs with a return value), and the rebuild criterion comes back
        as its return value. A serial engine (``serial``) runs the steps between two rebuilds
        in one launch. With tracked contacts the call is cut where the sample buffer would wrap,
        and the samples so far are kept on the host for drain_tracked()."""
        if not self.tracked:
            self._advance(n_steps)
            return
        while n_steps > 0:
            room = self.track_buffer - (int(self.track_step[None]) - self._drained)
            if room <= 0:
                self._pending_tracked.append(self._take_tracked())
                continue
            k = min(n_steps, room)
            self._advance(k)
            n_steps -= k

    def _advance(self, n_steps: int):
        if n_steps < 1:
            return
        if self.serial:
            self._set_after_step(AFTER_KICK)
            done = self._serial_steps(n_steps, 1)
            while done < n_steps:
                self.rebuild()
                done += self._serial_steps(n_steps - done, 0)
            return
        due = self._kick_drift() > 1.0
        done = 0
        seen = None  # progress[None] as last read
        while done < n_steps:
            if due:
                self.rebuild()
                due = False
            if done == n_steps - 1:  # the last step closes with its kick alone
                self._set_after_step(AFTER_KICK)
                self._forces_and_kick()
                done += 1
                continue
            # the steps that end with the next step's kick–drift, in one compute graph: after one
            # that calls for a rebuild the rest do nothing, and progress says how many stepped
            k = min(GRAPH_STEPS, n_steps - 1 - done)
            self._set_after_step(AFTER_KICK_DRIFT)
            if seen is None:
                seen = int(self.progress[None])
            self._graph(k).run({})
            now = int(self.progress[None])
            done += ((now - seen) & 0xFFFFFFFF) >> 1  # launches that stepped (the count may wrap)
            due = bool(now & 1)
            seen = now - (now & 1)  # the rebuild above clears the bit

    def _graph(self, k: int):
        """The compute graph of k parallel stepping kernels, built on first use (the kernel compiled
        with Taichi's CFG optimization, as for its first launch from Python)."""
        graph = self._graphs.get(k)
        if graph is None:
            with runtime.full_optimization():
                builder = ti.graph.GraphBuilder()
                for _ in range(k):
                    builder.dispatch(self._stepping_kernel)
                graph = self._graphs[k] = builder.compile()
        return graph

    def set_tracked(self, pairs):
        """Track these contacts: (owner i, partner j) with i < j, or (i, −1 − wall index)."""
        for k, (i, j) in enumerate(pairs[: self.tracked]):
            self.track_pair[k] = (int(i), int(j))
        self.track_count[None] = min(len(pairs), self.tracked)

    def drain_tracked(self):
        """Samples since the last drain: a list per tracked contact of rows
        (step offset, overlap, P, tangential displacement, Q, Q*), oldest first; clears the buffer."""
        if not self.tracked:
            return []
        parts = self._pending_tracked + [self._take_tracked()]
        self._pending_tracked = []
        return [np.vstack([part[k] for part in parts]) for k in range(self.tracked)]

    def _take_tracked(self):
        """The samples in the device buffer since the last take, per tracked contact; clears it."""
        buf = self.track_samples.to_numpy()
        end = int(self.track_step[None])  # step k writes row k % buffer (row 0: the forces after load)
        steps = np.arange(self._drained + 1, end + 1)  # step() never lets the buffer wrap over these
        rows = buf[:, steps % self.track_buffer, :]
        self.track_samples.fill(0.0)
        self._drained = end
        out = []
        for k in range(self.tracked):
            valid = rows[k, :, 5] > 0
            out.append(np.column_stack([steps[valid], rows[k, valid, :5]]))
        return out

    def branch_census(self, reset: bool = True) -> np.ndarray:
        """Contact-steps (pair and wall contacts) per [normal branch code, tangential branch code]
        since the last reset (the engine must be built with branch_census=True)."""
        if not self.census_on:
            raise RuntimeError("this engine was built without branch_census=True")
        counts = self.census.to_numpy()
        if reset:
            self.census.fill(0)
        return counts

    def observe(self) -> dict:
        out = np.zeros(7)
        self.observe_kernel(out)
        res = dict(kinetic_translational=out[0], kinetic_rotational=out[1], potential=out[2],
                   mobile=int(out[3]), contacts=int(out[4]), max_overlap_ratio=out[5],
                   max_contacts_per_particle=int(out[6]))
        if self.ledger:
            led = np.zeros(LEDGER_TERMS + 2)
            self.observe_ledger_kernel(led)
            stored_n, stored_t = led[LEDGER_TERMS], led[LEDGER_TERMS + 1]
            absorbed = led[W_NORMAL] + led[W_DAMPING] + led[W_TANGENTIAL] + led[W_ROLLING]
            res.update(work_normal=led[W_NORMAL], work_damping=led[W_DAMPING], work_tangential=led[W_TANGENTIAL],
                       work_rolling=led[W_ROLLING], wall_work=led[W_WALL], outflow=led[W_OUTFLOW],
                       inflow=led[W_INFLOW],
                       stored_normal=stored_n, stored_tangential=stored_t,
                       dissipated_normal=led[W_NORMAL] + led[W_DAMPING] - stored_n,
                       dissipated_tangential=led[W_TANGENTIAL] + led[W_ROLLING] - stored_t,
                       total=out[0] + out[1] + out[2] + absorbed + led[W_OUTFLOW] - led[W_WALL] - led[W_INFLOW],
                       stored=stored_n + stored_t)
        return res

    # ---------------------------------------------------------------- state export / import
    PARTICLE_FIELDS = ("x", "v", "w", "f", "tq", "r", "m", "inv_m", "inv_i", "mat", "kind")

    def export_state(self) -> dict:
        """Everything a resume needs, as numpy arrays: the particle fields of all N particles
        (removed ones included, so an engine index is the particle's stable id), forces and
        torques (the first half-kick after a resume uses them), the pair-contact table as rows
        (owner, partner, state record), the wall table, the gate states, time, removal counters,
        periodic images, the energy ledger and the tracked contacts."""
        out = {f"particle_{name}": getattr(self, name).to_numpy() for name in self.PARTICLE_FIELDS}
        owner, partner, state, _rows = self.contacts()
        out["contact_owner"] = owner
        out["contact_partner"] = partner
        for key, val in state.items():
            out[f"contact_state_{key}"] = val
        for key, val in self.wstate.to_numpy().items():
            out[f"wall_state_{key}"] = val
        out["wall_touch"] = self.wtouch.to_numpy()
        out["wall_on"] = self.wall_on.to_numpy()
        if self.meshes:  # a mesh contact's normal (its history's key) and distance of the last step
            out["wall_normal"] = self.wnormal.to_numpy()
            out["wall_distance"] = self.claim_d.to_numpy()
        out["engine_time"] = np.float64(self.time[None])
        out["removed_mass"] = np.float64(self.removed_mass[None])
        out["removed_count"] = np.int64(self.removed_count[None])
        out["removed_kinetic"] = np.float64(self.removed_kinetic[None])
        if any(self.periodic):
            out["periodic_image"] = self.image.to_numpy()
        if self.ledger:
            out["ledger_work"] = self.work.to_numpy()
        if self.tracked:
            self.drain_tracked()
            for name in ("track_pair", "track_dir", "track_disp"):
                out[name] = getattr(self, name).to_numpy()
            out["track_count"] = np.int64(self.track_count[None])
            out["track_step"] = np.int64(self.track_step[None])
        return out

    def import_state(self, st: dict):
        """Restore what export_state() wrote (into an engine built for the same scene), then
        rebuild the neighbour list, which re-links every stored contact to its slot."""
        def need(key):
            if key not in st:
                raise ValueError(f"the state has no {key!r} (it was written for another model or build)")
            return st[key]

        for name in self.PARTICLE_FIELDS:
            arr = need(f"particle_{name}")
            if arr.shape[0] != self.n:
                raise ValueError(f"the state holds {arr.shape[0]} particles, the scene {self.n}")
            getattr(self, name).from_numpy(arr)
        owner, partner_of = need("contact_owner"), need("contact_partner")
        # the stored contacts become each owner's rows (owner-sorted, packed); the rebuild
        # below carries them into the rows of the new neighbour list
        order = np.argsort(owner, kind="stable")
        count = np.bincount(owner, minlength=self.n)
        full = np.flatnonzero(count > self.k_slots)
        if full.size:
            i = int(full[0])
            raise ValueError(f"particle {i} has more stored contacts than its {int(self.k_slots[i])} slots")
        if owner.size > self.n_rows:
            raise ValueError(f"the state holds {owner.size} contacts, more than the {self.n_rows} rows of the table")
        table = self.rows.to_numpy()
        table["j"][:owner.size] = partner_of[order]
        table["touch"][:] = 0
        table["touch"][:owner.size] = 1
        for key in table["st"]:
            table["st"][key][:owner.size] = need(f"contact_state_{key}")[order]
        self.rows.from_numpy(table)
        self.row_start.from_numpy(np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int32))
        self.row_count.from_numpy(count.astype(np.int32))
        self.wstate.from_numpy({key: need(f"wall_state_{key}") for key in self.wstate.to_numpy()})
        self.wtouch.from_numpy(need("wall_touch"))
        self.wall_on.from_numpy(need("wall_on"))
        if self.meshes:
            self.wnormal.from_numpy(need("wall_normal"))
            self.claim_d.from_numpy(need("wall_distance"))
        self.time[None] = float(need("engine_time"))
        self.removed_mass[None] = float(need("removed_mass"))
        self.removed_count[None] = int(need("removed_count"))
        # absent from states written before it was kept: the check then counts from the resume
        self.removed_kinetic[None] = float(st["removed_kinetic"]) if "removed_kinetic" in st else 0.0
        if any(self.periodic):
            self.image.from_numpy(need("periodic_image"))
        if self.ledger:
            self.work.from_numpy(need("ledger_work"))
        if self.tracked:
            for name in ("track_pair", "track_dir", "track_disp"):
                getattr(self, name).from_numpy(need(name))
            self.track_count[None] = int(need("track_count"))
            self.track_step[None] = int(need("track_step"))
            self.track_samples.fill(0.0)
            self._drained = int(need("track_step"))
            self._pending_tracked = []
        self.error.fill(ERR_NONE)
        self.rebuild()

    def memory_bytes(self) -> dict:
        """Device memory of the engine's fields: particles (state, candidate scratch, inbox
        ranges, wall table) and the contact-history table (rows: partner, touching flag, inbox
        slot, R* and m*, state record; the partner inbox of forces and torques; the staging copy
        of a rebuild; no inbox with partner atomics), in bytes."""
        from taichi.lang.field import Field
        from taichi.lang.matrix import MatrixField
        from taichi.lang.struct import StructField

        def size(fld):
            if isinstance(fld, StructField):
                return sum(size(member) for member in fld.field_dict.values())
            per = {"f64": 8, "i64": 8, "u64": 8}.get(str(fld.dtype), 4)
            if isinstance(fld, MatrixField):
                per *= fld.n * fld.m
            return per * int(np.prod(fld.shape))

        table = {"rows", "staged", "inbox"}
        out = {"contact_table": 0, "other": 0}
        for name, fld in vars(self).items():
            if isinstance(fld, (Field, StructField)):
                out["contact_table" if name in table else "other"] += size(fld)
        out["total"] = out["contact_table"] + out["other"]
        return out

    def contacts(self):
        """The touching pair contacts (host-side: reads the table): owner i, partner j (i < j),
        their state records (a dict of arrays) and their rows."""
        start, count = self.row_start.to_numpy(), self.row_count.to_numpy()
        owner = np.repeat(np.arange(self.n), count)
        within = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)  # 0, 1, … per owner
        row = np.repeat(start, count) + within
        table = self.rows.to_numpy()
        live = table["touch"][row] == 1
        row = row[live]
        return owner[live], table["j"][row], {key: val[row] for key, val in table["st"].items()}, row

    def find_contact(self, i: int, j: int) -> int:
        """The table row of the touching pair (i < j), or −1 (host-side: reads the table)."""
        owner, partner, _state, row = self.contacts()
        hit = np.flatnonzero((owner == i) & (partner == j))
        return int(row[hit[0]]) if hit.size else -1

    def contact_state(self, row: int) -> dict:
        """The state record in a table row, as a dict of numpy values."""
        return {key: val[row] for key, val in self.rows.to_numpy()["st"].items()}

    def check_errors(self):
        code, who = int(self.error[0]), int(self.error[1])
        return code, who
