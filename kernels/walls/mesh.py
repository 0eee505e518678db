"""A wall given as a triangle mesh: ``file`` (STL or OBJ, relative to the scene file), placed by
``scale`` then ``translate``, turning at ``angular_velocity`` about ``center`` (where it is at
t = 0). Both faces of every triangle act, and its edges and corners; the engine's mesh contacts
(epdem.kernels.engine.mesh_contacts) find a particle's contacts with it."""
from pathlib import Path

import numpy as np

from . import drawing
from .mesh_file import MeshFileError, read_triangles, unit_normals
from .registry import WallType, register


def parse(reader, w, p) -> dict:
    c = reader.c
    name = c.text(w, "file", p)
    path = Path(name)
    if not path.is_absolute():
        path = reader.base_dir / path
    scale = c.number(w, "scale", p, 1.0, gt=0.0, hint="a factor: the file's units to metres")
    translate = c.vec3(w, "translate", p, (0.0, 0.0, 0.0))
    center = c.vec3(w, "center", p, (0.0, 0.0, 0.0))
    spin = c.vec3(w, "angular_velocity", p, (0.0, 0.0, 0.0))
    try:
        tri = read_triangles(path)
    except MeshFileError as exc:
        c.fail(f"{p}.file", f"mesh {path}: {exc}",
               "paths are relative to the scene file's folder" if str(exc) == "file not found" else None)
    return {"file": name, "scale": scale, "translate": translate, "center": center, "angular_velocity": spin,
            "triangles": scale * tri + np.asarray(translate, float)}


def triangles(g) -> np.ndarray:
    """The wall's triangles in metres, (F, 3, 3)."""
    return np.asarray(g["triangles"], float)


def draw(w, what) -> list:
    """Every triangle flat-shaded (its own three vertices, each with the triangle's normal)."""
    if "triangles" not in w:
        raise ValueError(f"{what}: missing key 'triangles'")
    tri = np.asarray(w["triangles"], float)
    if tri.ndim != 3 or tri.shape[1:] != (3, 3) or not len(tri) or not np.all(np.isfinite(tri)):
        raise ValueError(f"{what}: 'triangles' must be a non-empty (F, 3, 3) array of finite numbers")
    normals = np.repeat(unit_normals(tri), 3, axis=0)
    return [("", drawing.WallMesh(tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3), normals))]


def bounds(g):
    corners = triangles(g).reshape(-1, 3)
    return corners.min(axis=0), corners.max(axis=0)


MESH = register(WallType(
    name="mesh", keys=("file", "scale", "translate", "center", "angular_velocity"), parse=parse, build_gap=None,
    drawing=draw, bounds=bounds,
    triangles=triangles,
    doc_keys="`file` (STL, ASCII or binary, or OBJ; relative to the scene file), `scale` (default 1), "
             "`translate` (m, default `[0, 0, 0]`), `angular_velocity` (rad/s, default `[0, 0, 0]`), `center` "
             "(m, default `[0, 0, 0]`)",
    doc_meaning="a triangle mesh, placed at `scale` × (its coordinates) + `translate`; it turns at "
                "`angular_velocity` about `center` (which moves with `velocity`); both faces, edges and corners "
                "act (contact rule below)",
))
