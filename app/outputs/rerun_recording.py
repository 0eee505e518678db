"""The Rerun recording (.rrd): walls once, then a frame of particles and series every
record.every of simulated time, at the first check point past it (app/recording.py)."""
from __future__ import annotations

import time

import numpy as np

from epdem.kernels.walls.frames import moves, pose

from ..errors import OutputError, check_writable
from .base import Output

SERIES = ("energy/kinetic", "energy/dissipated_normal", "energy/dissipated_tangential", "energy/stored",
          "counts/contacts", "counts/particles", "discharge/mass")  # recorded under series/
LOOP_EVERY = 500  # samples between redraws of a tracked contact's loops


def make(options, scene, made):
    if options.no_record or not getattr(scene.record, "enabled", True):
        return None
    return RerunRecording(options, scene)


def recording_path(scene, options, resumed_at=None) -> str:
    """--rrd, else the scene's record.path, else <scene name>.rrd; a resumed run without --rrd
    records to <name>.from-<t>s.rrd, so that the recording of the run it resumes is kept."""
    if options.rrd:
        return options.rrd
    path = getattr(scene.record, "path", None) or f"{scene.name}.rrd"
    if resumed_at is not None:
        stem = path[:-4] if path.endswith(".rrd") else path
        path = f"{stem}.from-{resumed_at:.6g}s.rrd"
    return path


class RerunRecording(Output):
    def __init__(self, options, scene):
        self.options, self.scene = options, scene
        self.recorder = None
        self.color_by = getattr(scene.record, "color_by", "speed")

    def cursor_defaults(self) -> dict:
        return dict(next_frame=0.0)

    def open(self, run) -> None:
        from ..recording import Recorder
        path = recording_path(self.scene, self.options, run.sim.time if self.options.resume else None)
        check_writable(path, "--rrd")
        self.every = getattr(self.scene.record, "every", None) or run.total / 100
        self.recorder = Recorder(path, scene_name=self.scene.name, series=SERIES,
                                 tracked_contacts=run.sim.engine.tracked, loop_every=LOOP_EVERY)
        self.recorder.log_walls([dict(w.geometry, type=w.type, name=w.name) for w in self.scene.walls])
        self.moving_walls = [(w.name, dict(w.geometry, velocity=w.velocity)) for w in self.scene.walls
                             if moves(dict(w.geometry, velocity=w.velocity))]

    def start(self, run) -> None:
        if run.sim.time >= run.cursor["next_frame"]:
            self._frame(run, run.sim.observe())
        self.recorder.check()

    def due(self, run) -> float:
        return run.sim.time  # every check point: a failed write stops the run there, not at the end

    def write(self, run, obs) -> None:
        if run.reached(run.cursor["next_frame"]):
            self._frame(run, obs)
        self.recorder.check()

    def _frame(self, run, obs) -> None:
        """One frame: the particles, where the moving walls are, and the series."""
        t0 = time.perf_counter()
        sim = run.sim
        arr = sim.particle_arrays()
        self.recorder.set_time(sim.steps, sim.time)
        self.recorder.log_particles(arr["position"], arr["radius"], speeds=np.linalg.norm(arr["velocity"], axis=1),
                                    material_ids=arr["material"], ids=arr["id"], color_by=self.color_by)
        for name, wall in self.moving_walls:
            self.recorder.log_wall_pose(name, *pose(wall, sim.time))
        values = {"energy/kinetic": obs["kinetic_translational"] + obs["kinetic_rotational"],
                  "counts/contacts": obs["contacts"], "counts/particles": obs["mobile"],
                  "discharge/mass": obs["discharged_mass"]}
        if "total" in obs:
            values.update({"energy/dissipated_normal": obs["dissipated_normal"],
                           "energy/dissipated_tangential": obs["dissipated_tangential"],
                           "energy/stored": obs["stored"]})
        self.recorder.log_scalars(values)
        run.cursor["next_frame"] = sim.time + self.every
        self.seconds += time.perf_counter() - t0

    def close(self, run) -> dict:
        try:
            info = self.recorder.close()
        except OutputError as exc:  # the recording failed after the last check point
            info = self.recorder.close()  # closed now: returns what is there
            run.fail(exc)
        return dict(recording=dict(path=str(info["path"]), bytes=info["bytes"],
                                   logging_share=run.log_seconds() / max(run.wall, 1e-9),
                                   complete=self.recorder.failure is None))
