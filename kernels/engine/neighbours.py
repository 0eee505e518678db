"""Neighbour search: periodic geometry, the uniform-grid cell list (counting sort and scan), the
neighbour (Verlet) list's rows with their carried-over contact history, and the particles that
leave or enter the domain (epdem.kernels.dem, module docstring: data layout)."""
from types import SimpleNamespace

import taichi as ti

from ..pair_table import reduced
from .constants import ERR_NEIGHBOUR_SLOTS, W_INFLOW, W_OUTFLOW


def make_geometry(ctx):
    """min_image, unwrapped, cell_of, cell_id and neighbour_column: ti.funcs of the domain's
    periodic axes and cell grid."""
    x, image, cell_start = ctx.x, ctx.image, ctx.cell_start
    f, box, dmin, cell, grid = ctx.f, ctx.box, ctx.dmin, ctx.cell, ctx.grid
    gx, gy, gz = ctx.gx, ctx.gy, ctx.gz
    periodic, any_periodic = ctx.periodic, ctx.any_periodic

    @ti.func
    def min_image(d):
        """The separation vector of the nearest periodic images (identity on other axes)."""
        if ti.static(any_periodic):
            for a in ti.static(range(3)):
                if ti.static(periodic[a]):
                    d[a] -= box[a] * ti.round(d[a] / box[a])
        return d

    @ti.func
    def unwrapped(i):
        """Position of i counted without periodic wrapping (for the work of gravity)."""
        p = x[i]
        if ti.static(any_periodic):
            p += ti.cast(image[i], f) * box
        return p

    @ti.func
    def cell_of(p):
        c = ti.cast(ti.floor((p - dmin) / cell), ti.i32)
        c[0] = ti.min(ti.max(c[0], 0), gx - 1)
        c[1] = ti.min(ti.max(c[1], 0), gy - 1)
        c[2] = ti.min(ti.max(c[2], 0), gz - 1)
        return c

    @ti.func
    def cell_id(c):
        return (c[0] * gy + c[1]) * gz + c[2]

    @ti.func
    def neighbour_column(ci, dcol):
        """The cells of column dcol ∈ [0, 9) around cell ci (x, y offsets −1 … 1, z from ci's
        z − 1 to z + 1): z is the fastest cell index, so their particles are one range of
        cell_items, or two where a periodic z axis wraps. Returns (a0, a1, b0, b1), the
        ranges [a0, a1) and [b0, b1) (empty outside a non-periodic grid)."""
        c = ci + ti.Vector([dcol // 3 - 1, dcol % 3 - 1, 0])
        inside = True
        for ax in ti.static(range(2)):
            if ti.static(periodic[ax]):
                c[ax] = (c[ax] + grid[ax]) % grid[ax]
            elif c[ax] < 0 or c[ax] >= grid[ax]:
                inside = False
        a0 = 0
        a1 = 0
        b0 = 0
        b1 = 0
        if inside:
            base = (c[0] * gy + c[1]) * gz
            z0 = c[2] - 1
            z1 = c[2] + 1
            if ti.static(periodic[2]):
                if z0 < 0:  # the wrapped cell gz − 1, then 0 … z1
                    b0, b1 = cell_start[base + gz - 1], cell_start[base + gz]
                    z0 = 0
                elif z1 >= gz:  # z0 … gz − 1, then the wrapped cell 0
                    b0, b1 = cell_start[base], cell_start[base + 1]
                    z1 = gz - 1
            else:
                z0 = ti.max(z0, 0)
                z1 = ti.min(z1, gz - 1)
            a0, a1 = cell_start[base + z0], cell_start[base + z1 + 1]
        return a0, a1, b0, b1

    return SimpleNamespace(min_image=min_image, unwrapped=unwrapped, cell_of=cell_of, cell_id=cell_id,
                           neighbour_column=neighbour_column)


def make_exclusive_scan(size, block, scan_total, scan_offset, scan_swap=None):
    """A ti.func (count, start): start[k] = Σ_{l<k} count[l] for k = 0 … size (start has
    size + 1 entries). Blocks of ``block`` entries are scanned in parallel, one thread a block,
    then the block totals: in one serialized loop (the CPU), or, given scan_swap (a second buffer
    of the totals' size), in ⌈log₂ blocks⌉ parallel passes of Hillis & Steele's inclusive scan
    (1986; a GPU, where a loop on one thread would hold up the rebuild); then the block offsets are
    added in parallel. Every backend runs it (Taichi's parallel scan does not run on the CPU)."""
    blocks = (size + block - 1) // block
    parallel_totals = scan_swap is not None
    passes = (blocks - 1).bit_length()  # 2**passes ≥ blocks
    # pass p reads the totals from one buffer and writes the other: the last pass leaves them in
    last = scan_total if passes % 2 == 0 else scan_swap

    @ti.func
    def exclusive_scan(count: ti.template(), start: ti.template()):
        for b in range(blocks):
            acc = 0
            for k in range(b * block, ti.min((b + 1) * block, size)):
                start[k] = acc
                acc += count[k]
            scan_total[b] = acc
        if ti.static(parallel_totals):
            for p in ti.static(range(passes)):  # after pass p, entry b sums the 2^(p+1) totals up to b
                src, dst = ti.static((scan_total, scan_swap) if p % 2 == 0 else (scan_swap, scan_total))
                for b in range(blocks):
                    total = src[b]
                    if b >= (1 << p):
                        total += src[b - (1 << p)]
                    dst[b] = total
            for b in range(blocks + 1):
                offset = 0
                if b > 0:
                    offset = last[b - 1]
                scan_offset[b] = offset
        else:
            ti.loop_config(serialize=True)
            for b in range(blocks):
                if b == 0:
                    scan_offset[0] = 0
                scan_offset[b + 1] = scan_offset[b] + scan_total[b]
        for k in range(size):
            start[k] = start[k] + scan_offset[k // block]
        start[size] = scan_offset[blocks]

    return exclusive_scan


def make_near_walls(ctx, wall_gap):
    """near_walls(i), from the walls' distance function wall_gap (epdem.kernels.engine.contacts)."""
    x, r, budget, wall_velocity, n_walls = ctx.x, ctx.r, ctx.budget, ctx.wall_velocity, ctx.n_walls
    meshes = [g.wall for g in ctx.meshes]
    with_gap = sum(1 << wi for wi in range(n_walls) if wi not in meshes)

    @ti.func
    def near_walls(i):
        """Bit mask of the walls that particle i can touch before the next rebuild: within
        r + 2 b_i now (it moves less than b_i until then), and every moving wall; not the mesh
        walls, whose contacts are searched every step (epdem.kernels.engine.mesh_contacts)."""
        mask = 0
        for wi in range(n_walls):
            dist, _nrm = wall_gap(wi, x[i])
            if dist < r[i] + 2.0 * budget[i] or wall_velocity[wi].norm_sqr() > 0.0:
                mask |= 1 << wi
        if ti.static(meshes):
            mask &= with_gap
        return mask

    return near_walls


def make_domain_kernels(ctx, unwrapped):
    """The kernels remove_escaped and insert: particles that leave the domain, and waiting
    particles that enter it."""
    x, v, w, m, inv_i, kind, image, work = ctx.x, ctx.v, ctx.w, ctx.m, ctx.inv_i, ctx.kind, ctx.image, ctx.work
    removed_mass, removed_count, removed_kinetic = ctx.removed_mass, ctx.removed_count, ctx.removed_kinetic
    n, vec3, wide, gravity, ledger = ctx.n, ctx.vec3, ctx.wide, ctx.gravity, ctx.ledger
    dmin, dmax, box, park = ctx.dmin, ctx.dmax, ctx.box, ctx.park
    periodic, any_periodic = ctx.periodic, ctx.any_periodic

    @ti.kernel
    def remove_escaped():
        """Wrap positions back into the box along periodic axes; remove particles that left it
        along the others (or whose position is not finite)."""
        for i in range(n):
            if kind[i] == 1:
                if ti.static(any_periodic):
                    for a in ti.static(range(3)):
                        if ti.static(periodic[a]):
                            k = ti.cast(ti.floor((x[i][a] - dmin[a]) / box[a]), ti.i32)
                            x[i][a] -= k * box[a]
                            image[i][a] += k
                p = x[i]
                out = False
                for d in ti.static(range(3)):
                    if ti.static(not periodic[d]):
                        if p[d] < dmin[d] or p[d] > dmax[d]:
                            out = True
                    if ti.math.isnan(p[d]):
                        out = True
                if out:
                    ke_i = 0.5 * m[i] * v[i].norm_sqr() + 0.5 * w[i].norm_sqr() / inv_i[i]
                    if ti.static(ledger):
                        work[i][W_OUTFLOW] = work[i][W_OUTFLOW] + (ke_i - m[i] * gravity.dot(unwrapped(i)))
                    kind[i] = 0
                    ti.atomic_add(removed_mass[None], m[i])
                    ti.atomic_add(removed_count[None], 1)
                    ti.atomic_add(removed_kinetic[None], ti.cast(ke_i, wide))
                    v[i] = vec3(0.0)
                    w[i] = vec3(0.0)
                    x[i] = park

    @ti.kernel
    def insert(idx: ti.types.ndarray(), pos: ti.types.ndarray(), vel: ti.types.ndarray()):
        """Waiting particles idx[k] enter at pos[k] with vel[k] (no spin); the ledger books the
        kinetic and potential energy they bring in."""
        for k in range(idx.shape[0]):
            i = idx[k]
            x[i] = vec3(pos[k, 0], pos[k, 1], pos[k, 2])
            v[i] = vec3(vel[k, 0], vel[k, 1], vel[k, 2])
            w[i] = vec3(0.0)
            kind[i] = 1
            if ti.static(ledger):
                work[i][W_INFLOW] += 0.5 * m[i] * v[i].norm_sqr() - m[i] * gravity.dot(unwrapped(i))

    return remove_escaped, insert


def make_bin_particles(ctx, geo):
    """The kernel bin_particles: the cell list, a counting sort of the particles by cell."""
    x, kind, pcell, n = ctx.x, ctx.kind, ctx.pcell, ctx.n
    cell_count, cell_start, cell_fill, cell_items = ctx.cell_count, ctx.cell_start, ctx.cell_fill, ctx.cell_items
    cell_id, cell_of = geo.cell_id, geo.cell_of
    scan_cells = make_exclusive_scan(ctx.n_cells, ctx.scan_block, ctx.scan_total, ctx.scan_offset, ctx.scan_swap)

    @ti.kernel
    def bin_particles():
        for c in range(cell_count.shape[0]):
            cell_count[c] = 0
        for i in range(n):
            pcell[i] = -1
            if kind[i] == 1 or kind[i] == 2:  # not removed (0) or waiting (3)
                c = cell_id(cell_of(x[i]))
                pcell[i] = c
                ti.atomic_add(cell_count[c], 1)
        scan_cells(cell_count, cell_start)
        for c in range(cell_count.shape[0]):
            cell_fill[c] = cell_start[c]
        for i in range(n):
            if pcell[i] >= 0:
                slot = ti.atomic_add(cell_fill[pcell[i]], 1)
                cell_items[slot] = i

    return bin_particles


def make_build_neighbours(ctx, geo, near_walls, gather_triangles):
    """The kernel build_neighbours: the neighbour list's rows, from the cell list, and the triangles of
    the meshes at rest each particle may touch (gather_triangles, None without such meshes)."""
    listing = gather_triangles is not None
    x, v, r, m, kind, x_ref = ctx.x, ctx.v, ctx.r, ctx.m, ctx.kind, ctx.x_ref
    budget, inv_budget2, progress, error = ctx.budget, ctx.inv_budget2, ctx.progress, ctx.error
    rows, staged, row_start, row_count, new_start = ctx.rows, ctx.staged, ctx.row_start, ctx.row_count, ctx.new_start
    inbox_start, inbox_count, inbox_fill = ctx.inbox_start, ctx.inbox_count, ctx.inbox_fill
    inboxes = not ctx.partner_atomics
    cand, n_cand, mbase, mcap, wnear, cell_items = ctx.cand, ctx.n_cand, ctx.mbase, ctx.mcap, ctx.wnear, ctx.cell_items
    n, n_rows, n_walls, skin = ctx.n, ctx.n_rows, ctx.n_walls, ctx.skin
    budget_per_speed, budget_floor = ctx.budget_per_speed, ctx.budget_floor
    min_image, cell_of, neighbour_column = geo.min_image, geo.cell_of, geo.neighbour_column
    scan_particles = make_exclusive_scan(n, ctx.scan_block, ctx.scan_total, ctx.scan_offset, ctx.scan_swap)

    @ti.kernel
    def build_neighbours():
        """Collect each particle's candidates, pack them into rows (a scan of the counts)
        carrying every touching contact's state over from its old row, and give each row
        its slot in the partner's inbox (without partner atomics). First each particle's
        displacement budget.
        The inbox counts and slots are taken by integer atomics in flat loops over the rows,
        never inside a loop nested in the particle loop: Mesa's lavapipe Vulkan driver
        (22.3) stops running an invocation's loops where an integer atomic sits in a loop
        with bounds read from memory inside another loop, and the rebuild then found no
        candidates at all. A single thread takes the slots in row order, which is particle
        order, as before."""
        progress[None] -= progress[None] & 1  # the rebuild is no longer due
        for j in range(n):
            if ti.static(inboxes):
                inbox_count[j] = 0
                inbox_fill[j] = 0
            b = ti.min(ti.max(v[j].norm() * budget_per_speed, budget_floor), 0.5 * skin)
            budget[j] = b
            inv_budget2[j] = 1.0 / (b * b)
        for i in range(n):
            x_ref[i] = x[i]
            if ti.static(n_walls > 0):
                wnear[i] = near_walls(i)
            if ti.static(listing):
                gather_triangles(i)
            m0 = mbase[i]
            count = 0
            if kind[i] == 1 or kind[i] == 2:
                x_i, r_i, b_i = x[i], r[i], budget[i]
                mobile_i = kind[i] == 1
                ci = cell_of(x_i)
                for dcol in range(9):  # runtime loops: unrolling costs compile time
                    a0, a1, b0, b1 = neighbour_column(ci, dcol)
                    for k in range(a0, a1 + b1 - b0):  # the range [a0, a1), then [b0, b1)
                        s = k
                        if k >= a1:
                            s = b0 + k - a1
                        j = cell_items[s]
                        if j > i and (mobile_i or kind[j] == 1):
                            reach = r_i + r[j] + b_i + budget[j]
                            if min_image(x[j] - x_i).norm_sqr() < reach * reach:
                                if count < mcap[i]:
                                    cand[m0 + count] = j
                                else:
                                    error[0] = ERR_NEIGHBOUR_SLOTS
                                    error[1] = i
                                count += 1
            n_cand[i] = ti.min(count, mcap[i])
        scan_particles(n_cand, new_start)  # the rows of i start at new_start[i]
        for i in range(n):
            o0, o1 = row_start[i], row_start[i] + row_count[i]
            for c in range(n_cand[i]):
                j = cand[mbase[i] + c]
                e = new_start[i] + c
                if e < n_rows:
                    staged[e].j = j
                    staged[e].touch = 0
                    for o in range(o0, o1):  # the history of (i, j), if they touch
                        if rows[o].j == j and rows[o].touch == 1:
                            staged[e].touch = 1
                            staged[e].st = rows[o].st
                else:
                    error[0] = ERR_NEIGHBOUR_SLOTS
                    error[1] = i
        if ti.static(inboxes):
            for e in range(ti.min(new_start[n], n_rows)):  # each row is one entry in its partner's inbox
                ti.atomic_add(inbox_count[staged[e].j], 1)
            scan_particles(inbox_count, inbox_start)
            for e in range(ti.min(new_start[n], n_rows)):
                j = staged[e].j
                staged[e].slot = inbox_start[j] + ti.atomic_add(inbox_fill[j], 1)
        for i in range(n):
            e0 = new_start[i]
            e1 = ti.min(e0 + n_cand[i], n_rows)
            row_start[i] = e0
            row_count[i] = ti.max(e1 - e0, 0)
            for e in range(e0, e1):
                j = staged[e].j
                rows[e].j = j
                rows[e].touch = staged[e].touch
                if ti.static(inboxes):
                    rows[e].slot = staged[e].slot
                rows[e].r_star = reduced(r[i], r[j])
                rows[e].m_star = reduced(m[i], m[j])
                rows[e].st = staged[e].st

    return build_neighbours
