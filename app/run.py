"""The run loop: every stage of a scene, stepped in chunks that end on check points, with the
outputs (app/outputs/) written where they are due. A run that fails or is interrupted still
closes every output and writes its last good state."""
from __future__ import annotations

import math
import signal
import time
from types import SimpleNamespace

from .build import refuse_unstable_dt
from .errors import BlowUpError, OutputError, UserError
from .outputs import make_outputs
from .reports import energy_summary, memory_per_particle, pour_report, scene_reports
from .run_options import RunOptions
from .simulation import Simulation

CHECK_EVERY = 200          # steps between NaN / overflow / stage checks
TIME_TOLERANCE_STEPS = 0.01  # times within 1 % of a step count as reached


class Run:
    """One run as the loop and the outputs see it: the simulation, the position in the stage list
    (the cursor, saved with every checkpoint), how the run ends, and its clock."""

    def __init__(self, scene, options: RunOptions, sim: Simulation, outputs: list, log):
        self.scene, self.options, self.sim, self.outputs, self.log = scene, options, sim, outputs, log
        # the clock is a sum of steps, which drifts from steps × dt by round-off (4e-12 s after 80,000
        # steps of 1e-5 s in f64, whole steps in f32): times are compared within a hundredth of a
        # step, so that an event due at t runs at the step that reaches t; --steps N counts steps
        self.t_tol = TIME_TOLERANCE_STEPS * sim.plan.dt
        # poured: per pouring generator, how many particles have entered; pour_step: the step of the
        # last insertion (insertions happen at steps that are multiples of CHECK_EVERY)
        self.cursor = dict(stage=0, stage_t0=None, armed=False, poured=[0] * len(scene.pours), pour_step=-1)
        for output in outputs:
            self.cursor.update(output.cursor_defaults())
        self.status, self.error, self.blown_up, self.stopped_by_output = "completed", None, False, False
        self.signal = None  # the signal that stopped the run, if any
        self.stage = "run"        # the name of the stage being stepped
        self.total = None         # the simulated time the run ends at (set once resumed)
        self.end_step = None      # with --steps: the step the run ends at
        self.removals = []        # (time, wall index) of the wall removals still to come
        self.closed = {}          # the outputs' summary entries, once closed
        self.wall = self.loop_wall = self.loop_log = 0.0  # seconds: the run, its stepping loop, logging in it
        self.loop_particle_steps = 0

    def steps_until(self, t_target: float) -> int:
        """Steps (≥ 1) from now to the first step at or past t_target."""
        return max(1, int(math.ceil((t_target - self.sim.time) / self.sim.plan.dt - TIME_TOLERANCE_STEPS)))

    def reached(self, t: float) -> bool:
        return self.sim.time >= t - self.t_tol

    def finished(self) -> bool:
        """The run's end is reached: its last step with --steps, its end time otherwise."""
        if self.end_step is not None:
            return self.sim.steps >= self.end_step
        return self.reached(self.total)

    def steps_to_end(self) -> int:
        """Steps (≥ 1) from now to the run's end."""
        if self.end_step is not None:
            return max(1, self.end_step - self.sim.steps)
        return self.steps_until(self.total)

    def fail(self, exc: UserError) -> None:
        """The run failed (the first failure is the one reported)."""
        if self.status != "failed":
            self.status, self.error = "failed", str(exc)
            self.blown_up = isinstance(exc, BlowUpError)
            self.stopped_by_output = isinstance(exc, OutputError)

    def log_seconds(self) -> float:
        return sum(output.seconds for output in self.outputs)

    def pour(self) -> None:
        """Insert what is due at a check point on the CHECK_EVERY grid of steps (the same steps
        in a resumed run and in one with checkpoints or dumps)."""
        sim, cursor = self.sim, self.cursor
        if self.scene.pours and sim.steps % CHECK_EVERY == 0 and cursor["pour_step"] != sim.steps:
            sim.pour(cursor["poured"])
            cursor["pour_step"] = sim.steps


def run_scene(scene, options, log=print) -> dict:
    """Run every stage of the scene (from a saved state with options.resume); returns the summary."""
    if not isinstance(options, RunOptions):
        options = RunOptions.from_args(options)
    outputs = make_outputs(options, scene)
    sim = Simulation(scene, arch=options.arch, precision=options.precision, threads=options.threads,
                     dt=options.dt, ledger=not options.no_ledger, log=log)
    refuse_unstable_dt(sim.plan)  # before any output is opened
    run = Run(scene, options, sim, outputs, log)
    _resume(run)
    for output in outputs:
        output.open(run)
    _step_all_stages(run)
    return _summary(run)


def _resume(run: Run) -> None:
    """Continue from options.resume, if given; then the time the run ends at."""
    sim, options = run.sim, run.options
    if options.resume:
        run.cursor.update(sim.resume(options.resume))
        n_stages = max(1, len(run.scene.stages))
        where = (f"stage {run.cursor['stage'] + 1} of {n_stages}" if run.cursor["stage"] < n_stages
                 else "after its last stage")
        run.log(f"resumed {options.resume}: t = {sim.time:.6g} s, step {sim.steps}, {where}")
        if options.duration and options.duration <= sim.time + run.t_tol:
            raise UserError(f"--duration {options.duration:g}: with --resume it is the total simulated time, and "
                            f"the state is at t = {sim.time:.6g} s (give a larger --duration, or --steps N to add "
                            f"N steps)")
    run.total = options.duration if options.duration else run.scene.duration
    if options.steps:
        run.total = sim.time + options.steps * sim.plan.dt
        run.end_step = sim.steps + options.steps


def _step_all_stages(run: Run) -> None:
    """Step every stage, stopping at a check point on a signal or a failure; then close the outputs."""
    def on_signal(signum, frame):
        """Ctrl-C / SIGTERM: stop at the next check point (≤ CHECK_EVERY steps), never inside a
        step, so the state written is a consistent one."""
        run.signal = signum

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGTERM, signal.SIGINT)}
    clock = _Clock(run)
    try:
        _stages(run, clock)
    except KeyboardInterrupt:
        run.status = "interrupted"
    except UserError as exc:
        run.fail(exc)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        clock.stop()
        for output in run.outputs:
            run.closed.update(output.close(run))


class _Clock:
    """The run's wall time, and the stepping loop's: timed from the end of the first chunk, whose
    kernels are compiled on first use (start-up, not stepping)."""

    def __init__(self, run: Run):
        self.run = run
        self.start = time.perf_counter()
        self.loop = None
        self.particle_steps0 = run.sim.particle_steps

    def first_chunk_done(self) -> None:
        if self.loop is None:
            sim = self.run.sim
            self.loop = dict(start=time.perf_counter(), steps=sim.steps, log=self.run.log_seconds(),
                             particle_steps=sim.particle_steps)

    def stop(self) -> None:
        run, sim = self.run, self.run.sim
        now = time.perf_counter()
        run.wall = now - self.start
        if self.loop is not None and sim.steps > self.loop["steps"]:
            run.loop_wall = now - self.loop["start"]
            run.loop_particle_steps = sim.particle_steps - self.loop["particle_steps"]
            run.loop_log = run.log_seconds() - self.loop["log"]
        else:
            run.loop_wall, run.loop_log = run.wall, run.log_seconds()
            run.loop_particle_steps = sim.particle_steps - self.particle_steps0


def _stage_list(run: Run) -> list:
    stages = list(run.scene.stages)
    if not stages:
        stages = [SimpleNamespace(name="run", duration=None, kinetic_energy_below=None, max_time=None,
                                  remove_walls=())]
    sim, cursor = run.sim, run.cursor
    if cursor["stage"] >= len(stages) and not run.finished() and sim.stage_log:
        # resumed after the last stage ended, to run longer: that stage goes on
        cursor.update(stage=len(stages) - 1, stage_t0=sim.stage_log.pop()["start"])
    return stages


def _stages(run: Run, clock: _Clock) -> None:
    sim = run.sim
    run.removals = sorted((w.remove_at, sim.wall_index[w.name]) for w in run.scene.walls
                          if w.remove_at is not None and w.remove_at > sim.time + run.t_tol)
    run.pour()
    for output in run.outputs:
        output.start(run)
    stages = _stage_list(run)
    for index in range(run.cursor["stage"], len(stages)):
        _stage(run, clock, stages, index)
        if run.finished():
            break


def _stage(run: Run, clock: _Clock, stages: list, index: int) -> None:
    """One stage: until its duration (or max_time) has passed, or its kinetic energy has dropped
    below its limit after rising above it (armed: only once the bed has moved)."""
    sim, cursor, stage = run.sim, run.cursor, stages[index]
    for name in stage.remove_walls:
        sim.engine.set_wall(sim.wall_index[name], False)
    if cursor["stage_t0"] is None:  # entering the stage (not resuming inside it)
        cursor.update(stage=index, stage_t0=sim.time, armed=False)
    t_stage0 = cursor["stage_t0"]
    limit = stage.duration if stage.duration else (stage.max_time or math.inf)
    if stage is stages[-1] and stage.duration and stage.duration >= run.scene.duration - 1e-12:
        limit = math.inf  # "to the end": --steps / --duration may run longer or shorter
    run.stage = stage.name
    while not run.finished() and sim.time - t_stage0 < limit - run.t_tol:
        obs = _chunk(run, clock, t_stage0 + limit)
        ended = _kinetic_energy_below(run, stage, obs)
        _write_due(run, obs, ended)
        if ended:
            break
    sim.stage_log.append(dict(name=stage.name, start=t_stage0, end=sim.time))
    cursor.update(stage=index + 1, stage_t0=None, armed=False)


def _chunk(run: Run, clock: _Clock, t_stage_end: float) -> dict:
    """Steps to the next check point: CHECK_EVERY steps on the grid, or fewer to land on the run's
    end, the stage's end (t_stage_end, inf for none), a wall removal or a scheduled output; then
    the removals and pours due there."""
    sim = run.sim
    n_steps = min(CHECK_EVERY - sim.steps % CHECK_EVERY, run.steps_to_end())
    events = [t_stage_end] + ([run.removals[0][0]] if run.removals else [])
    events += [o.due(run) for o in run.outputs if o.lands_check_points]
    for t_event in events:
        if math.isfinite(t_event):
            n_steps = min(n_steps, run.steps_until(t_event))
    obs = sim.advance(n_steps)
    if run.signal is not None:
        raise KeyboardInterrupt
    clock.first_chunk_done()
    while run.removals and sim.time >= run.removals[0][0] - run.t_tol:
        sim.engine.set_wall(run.removals.pop(0)[1], False)
    run.pour()
    return obs


def _kinetic_energy_below(run: Run, stage, obs) -> bool:
    limit = stage.kinetic_energy_below
    if limit is None:
        return False
    ke = obs["kinetic_translational"] + obs["kinetic_rotational"]
    run.cursor["armed"] = run.cursor["armed"] or ke > limit
    return run.cursor["armed"] and ke < limit


def _write_due(run: Run, obs: dict, stage_ended: bool) -> None:
    """The output scheduler at a check point: each output that is due is written, in the order of
    epdem.outputs.OUTPUTS."""
    for output in run.outputs:
        if (output.writes_at_stage_end or not stage_ended) and run.reached(output.due(run)):
            output.write(run, obs)


def _summary(run: Run) -> dict:
    sim, scene = run.sim, run.scene
    obs = sim.observe()
    summary = dict(scene=scene.name, status=run.status, contact_model=scene.contact_model, n_particles=sim.n_mobile,
                   steps=sim.steps, dt=sim.plan.dt, simulated_time=sim.time, wall_time_s=run.loop_wall,
                   startup_s=run.wall - run.loop_wall,
                   particle_steps_per_second=run.loop_particle_steps / max(run.loop_wall - run.loop_log, 1e-9),
                   energy=energy_summary(sim.initial, obs),
                   max_overlap_ratio=sim.max_overlap_ratio, max_contacts_per_particle=sim.max_contacts,
                   removed_particles=obs["removed"], stages=sim.stage_log, neighbour_rebuilds=sim.engine.rebuilds,
                   memory_bytes_per_particle=memory_per_particle(sim.engine))
    if scene.pours:
        summary.update(pour_report(scene, sim, run.cursor["poured"], run.log))
    if run.signal is not None:
        summary["signal"] = signal.Signals(run.signal).name
    summary.update(run.closed)
    summary.update(scene_reports(scene, sim, obs))
    if run.error:
        summary["error"] = run.error
    if run.stopped_by_output:
        summary["stopped"] = f"stopped at t = {sim.time:.6g} s, step {sim.steps}"
    return summary
