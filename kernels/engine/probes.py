"""What the engine measures besides the motion: the energy ledger (the work of every contact
force), tracked contacts (one sample per step), and the observation kernels."""
from types import SimpleNamespace

import taichi as ti

from ..normal_laws import N_PLASTIC_VIRGIN
from .constants import LEDGER_TERMS, NO_CLAIM, W_DAMPING, W_NORMAL, W_ROLLING, W_TANGENTIAL
from .contacts import in_plane


def make_ledger(ctx):
    """account, account_end and ledger_old: the energy ledger's ti.funcs (no-ops when the ledger
    is compiled out)."""
    work, vec3, dt, ledger, rolling = ctx.work, ctx.vec3, ctx.dt, ctx.ledger, ctx.rolling
    model = ctx.model

    @ti.func
    def account(i, st: ti.template(), p_old, pt_old, d_old, q_old, o, delta, dxi):
        """Energy ledger: trapezoidal work of this step's contact force over the contact's own
        displacement increments (normal δ, tangential ξ), then remember this step's forces."""
        if ti.static(ledger):
            dd = delta - d_old
            w_c = 0.5 * (p_old + o.p_contact) * dd
            w_d = 0.5 * ((pt_old - p_old) + (o.p - o.p_contact)) * dd
            w_t = 0.0
            if ti.static(model.cfg.tangential != "none"):
                w_t = 0.5 * (q_old + o.ft).dot(dxi)
                st.q_prev = o.ft
            work[i][W_NORMAL] = work[i][W_NORMAL] + w_c
            work[i][W_DAMPING] = work[i][W_DAMPING] + w_d
            work[i][W_TANGENTIAL] = work[i][W_TANGENTIAL] + w_t
            st.delta_prev = delta
            st.p_total_prev = o.p

    @ti.func
    def account_end(i, st, delta, v_rel, w_rel, nrm, slip):
        """The step in which a contact ends: its last force (and rolling torque) falls to zero
        over the step's increments (from the relative velocities v_rel, w_rel)."""
        if ti.static(ledger):
            dd = delta - st.delta_prev
            work[i][W_NORMAL] = work[i][W_NORMAL] + 0.5 * st.p * dd
            work[i][W_DAMPING] = work[i][W_DAMPING] + 0.5 * (st.p_total_prev - st.p) * dd
            if ti.static(model.cfg.tangential != "none"):
                dxi = in_plane(v_rel, nrm) * (dt * slip)
                work[i][W_TANGENTIAL] = work[i][W_TANGENTIAL] + 0.5 * st.q_prev.dot(dxi)
            if ti.static(rolling):
                dtheta = in_plane(w_rel, nrm) * (dt * slip)
                work[i][W_ROLLING] = work[i][W_ROLLING] + -0.5 * st.m_roll_prev.dot(dtheta)

    @ti.func
    def ledger_old(st):
        q_old = vec3(0.0)
        d_old = 0.0
        pt_old = 0.0
        if ti.static(ledger):
            d_old = st.delta_prev
            pt_old = st.p_total_prev
            if ti.static(model.cfg.tangential != "none"):
                q_old = st.q_prev
        return d_old, pt_old, q_old

    return SimpleNamespace(account=account, account_end=account_end, ledger_old=ledger_old)


def make_tracking(ctx):
    """write_sample, track and claim_yielding: the tracked contacts' ti.funcs (no-ops when no
    contact is tracked)."""
    track_pair, track_count, track_dir, track_disp = ctx.track_pair, ctx.track_count, ctx.track_dir, ctx.track_disp
    track_samples, track_step = ctx.track_samples, ctx.track_step
    yield_code, yield_dx, yield_ft, yield_sample = ctx.yield_code, ctx.yield_dx, ctx.yield_ft, ctx.yield_sample
    n_tracked, first_yielding, wide, model = ctx.n_tracked, ctx.first_yielding, ctx.wide, ctx.model

    @ti.func
    def write_sample(slot, dx, delta, p, ft, q_star):
        """This step's sample of tracked contact ``slot``: its first non-zero tangential increment
        fixes the direction along which displacement and force are measured."""
        if track_dir[slot].norm_sqr() == 0.0 and dx.norm_sqr() > 0.0:
            track_dir[slot] = dx.normalized()
        track_disp[slot] += dx.dot(track_dir[slot])
        b = track_step[None] % track_samples.shape[1]
        track_samples[slot, b, 0] = delta
        track_samples[slot, b, 1] = p
        track_samples[slot, b, 2] = track_disp[slot]
        track_samples[slot, b, 3] = ft.dot(track_dir[slot])
        track_samples[slot, b, 4] = q_star
        track_samples[slot, b, 5] = 1.0

    @ti.func
    def track(i, code, st, o, delta, dxi):
        """Sample a tracked contact; in first-yielding mode, hold a contact on its first plastic
        virgin step for :func:`claim_yielding` (one per particle and step), which gives it a slot
        after the contact loop: an atomic counter inside the nested contact loop is what
        lavapipe miscompiles (epdem.kernels.backend)."""
        if ti.static(n_tracked > 0):
            slot = -1
            for kk in range(n_tracked):
                if kk < track_count[None] and track_pair[kk][0] == i and track_pair[kk][1] == code:
                    slot = kk
            q_star = 0.0
            if ti.static("q_star" in model.state_fields):
                q_star = st.q_star
            dx = ti.cast(dxi, wide)
            ft = ti.cast(o.ft, wide)
            if slot >= 0:
                write_sample(slot, dx, delta, o.p, ft, q_star)
            if ti.static(first_yielding):
                if (slot < 0 and o.branch_n == N_PLASTIC_VIRGIN and track_count[None] < n_tracked
                        and yield_code[i] == NO_CLAIM):
                    yield_code[i] = code
                    yield_dx[i] = dx
                    yield_ft[i] = ft
                    yield_sample[i] = ti.Vector([delta, o.p, q_star], wide)

    @ti.func
    def claim_yielding(i):
        """Give the contact that particle i holds (track) the next free slot, with its sample of
        this step; called at the top level of the particle loop after every contact is done."""
        if ti.static(n_tracked > 0 and first_yielding):
            if yield_code[i] != NO_CLAIM:
                kk = ti.atomic_add(track_count[None], 1)
                if kk < n_tracked:
                    track_pair[kk] = ti.Vector([i, yield_code[i]])
                    smp = yield_sample[i]
                    write_sample(kk, yield_dx[i], smp[0], smp[1], yield_ft[i], smp[2])
                yield_code[i] = NO_CLAIM

    return SimpleNamespace(write_sample=write_sample, track=track, claim_yielding=claim_yielding)


def make_observe(ctx, geo, wall_gap):
    """The kernel observe: energies, counts and the largest overlap."""
    x, v, w, r, m, inv_i, kind, rows, row_start, row_count, wtouch = (
        ctx.x, ctx.v, ctx.w, ctx.r, ctx.m, ctx.inv_i, ctx.kind, ctx.rows, ctx.row_start, ctx.row_count, ctx.wtouch)
    n, n_walls, n_columns, gravity, claim_d = ctx.n, ctx.n_walls, ctx.n_columns, ctx.gravity, ctx.claim_d
    mesh_columns = range(n_walls, n_columns) if ctx.meshes else range(0)
    min_image, unwrapped = geo.min_image, geo.unwrapped

    @ti.kernel
    def observe(out: ti.types.ndarray()):
        """out: kinetic (translation), kinetic (rotation), gravity potential
        (−m g·x, x unwrapped), mobile count, pair contacts, max overlap/min radius, max contacts
        of a particle. The sums and maxima are kernel-scope variables, which Taichi reduces per
        thread (one atomic per thread at the end) rather than by an atomic per particle."""
        ke_t, ke_r, potential, overlap = 0.0, 0.0, 0.0, 0.0
        mobile, contacts, most = 0, 0, 0
        for i in range(n):
            if kind[i] == 1:
                ke_t += 0.5 * m[i] * v[i].norm_sqr()
                ke_r += 0.5 * w[i].norm_sqr() / inv_i[i]
                potential += -m[i] * gravity.dot(unwrapped(i))
                mobile += 1
            if kind[i] != 0:
                count = 0
                overlap_i = 0.0  # the largest of i's rows, then one reduction per particle: an f64
                # atomic max is an integer compare-and-swap loop on Vulkan (epdem.kernels.backend)
                for e in range(row_start[i], row_start[i] + row_count[i]):
                    j = rows[e].j
                    if rows[e].touch == 1:
                        count += 1
                        delta = r[i] + r[j] - min_image(x[i] - x[j]).norm()
                        overlap_i = ti.max(overlap_i, delta / ti.min(r[i], r[j]))
                ti.atomic_max(overlap, overlap_i)
                contacts += count
                ti.atomic_max(most, count)
            if kind[i] == 1:
                for wi in ti.static(range(n_walls)):
                    if wtouch[i, wi] == 1:
                        dist, _nrm = wall_gap(wi, x[i])
                        ti.atomic_max(overlap, (r[i] - dist) / r[i])
                for col in ti.static(mesh_columns):  # a mesh contact: its distance of the last step
                    if wtouch[i, col] == 1:
                        ti.atomic_max(overlap, (r[i] - claim_d[i, col]) / r[i])
        out[0] = ke_t
        out[1] = ke_r
        out[2] = potential
        out[3] = mobile
        out[4] = contacts
        out[5] = overlap
        out[6] = most

    return observe


def make_observe_ledger(ctx, geo, params):
    """The kernel observe_ledger: the ledger's work terms and the energy stored in the contacts."""
    x, r, kind, rows, row_start, row_count = ctx.x, ctx.r, ctx.kind, ctx.rows, ctx.row_start, ctx.row_count
    wtouch, wstate, work = ctx.wtouch, ctx.wstate, ctx.work
    n, n_walls, wide, model = ctx.n, ctx.n_walls, ctx.wide, ctx.model
    # (column, wall) of every column with a contact: a wall's own, then the meshes' contact columns
    wall_columns = [(col, wi) for col, wi in enumerate(ctx.column_wall) if col >= n_walls or wi not in
                    [g.wall for g in ctx.meshes]]
    min_image, pair_params, wall_params = geo.min_image, params.pair_params, params.wall_params

    @ti.kernel
    def observe_ledger(out: ti.types.ndarray()):
        """out: the W_* work terms (summed over particles), then stored normal and stored
        tangential (and rolling) energy summed over contacts (a kernel-scope sum, reduced
        per thread as in observe)."""
        total = ti.Vector([0.0] * (LEDGER_TERMS + 2), wide)
        for i in range(n):
            acc = ti.Vector([0.0] * (LEDGER_TERMS + 2), wide)
            for c in ti.static(range(LEDGER_TERMS)):
                acc[c] = work[i][c]
            if kind[i] != 0:
                for e in range(row_start[i], row_start[i] + row_count[i]):
                    if rows[e].touch == 1:
                        j = rows[e].j
                        prm = pair_params(i, j, e)
                        delta = r[i] + r[j] - min_image(x[i] - x[j]).norm()
                        e_n, e_t = model.stored_energy(rows[e].st, prm, delta)
                        acc[LEDGER_TERMS] += e_n
                        acc[LEDGER_TERMS + 1] += e_t
            if kind[i] == 1:
                for col, wi in ti.static(wall_columns):
                    if wtouch[i, col] == 1:
                        prm = wall_params(i, wi)
                        e_n, e_t = model.stored_energy(wstate[i, col], prm, wstate[i, col].delta_prev)
                        acc[LEDGER_TERMS] += e_n
                        acc[LEDGER_TERMS + 1] += e_t
            total += acc
        for c in ti.static(range(LEDGER_TERMS + 2)):
            out[c] = total[c]

    return observe_ledger
