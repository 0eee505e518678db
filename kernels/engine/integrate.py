"""Velocity-Verlet integration: the kick and drift funcs, the step body (forces, then what
after_step asks for), the parallel stepping kernel and the serial kernel that runs the steps
between two rebuilds in one launch."""
from types import SimpleNamespace

import taichi as ti

from .constants import AFTER_KICK_DRIFT, AFTER_NOTHING


def make_verlet(ctx):
    """half_kick, drift, advance_clock, opening_kick_drift and the kernel kick_drift."""
    x, v, w, fo, tq, inv_m, inv_i, kind = ctx.x, ctx.v, ctx.w, ctx.fo, ctx.tq, ctx.inv_m, ctx.inv_i, ctx.kind
    x_ref, inv_budget2, time, track_step, progress = ctx.x_ref, ctx.inv_budget2, ctx.time, ctx.track_step, ctx.progress
    n, f, dt, gravity, n_tracked = ctx.n, ctx.f, ctx.dt, ctx.gravity, ctx.n_tracked

    @ti.func
    def half_kick(i):
        """v += ½ dt a, ω += ½ dt α (velocity Verlet; plain stores: only i's thread writes i)."""
        v[i] = v[i] + 0.5 * dt * (fo[i] * inv_m[i] + gravity)
        w[i] = w[i] + 0.5 * dt * tq[i] * inv_i[i]

    @ti.func
    def drift(i):
        """x += dt v; returns (displacement since the last neighbour rebuild / b_i)²: above 1,
        the list must be rebuilt."""
        x[i] = x[i] + dt * v[i]
        return (x[i] - x_ref[i]).norm_sqr() * inv_budget2[i]

    @ti.func
    def advance_clock():
        time[None] += dt
        if ti.static(n_tracked > 0):
            track_step[None] += 1

    @ti.func
    def opening_kick_drift():
        """The first half of a velocity-Verlet step (half-kick with the current forces, drift);
        returns the largest squared fraction of its budget a particle has moved since the last rebuild."""
        used2 = 0.0  # at a kernel's top level a reduction: thread-local maxima, one atomic per thread
        for i in range(n):
            if kind[i] == 1:
                half_kick(i)
                ti.atomic_max(used2, drift(i))
        advance_clock()
        return used2

    @ti.kernel
    def kick_drift() -> f:
        """The first half-step of a step(n) call; returns above 1 where a rebuild is due: a
        particle is over its budget, or the rebuild bit is still set (a call cut short, e.g. by
        an interrupt, after a compute graph that set it)."""
        used2 = opening_kick_drift()
        if used2 > 1.0:
            progress[None] |= 1
        if progress[None] & 1:
            used2 = ti.max(used2, 2.0)
        return used2

    return SimpleNamespace(half_kick=half_kick, drift=drift, advance_clock=advance_clock,
                           opening_kick_drift=opening_kick_drift, kick_drift=kick_drift)


def make_stepping(ctx, pair_forces, wall_forces, mesh_forces, claim_yielding, gather_partner_forces, verlet):
    """make_step_body(slip) and make_force_kernel(slip): the step body and the parallel stepping
    kernel, slip compiled in."""
    kind, progress, after_step, n, n_walls = ctx.kind, ctx.progress, ctx.after_step, ctx.n, ctx.n_walls
    fo, tq, vec3, atomic = ctx.fo, ctx.tq, ctx.vec3, ctx.partner_atomics
    gathers = gather_partner_forces is not None  # the partner inbox (none with partner atomics)
    half_kick, drift, advance_clock = verlet.half_kick, verlet.drift, verlet.advance_clock
    meshes = mesh_forces is not None

    def make_step_body(slip: float):
        """Contact forces, then what ``mode`` asks for: AFTER_KICK, the second half-kick of this
        velocity-Verlet step; AFTER_KICK_DRIFT, that and the first half of the next step
        (kick_drift); AFTER_NOTHING, no kick. Returns the largest squared budget fraction moved since
        the last rebuild when it drifted (else 0). slip (1, or 0 for a force evaluation that
        must not advance any history) is compiled in: as a runtime value it cost 3 % of a
        hopper step. Its two loops are parallel where the func is called at a kernel's top
        level, serial inside the step loop of the serial kernel; they work on every particle
        where ``live`` is set (it is clear for a launch that must not step). Their range is the
        compiled-in n, not ``live``: a GPU backend launches a loop of runtime length on a grid
        of fixed size (Taichi's Vulkan backend: 65,536 threads), which on lavapipe made a step
        of one sphere cost 13–56 ms. With partner atomics the forces are zeroed first, in a loop
        of their own, since every contact then adds to them."""

        @ti.func
        def step_body(mode, live):
            if ti.static(atomic):
                for i in range(n):
                    if live:
                        fo[i] = vec3(0.0)
                        tq[i] = vec3(0.0)
            for i in range(n):
                if live:
                    pair_forces(i, slip)
                    if ti.static(n_walls > 0):
                        wall_forces(i, slip)
                    if ti.static(meshes):
                        mesh_forces(i, slip)
            used2 = 0.0
            for j in range(n):
                if live:
                    claim_yielding(j)
                    if ti.static(gathers):
                        gather_partner_forces(j)
                    if mode != AFTER_NOTHING and kind[j] == 1:
                        half_kick(j)
                        if mode == AFTER_KICK_DRIFT:
                            half_kick(j)
                            ti.atomic_max(used2, drift(j))
            if mode == AFTER_KICK_DRIFT and live > 0:
                advance_clock()
            return used2

        return step_body

    def make_force_kernel(slip: float):
        """One step body (make_step_body) in one launch and two parallel loops, with the mode
        read from after_step[None]: a field written only when it changes, not an argument,
        as each kernel argument costs a few µs a launch. No return value (a launch in a compute
        graph has none, and from Python it costs ~25 µs): the launch counts itself and sets
        the rebuild bit in ``progress``, and does nothing while that bit is set."""
        step_body = make_step_body(slip)

        @ti.kernel
        def forces_and_kick():
            live = 1
            if progress[None] & 1:
                live = 0
            used2 = step_body(after_step[None], live)
            if live > 0:
                progress[None] += 2
                if used2 > 1.0:
                    progress[None] |= 1

        return forces_and_kick

    return make_step_body, make_force_kernel


def make_serial_steps(ctx, serial_body, opening_kick_drift):
    """The kernel serial_steps(k, opening), stepping with serial_body (a step body of slip 1)."""
    after_step = ctx.after_step

    @ti.kernel
    def serial_steps(k: ti.i32, opening: ti.i32) -> ti.i32:
        """Up to k steps in one launch, on one thread (a serial engine: small N, or one thread),
        where a step's work is far below what a launch and its parallel loops cost (~100 µs): the
        first step's kick–drift when ``opening``, then steps that end with the next step's
        kick–drift, but for the k-th, which does what after_step[None] asks for. Returns
        the number of steps whose forces were done: fewer than k where a rebuild is due
        before the next one's forces. The same arithmetic in the same order as step() with
        forces_and_kick."""
        used2 = 0.0
        if opening:
            used2 = opening_kick_drift()
        done = 0
        last_mode = after_step[None]
        ti.loop_config(serialize=True)
        for s in range(k):
            if used2 > 1.0:
                break
            mode = AFTER_KICK_DRIFT
            if s == k - 1:
                mode = last_mode
            used2 = serial_body(mode, 1)
            done = s + 1
        return done

    return serial_steps
