"""Contact forces: the parameters of a pair or wall contact, the walls' distance function, one
contact's step (kinematics → laws → ledger), and the pair and wall contacts of a particle (a mesh
wall's contacts: epdem.kernels.engine.mesh_contacts)."""
from types import SimpleNamespace

import taichi as ti

from .constants import ERR_CONTACT_SLOTS, W_ROLLING, W_WALL


@ti.func
def in_plane(u, nrm):
    """The part of u in the contact's tangent plane (⟂ nrm)."""
    return u - u.dot(nrm) * nrm


def make_params(ctx):
    """pair_params and wall_params: a contact's parameters (model.Params)."""
    pairs, wall_pairs, rows, mat, r, m = ctx.pairs, ctx.wall_pairs, ctx.rows, ctx.mat, ctx.r, ctx.m
    params_of, one_material = ctx.params_of, ctx.one_material

    @ti.func
    def pair_params(i, j, e):
        """The contact parameters of row e, a contact of i and j: the pair's material constants
        with the row's R* and m*. With one material the constants need no lookup of either
        particle's material (1.5 % of a hopper step)."""
        if ti.static(one_material):
            return params_of(pairs[0, 0], rows[e].r_star, rows[e].m_star)
        else:
            return params_of(pairs[mat[i], mat[j]], rows[e].r_star, rows[e].m_star)

    @ti.func
    def wall_params(i, wi):
        """The contact parameters of particle i against wall wi (R* = r, m* = m)."""
        if ti.static(one_material):
            return params_of(wall_pairs[0, wi], r[i], m[i])
        else:
            return params_of(wall_pairs[mat[i], wi], r[i], m[i])

    return SimpleNamespace(pair_params=pair_params, wall_params=wall_params)


def make_wall_gap(ctx):
    """wall_gap(wi, p): the distance and normal to a wall, the walls moving at wall_vel."""
    gaps, wall_vel, time, n_walls, vec3 = ctx.gaps, ctx.wall_vel, ctx.time, ctx.n_walls, ctx.vec3
    has_gap = [gap is not None for gap in gaps]  # a mesh wall has none (epdem.kernels.engine.mesh_contacts)

    @ti.func
    def wall_gap(wi, p):
        """Distance and normal to wall wi (a runtime index: each wall type is unrolled
        here once, and the contact law below is compiled once for all walls)."""
        dist = 1e30
        nrm = vec3(0.0, 0.0, 1.0)
        for k in ti.static(range(n_walls)):
            if ti.static(has_gap[k]):
                if wi == k:
                    dist, nrm = gaps[k](p - wall_vel[k] * time[None])
        return dist, nrm

    return wall_gap


def make_inertia(ctx):
    """inv_contact_point_inertia and rolling_inertia: the moments of inertia of the rolling mode."""
    inv_i, m, r = ctx.inv_i, ctx.m, ctx.r

    @ti.func
    def inv_contact_point_inertia(i):
        """1/(I + m r²), a sphere's moment of inertia about its contact point (Ai et al. 2011,
        eq. 20); 0 for a frozen particle (infinite inertia)."""
        return inv_i[i] / (1.0 + m[i] * r[i] * r[i] * inv_i[i])

    @ti.func
    def rolling_inertia(i, j):
        """The rolling mode of a pair, (1/I_i' + 1/I_j')^-1 with I' = I + m r² (Ai et al. 2011, eq. 20)."""
        return 1.0 / (inv_contact_point_inertia(i) + inv_contact_point_inertia(j))

    return SimpleNamespace(inv_contact_point_inertia=inv_contact_point_inertia, rolling_inertia=rolling_inertia)


def make_contact_step(ctx, ledger_funcs, tracking):
    """contact_step: one contact's step, with the ledger's and the tracked contacts' bookkeeping
    (epdem.kernels.engine.probes)."""
    model, work, census, vec3, dt = ctx.model, ctx.work, ctx.census, ctx.vec3, ctx.dt
    census_on, ledger, rolling = ctx.census_on, ctx.ledger, ctx.rolling
    account, ledger_old, track = ledger_funcs.account, ledger_funcs.ledger_old, tracking.track

    @ti.func
    def contact_step(i, code, st: ti.template(), prm, delta, nrm, v_rel, w_rel, i_roll, slip):
        """One contact (pair or wall) for this step: kinematics → laws → ledger. v_rel is the
        velocity of i relative to the partner at the contact point, w_rel = ω_i − ω_partner,
        i_roll the moment of inertia of the rolling mode; slip scales the tangential and
        rolling increments (0 only for the force evaluation after load()). Returns the law's
        output and the rolling torque on i."""
        vn = v_rel.dot(nrm)
        vt = v_rel - vn * nrm
        p_old = st.p
        d_old, pt_old, q_old = ledger_old(st)
        dxi = vt * (dt * slip)
        o = model.evaluate(st, prm, delta, -vn, nrm, dxi, vt)
        if ti.static(census_on):
            ti.atomic_add(census[o.branch_n, o.branch_t], 1)
        account(i, st, p_old, pt_old, d_old, q_old, o, delta, dxi)
        track(i, code, st, o, delta, dxi)
        m_roll = vec3(0.0)
        if ti.static(rolling):
            dtheta = in_plane(w_rel, nrm) * (dt * slip)
            m_roll = model.rolling(st, prm, o.p_contact, delta, nrm, w_rel, i_roll, dt * slip)
            if ti.static(ledger):
                work[i][W_ROLLING] = work[i][W_ROLLING] + -0.5 * (st.m_roll_prev + m_roll).dot(dtheta)
                st.m_roll_prev = m_roll
        return o, m_roll

    return contact_step


def make_add_force(ctx):
    """add_force(i, force, torque): add to particle i's force and torque during the contact loop."""
    fo, tq, atomic = ctx.fo, ctx.tq, ctx.partner_atomics

    @ti.func
    def add_force(i, force, torque):
        """With partner atomics other threads add to i concurrently, so i's thread adds atomically
        too; else only i's thread writes i, a plain store."""
        if ti.static(atomic):
            ti.atomic_add(fo[i], force)
            ti.atomic_add(tq[i], torque)
        else:
            fo[i] = fo[i] + force
            tq[i] = tq[i] + torque

    return add_force


def make_pair_forces(ctx, min_image, pair_params, contact_step, rolling_inertia, account_end, add_force):
    """pair_forces and gather_partner_forces: the pair contacts of a particle, and the forces
    its partners left for it in its inbox (None with partner atomics, which need no gather)."""
    x, v, w, fo, tq, r, kind, kcap, error = ctx.x, ctx.v, ctx.w, ctx.fo, ctx.tq, ctx.r, ctx.kind, ctx.kcap, ctx.error
    rows, row_start, row_count = ctx.rows, ctx.row_start, ctx.row_count
    inbox, inbox_start, inbox_count = ctx.inbox, ctx.inbox_start, ctx.inbox_count
    model, vec3, ledger, atomic = ctx.model, ctx.vec3, ctx.ledger, ctx.partner_atomics

    @ti.func
    def pair_forces(i, slip):
        """The pair contacts of particle i, each evaluated once by its lower index i over i's
        rows: i's force and torque are summed in registers. On the CPU they are stored, and the
        force and torque on j are stored in j's inbox (zero when not touching) for
        gather_partner_forces — no atomics (a float atomic is a compare-and-swap loop on the CPU:
        they were 40 % of this loop), and the scattered accesses are stores, which do not stall
        the loop as scattered loads would. With partner atomics (a GPU) j's share is added to j's
        force atomically, only where the pair touches, and i's sum is added to its own force
        (zeroed before the contact loop, epdem.kernels.engine.integrate)."""
        f_i = vec3(0.0)
        t_i = vec3(0.0)
        x_i, v_i, w_i, r_i = x[i], v[i], w[i], r[i]
        alive_i = kind[i] != 0
        owned = 0
        for e in range(row_start[i], row_start[i] + row_count[i]):
            j = rows[e].j
            d = min_image(x_i - x[j])
            d2 = d.norm_sqr()
            reach = r_i + r[j]
            dist = 0.0
            delta = 0.0
            if d2 < reach * reach:  # the square root only for the candidates that touch
                dist = ti.sqrt(d2)
                delta = reach - dist
            f_j = vec3(0.0)
            t_j = vec3(0.0)
            if delta > 0.0 and kind[j] != 0 and alive_i:
                nrm = d * (1.0 / dist)
                prm = pair_params(i, j, e)
                st = rows[e].st
                if rows[e].touch == 0:
                    model.fresh_state(st, prm)
                    rows[e].touch = 1
                owned += 1
                ri_c = r_i - 0.5 * delta
                rj_c = r[j] - 0.5 * delta
                v_rel = (v_i + w_i.cross(-ri_c * nrm)) - (v[j] + w[j].cross(rj_c * nrm))
                o, m_roll = contact_step(i, j, st, prm, delta, nrm, v_rel, w_i - w[j],
                                         rolling_inertia(i, j), slip)
                rows[e].st = st
                force = o.p * nrm - o.ft
                arm = nrm.cross(o.ft)
                f_i += force
                t_i += ri_c * arm + m_roll
                f_j = -force
                t_j = rj_c * arm - m_roll
                if ti.static(atomic):
                    add_force(j, f_j, t_j)
            elif rows[e].touch == 1:
                if ti.static(ledger):
                    dist = ti.sqrt(d2)
                    delta = reach - dist
                    nrm = d * (1.0 / dist)
                    v_rel = (v_i + w_i.cross(-r_i * nrm)) - (v[j] + w[j].cross(r[j] * nrm))
                    account_end(i, rows[e].st, delta, v_rel, w_i - w[j], nrm, slip)
                rows[e].touch = 0
            if ti.static(not atomic):
                slot = rows[e].slot
                inbox[slot].f = f_j
                inbox[slot].t = t_j
        if owned > kcap[i]:
            error[0] = ERR_CONTACT_SLOTS
            error[1] = i
        if ti.static(atomic):
            add_force(i, f_i, t_i)
        else:
            fo[i] = f_i
            tq[i] = t_i

    @ti.func
    def gather_partner_forces(j):
        """Add to j the force and torque left in the rows whose partner it is."""
        f_j = vec3(0.0)
        t_j = vec3(0.0)
        for e in range(inbox_start[j], inbox_start[j] + inbox_count[j]):
            f_j += inbox[e].f
            t_j += inbox[e].t
        fo[j] = fo[j] + f_j
        tq[j] = tq[j] + t_j

    return pair_forces, None if atomic else gather_partner_forces


def make_wall_contact(ctx, wall_params, contact_step, inv_contact_point_inertia, account_end, add_force):
    """touch_wall and leave_wall: one contact of a particle with a wall, its history in a column of
    the wall table (a wall's own column, or one of a mesh wall's contact columns)."""
    v, w, r, work = ctx.v, ctx.w, ctx.r, ctx.work
    wstate, wtouch, wall_on = ctx.wstate, ctx.wtouch, ctx.wall_on
    model, ledger, dt = ctx.model, ctx.ledger, ctx.dt

    @ti.func
    def touch_wall(i, wi, col, delta, nrm, vw, slip):
        """Particle i overlaps wall wi by delta along the normal nrm (from the wall to its centre),
        the wall moving at vw at the contact: the contact's step, its history in column col, its
        force and torque added to i's."""
        prm = wall_params(i, wi)
        st = wstate[i, col]
        if wtouch[i, col] == 0:
            model.fresh_state(st, prm)
            wtouch[i, col] = 1
        ri_c = r[i] - 0.5 * delta
        v_rel = v[i] + w[i].cross(-ri_c * nrm) - vw
        o, m_roll = contact_step(i, -1 - wi, st, prm, delta, nrm, v_rel, w[i],
                                 1.0 / inv_contact_point_inertia(i), slip)
        wstate[i, col] = st
        force = o.p * nrm - o.ft
        add_force(i, force, ri_c * nrm.cross(o.ft) + m_roll)
        if ti.static(ledger):
            work[i][W_WALL] = work[i][W_WALL] + force.dot(vw) * dt

    @ti.func
    def leave_wall(i, wi, col, delta, nrm, vw, slip):
        """No contact of particle i in column col of wall wi this step (overlap delta ≤ 0 along nrm,
        the wall moving at vw): a contact that touched until now ends (the ledger books its last step)."""
        if ti.static(ledger):
            if wtouch[i, col] == 1 and wall_on[wi] == 1:
                v_rel = v[i] + w[i].cross(-r[i] * nrm) - vw
                account_end(i, wstate[i, col], delta, v_rel, w[i], nrm, slip)
        wtouch[i, col] = 0

    return touch_wall, leave_wall


def make_wall_forces(ctx, wall_gap, touch_wall, leave_wall):
    """wall_forces: the contacts of a particle with the walls that have a gap (not the meshes)."""
    x, r, kind, wnear, wall_on, wall_velocity = ctx.x, ctx.r, ctx.kind, ctx.wnear, ctx.wall_on, ctx.wall_velocity
    n_walls = ctx.n_walls

    @ti.func
    def wall_forces(i, slip):
        """The wall contacts of mobile particle i (only the walls near it), added to its force."""
        near = wnear[i]
        if kind[i] == 1 and near != 0:
            for wi in range(n_walls):
                if (near >> wi) & 1 == 0:
                    continue
                dist, nrm = wall_gap(wi, x[i])
                delta = r[i] - dist
                vw = wall_velocity[wi]
                if delta > 0.0 and wall_on[wi] == 1:
                    touch_wall(i, wi, wi, delta, nrm, vw, slip)
                else:
                    leave_wall(i, wi, wi, delta, nrm, vw, slip)

    return wall_forces
