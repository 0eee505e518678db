"""--vtk DIR [--vtk-every T]: VTK XML files for ParaView (docs/outputs.md).

* ``particles_NNNNNN.vtu``, one per frame: the particles as points with their point data (id,
  radius, material, velocity, angular_velocity, force, contacts); the field data holds the time
  (TimeValue) and each material's name as an array ``material NAME`` = its integer;
* ``walls.vtu``: the walls that neither move nor are removed, once; ``walls_NNNNNN.vtu`` per frame:
  those that move (where they are then) or are removed (while they are still there);
* ``<scene>.pvd``: the time series ParaView opens, rewritten after every frame.

The wall surfaces and lines are those the recording draws (epdem.kernels.walls.wall_geometry); cell
data ``wall`` is the wall's index, field data ``wall NAME`` = that index. Files are written by
pyevtk into a scratch folder, then copied whole into DIR through epdem.output_file.write_whole, so
a failed write stops the run at its check point with one line, as for the other outputs.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np

from epdem.kernels.walls.frames import moves, pose

from ..errors import OutputError
from ..output_file import write_whole
from .base import Output, output_folder


def make(options, scene, made):
    if not options.vtk:
        return None
    return Vtk(output_folder(options.vtk, "--vtk"), options.vtk_every or scene.record.every or scene.duration / 100,
               scene)


def _moves_or_goes(scene, wall) -> bool:
    removed_by_stage = any(wall.name in stage.remove_walls for stage in scene.stages)
    return moves(dict(wall.geometry, velocity=wall.velocity)) or wall.remove_at is not None or removed_by_stage


class Vtk(Output):
    lands_check_points = True

    def __init__(self, folder: Path, every: float, scene):
        self.folder, self.every, self.scene = folder, every, scene
        self.series = f"{scene.name}.pvd"
        dynamic = [_moves_or_goes(scene, w) for w in scene.walls]
        self.static_walls = [i for i, d in enumerate(dynamic) if not d]
        self.dynamic_walls = [i for i, d in enumerate(dynamic) if d]
        self._scratch = None

    def cursor_defaults(self) -> dict:
        return dict(next_vtk=0.0, vtk_times=[])

    def open(self, run) -> None:
        self._scratch = tempfile.TemporaryDirectory(prefix="epdem-vtk-")
        if self.static_walls:
            self._write_walls("walls.vtu", run, self.static_walls)

    def start(self, run) -> None:
        if run.sim.time >= run.cursor["next_vtk"]:
            self.write(run, None)

    def due(self, run) -> float:
        return run.cursor["next_vtk"]

    def write(self, run, obs) -> None:
        sim, cursor = run.sim, run.cursor
        index = len(cursor["vtk_times"])
        self._write_particles(f"particles_{index:06d}.vtu", sim)
        if self.dynamic_walls:
            self._write_walls(f"walls_{index:06d}.vtu", run, self.dynamic_walls)
        cursor["vtk_times"].append(sim.time)
        cursor["next_vtk"] = sim.time + self.every
        self._write_series(cursor["vtk_times"])

    def close(self, run) -> dict:
        if self._scratch is not None:
            self._scratch.cleanup()
        return dict(vtk=dict(folder=str(self.folder), series=str(self.folder / self.series),
                             frames=len(run.cursor["vtk_times"])))

    # ------------------------------------------------------------------ files
    def _copy_in(self, name: str, write_scratch) -> None:
        """``write_scratch(stem)`` writes ``stem + ext`` in the scratch folder with pyevtk; the
        file is then written whole to DIR/name."""
        scratch = Path(self._scratch.name) / name
        target = self.folder / name
        try:
            write_scratch(str(scratch.with_suffix("")))
        except OSError as exc:
            raise OutputError(target, exc) from None
        try:
            write_whole(target, lambda fh: _copy(scratch, fh))
        finally:
            scratch.unlink(missing_ok=True)

    def _write_particles(self, name: str, sim) -> None:
        from pyevtk.hl import pointsToVTK
        arr, loads = sim.particle_arrays(), sim.particle_loads()
        x = arr["position"]
        data = dict(id=arr["id"].astype(np.int64), radius=arr["radius"].astype(np.float64),
                    material=arr["material"].astype(np.int32), velocity=_vector(arr["velocity"]),
                    angular_velocity=_vector(arr["angular_velocity"]), force=_vector(loads["force"]),
                    contacts=loads["contacts"].astype(np.int32))
        field = dict(TimeValue=np.array([sim.time]), **{f"material {m}": np.array([i], np.int32)
                                                         for i, m in enumerate(self.scene.material_names)})
        self._copy_in(name, lambda stem: pointsToVTK(stem, *_vector(x), data=data, fieldData=field))

    def _write_walls(self, name: str, run, walls: list) -> None:
        from pyevtk.hl import unstructuredGridToVTK
        on = run.sim.engine.wall_on.to_numpy()
        shown = [i for i in walls if on[i] == 1]
        points, connectivity, offsets, types, wall_of = _wall_cells(self.scene, shown, run.sim.time)
        field = dict(TimeValue=np.array([run.sim.time]),
                     **{f"wall {w.name}": np.array([i], np.int32) for i, w in enumerate(self.scene.walls)})
        self._copy_in(name, lambda stem: unstructuredGridToVTK(
            stem, *_vector(points), connectivity=connectivity, offsets=offsets, cell_types=types,
            cellData=dict(wall=wall_of), fieldData=field))

    def _write_series(self, times: list) -> None:
        """The .pvd: per frame, the particles (part 0), the fixed walls (part 1), the moving ones (part 2)."""
        from pyevtk.vtk import VtkGroup

        def write_scratch(stem):
            group, root = VtkGroup(stem), Path(stem).parent
            for k, t in enumerate(times):
                parts = [f"particles_{k:06d}.vtu"] + (["walls.vtu"] if self.static_walls else []) + (
                    [f"walls_{k:06d}.vtu"] if self.dynamic_walls else [])
                for part, name in enumerate(parts):
                    group.addFile(str(root / name), sim_time=t, part=str(part))
            group.save()
        self._copy_in(self.series, write_scratch)


def _copy(path: Path, fh) -> None:
    with open(path, "rb") as src:
        shutil.copyfileobj(src, fh)


def _vector(a: np.ndarray) -> tuple:
    """pyevtk's form of an (n, 3) array: three contiguous component arrays."""
    a = np.asarray(a, np.float64)
    return tuple(np.ascontiguousarray(a[:, k]) for k in range(3))


def _wall_cells(scene, walls: list, t: float):
    """The walls' drawing (triangles and polylines) as VTK cells, where the walls are at time t
    (epdem.kernels.walls.frames.pose: moved by velocity × t, a mesh also turned)."""
    from pyevtk.vtk import VtkPolyLine, VtkTriangle

    from epdem.kernels.walls import wall_geometry
    from epdem.kernels.walls.drawing import WallMesh

    points, connectivity, offsets, types, wall_of = [], [], [], [], []
    n_points = 0
    for i in walls:
        w = scene.walls[i]
        turn, shift = pose(dict(w.geometry, velocity=w.velocity), t)
        for _sub, piece in wall_geometry(dict(w.geometry, type=w.type, name=w.name), f"wall {w.name!r}"):
            if isinstance(piece, WallMesh):
                cells, vertices, kind = list(piece.triangles), piece.vertices, VtkTriangle.tid
            else:
                vertices = np.concatenate(piece.strips)
                ends = np.cumsum([len(s) for s in piece.strips])
                cells, kind = [np.arange(a, b) for a, b in zip(np.r_[0, ends[:-1]], ends)], VtkPolyLine.tid
            points.append(np.asarray(vertices, float) @ turn.T + shift)
            for cell in cells:
                connectivity.append(np.asarray(cell) + n_points)
                types.append(kind)
                wall_of.append(i)
            n_points += len(vertices)
    if not points:
        return np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.uint8), np.zeros(0, np.int32)
    offsets = np.cumsum([len(c) for c in connectivity]).astype(np.int64)
    return (np.concatenate(points), np.concatenate(connectivity).astype(np.int64), offsets,
            np.asarray(types, np.uint8), np.asarray(wall_of, np.int32))
