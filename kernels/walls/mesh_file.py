"""Reading a triangle mesh (STL, ASCII or binary, and OBJ) for a mesh wall, and the checks that make
it usable as a contact surface (NumPy and trimesh only; no Taichi).

trimesh reads both STL encodings and OBJ; it is asked not to merge or repair anything
(``process=False``), so that the triangles in contact are the file's own, unwelded vertices and
T-junctions included (the contact rule does not need the mesh's topology: docs/scenes.md, mesh walls).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

SUFFIXES = (".stl", ".obj")
# a triangle whose area is below this fraction of the squared extent of the mesh has no normal
DEGENERATE_AREA = 1e-12


class MeshFileError(ValueError):
    """A mesh file that cannot be a wall: the message says what is wrong with it."""


def read_triangles(path: Path) -> np.ndarray:
    """The triangles of the mesh file at ``path`` as an (F, 3, 3) float64 array (corner, xyz);
    raises MeshFileError: missing, unreadable, empty, non-finite vertices, degenerate triangles."""
    if not path.is_file():
        raise MeshFileError("file not found")
    if path.suffix.lower() not in SUFFIXES:
        raise MeshFileError(f"not an STL or OBJ file (suffix {path.suffix or 'none'!r}; expected .stl or .obj)")
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        faces = np.asarray(mesh.faces, dtype=np.int64)
    except Exception as exc:  # trimesh raises many kinds for a malformed file
        raise MeshFileError(f"cannot be read as a mesh ({type(exc).__name__}: {exc})") from None
    if faces.size == 0:
        raise MeshFileError("holds no triangles (empty, or not a mesh file)")
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshFileError("its faces do not index its vertices as triangles")
    bad = np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))
    if bad.size:
        raise MeshFileError(f"vertex {int(bad[0]) + 1} is not finite" + _more(bad.size))
    tri = vertices[faces]
    check_nondegenerate(tri)
    return tri


def _more(count: int) -> str:
    return f" (and {count - 1} more)" if count > 1 else ""


def triangle_areas(tri: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def check_nondegenerate(tri: np.ndarray) -> None:
    """Every triangle needs an area (its normal is the contact normal of its face)."""
    extent = float(np.max(np.ptp(tri.reshape(-1, 3), axis=0)))
    flat = np.flatnonzero(triangle_areas(tri) <= DEGENERATE_AREA * extent * extent)
    if flat.size:
        raise MeshFileError(f"triangle {int(flat[0]) + 1} has zero area" + _more(flat.size))


def unit_normals(tri: np.ndarray) -> np.ndarray:
    """The triangles' unit normals (right-handed in their corner order)."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.linalg.norm(n, axis=1)[:, None]
