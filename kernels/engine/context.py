"""What every component of the engine reads: its fields and its compile-time constants, in one
namespace that the builders of epdem.kernels.engine receive (a Taichi func captures them by closure,
so the code a builder compiles is the code of the engine's own fields and settings)."""
from types import SimpleNamespace

import taichi as ti

from ..pair_table import make_contact_params
from ..walls import make_gap

# the engine's fields (epdem.kernels.dem.DEMEngine) every builder may read, under the same names
FIELDS = ("x", "v", "w", "tq", "r", "m", "inv_m", "inv_i", "mat", "kind",
          "rows", "staged", "row_start", "row_count", "new_start", "cand", "n_cand", "kcap", "mbase", "mcap",
          "wstate", "wtouch", "wall_on", "wnear", "wall_velocity",
          "cell_count", "cell_start", "cell_fill", "cell_items", "pcell", "scan_total", "scan_offset",
          "pairs", "wall_pairs", "error", "time", "removed_mass", "removed_count", "removed_kinetic",
          "x_ref", "budget", "inv_budget2", "progress", "after_step")
# fields allocated only when their feature is compiled in (None otherwise)
OPTIONAL_FIELDS = ("inbox_start", "inbox_count", "inbox_fill", "inbox", "scan_swap", "work", "image", "census",
                   "track_pair", "track_count", "track_dir", "track_disp", "track_samples", "track_step",
                   "yield_code", "yield_dx", "yield_ft", "yield_sample",
                   "tri_a", "tri_b", "tri_c", "tri_n", "tri_centre", "tri_radius", "mesh_start", "mesh_items",
                   "wnormal", "claim", "claim_d", "claim_n", "mesh_cand", "mesh_cand_count")


def make_context(eng):
    """The fields and constants of engine ``eng`` (its __init__ done, wall_velocity and after_step
    allocated) for the component builders."""
    model = eng.model
    vec3 = model.vec3
    c = SimpleNamespace(**{name: getattr(eng, name) for name in FIELDS})
    for name in OPTIONAL_FIELDS:
        setattr(c, name, getattr(eng, name, None))
    c.fo = eng.f
    c.model = model
    c.vec3 = vec3
    c.params_of = make_contact_params(model)
    c.f = vec3.dtype
    c.wide = eng.wide
    c.n = eng.n
    c.partner_atomics = eng.partner_atomics
    c.n_rows = eng.n_rows
    c.n_cells = eng.n_cells
    c.scan_block = eng.scan_block
    c.pair_fields = eng.pair_fields
    c.budget_per_speed = eng.budget_steps * eng.dt
    c.budget_floor = eng.budget_floor
    c.ledger = eng.ledger
    c.rolling = model.cfg.rolling != "none"
    c.periodic = eng.periodic
    c.any_periodic = any(eng.periodic)
    c.n_tracked = eng.tracked
    c.first_yielding = eng.track_first_yielding
    c.census_on = eng.census_on
    c.gx, c.gy, c.gz = eng.grid
    c.grid = ti.Vector(list(eng.grid), ti.i32)
    c.dmin = vec3(*eng.domain_min)
    c.dmax = vec3(*eng.domain_max)
    c.box = vec3(*(eng.domain_max - eng.domain_min))
    c.cell = vec3(*eng.cell)
    c.park = vec3(*(eng.domain_min - 10.0 * eng.cell))  # removed particles wait here, never binned
    c.skin = eng.skin
    c.dt = eng.dt
    c.gravity = eng.gravity
    c.gaps = [make_gap(wspec, vec3) for wspec in eng._walls]
    c.wall_vel = [vec3(*wspec.get("velocity", (0.0, 0.0, 0.0))) for wspec in eng._walls]
    c.n_walls = eng.n_walls
    c.meshes = eng.meshes
    c.n_listed = eng.n_listed
    c.n_columns = eng.n_columns
    c.column_wall = [int(wi) for wi in eng.column_wall]
    c.one_material = eng.n_materials == 1
    return c
