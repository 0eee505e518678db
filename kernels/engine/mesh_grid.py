"""The triangles of a mesh wall binned in a uniform grid of their own, in the mesh's frame (NumPy, on
the host, once per run): a particle looks up the one cell its centre is in and finds there every
triangle within ``reach`` of it, so the contact search costs what the triangles near the particle
cost, not what all of them do."""
import math
from dataclasses import dataclass

import numpy as np

MAX_CELLS = 1 << 22  # the cells of one mesh's grid (their start offsets are one i32 each)


@dataclass(frozen=True)
class MeshGrid:
    origin: np.ndarray  # (3,) the grid's lower corner
    cell: float         # cell side
    dims: tuple         # cells per axis
    start: np.ndarray   # (cells + 1,) cell k's triangles are items[start[k]:start[k + 1]]
    items: np.ndarray   # triangle indices (ascending within a cell)


def bin_triangles(tri: np.ndarray, reach: float, cell: float) -> MeshGrid:
    """Every triangle listed in each cell that may hold a point within ``reach`` of it: the cells that
    its bounding box, grown by ``reach``, overlaps, and whose centre lies within reach plus half the
    cell's diagonal of its plane (a slanted triangle's box holds many cells far from it). ``cell`` is
    the cell side wished for; a mesh far larger than its reach gets larger cells (MAX_CELLS)."""
    lo_t = tri.min(axis=1) - reach
    hi_t = tri.max(axis=1) + reach
    origin = lo_t.min(axis=0)
    span = hi_t.max(axis=0) - origin
    cell = max(cell, float(np.cbrt(np.prod(span) / MAX_CELLS)) * 1.01)
    dims = np.maximum(1, np.ceil(span / cell).astype(np.int64))
    while np.prod(dims) > MAX_CELLS:
        cell *= 1.1
        dims = np.maximum(1, np.ceil(span / cell).astype(np.int64))
    first = np.clip(np.floor((lo_t - origin) / cell).astype(np.int64), 0, dims - 1)
    last = np.clip(np.floor((hi_t - origin) / cell).astype(np.int64), 0, dims - 1)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    slab = reach + 0.5 * math.sqrt(3.0) * cell
    cells, owners = [], []
    for t in range(len(tri)):
        ix, iy, iz = (np.arange(first[t, a], last[t, a] + 1) for a in range(3))
        ijk = np.stack(np.meshgrid(ix, iy, iz, indexing="ij"), axis=-1).reshape(-1, 3)
        centres = origin + (ijk + 0.5) * cell
        ijk = ijk[np.abs((centres - tri[t, 0]) @ normals[t]) <= slab]
        ids = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
        cells.append(ids)
        owners.append(np.full(ids.size, t, np.int64))
    cells, owners = np.concatenate(cells), np.concatenate(owners)
    order = np.lexsort((owners, cells))
    counts = np.bincount(cells, minlength=int(np.prod(dims)))
    start = np.concatenate([[0], np.cumsum(counts)])
    return MeshGrid(origin=origin, cell=float(cell), dims=tuple(int(d) for d in dims),
                    start=start.astype(np.int32), items=owners[order].astype(np.int32))


def bounding_spheres(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centres, radii): a sphere around each triangle for a quick rejection, centred at the middle of
    its longest side, through its farthest corner (the smallest sphere, for a triangle without an
    obtuse angle... and for every other, close to it)."""
    sides = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], axis=1)
    longest = np.argmax(np.linalg.norm(sides, axis=2), axis=1)
    k = np.arange(len(tri))
    centre = 0.5 * (tri[k, longest] + tri[k, (longest + 1) % 3])
    radius = np.max(np.linalg.norm(tri - centre[:, None, :], axis=2), axis=1)
    return centre, radius
