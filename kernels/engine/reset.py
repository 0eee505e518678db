"""What load() clears and sets on the device, in one kernel."""
import taichi as ti

from .constants import ERR_NONE, LEDGER_TERMS


def make_reset_for_load(ctx):
    """The kernel reset_for_load(pair_table, wall_pair_table)."""
    row_count, row_start, image, work = ctx.row_count, ctx.row_start, ctx.image, ctx.work
    wtouch, wall_on, census, error, time = ctx.wtouch, ctx.wall_on, ctx.census, ctx.error, ctx.time
    track_pair, track_dir, track_disp = ctx.track_pair, ctx.track_dir, ctx.track_disp
    track_samples, track_count, track_step = ctx.track_samples, ctx.track_count, ctx.track_step
    removed_mass, removed_count, removed_kinetic = ctx.removed_mass, ctx.removed_count, ctx.removed_kinetic
    n, wide, ledger, any_periodic = ctx.n, ctx.wide, ctx.ledger, ctx.any_periodic
    census_on, n_tracked, pair_fields = ctx.census_on, ctx.n_tracked, ctx.pair_fields
    state_members = [getattr(ctx.wstate, name) for name in ctx.model.state_fields]
    state_length = [member.n if isinstance(member, ti.MatrixField) else 0 for member in state_members]
    pair_members = [getattr(ctx.pairs, name) for name in pair_fields]
    wall_pair_members = [getattr(ctx.wall_pairs, name) for name in pair_fields]

    @ti.kernel
    def reset_for_load(pair_table: ti.types.ndarray(), wall_pair_table: ti.types.ndarray()):
        """What load() clears and sets, in one kernel (a field's fill() or a write from Python
        is one compiled kernel per field and struct member: ~2 s of a cold start): no rows,
        no wall contacts (zero states keep exported states clean; a contact starts from
        fresh_state), every wall on, the pair constants, the clock, counters and errors."""
        for i in range(n):
            row_count[i] = 0
            row_start[i] = 0
            if ti.static(any_periodic):
                image[i] = ti.Vector([0, 0, 0])
            if ti.static(ledger):
                work[i] = ti.Vector.zero(wide, LEDGER_TERMS)
        for i, k in wtouch:
            wtouch[i, k] = 0
            for c in ti.static(range(len(state_members))):
                if ti.static(state_length[c] > 0):
                    state_members[c][i, k] = ti.Vector.zero(state_members[c].dtype, state_length[c])
                else:
                    state_members[c][i, k] = 0
        for k in wall_on:
            wall_on[k] = 1
        for a, b in ti.ndrange(pair_table.shape[0], pair_table.shape[1]):
            for c in ti.static(range(len(pair_fields))):
                pair_members[c][a, b] = pair_table[a, b, c]
        for a, b in ti.ndrange(wall_pair_table.shape[0], wall_pair_table.shape[1]):
            for c in ti.static(range(len(pair_fields))):
                wall_pair_members[c][a, b] = wall_pair_table[a, b, c]
        if ti.static(census_on):
            for a, b in census:
                census[a, b] = 0
        if ti.static(n_tracked > 0):
            for k in range(n_tracked):
                track_pair[k] = ti.Vector([-1, -1])
                track_dir[k] = ti.Vector([0.0, 0.0, 0.0], wide)
                track_disp[k] = 0.0
            for k, b, c in track_samples:
                track_samples[k, b, c] = 0.0
            track_count[None] = 0
            track_step[None] = 0
        error[0] = ERR_NONE
        error[1] = ERR_NONE
        time[None] = 0.0
        removed_mass[None] = 0.0
        removed_count[None] = 0
        removed_kinetic[None] = 0.0

    return reset_for_load
