"""The registry of wall types: everything the program knows about one type of wall, by name.

Importable without Taichi: a :class:`WallType` holds the scene keys the type takes and their checks,
the builder of its ``@ti.func`` gap (which imports Taichi when a scene compiles), its drawing (the
recording's and the VTK output's meshes and lines), its bounding box for ``domain: auto`` and its
outlet for the hopper report. A new wall type is one file that calls :func:`register`
(docs/scenes.md, "Adding a wall type").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class WallType:
    """One type of wall.

    name: the scene's ``type`` · keys: the scene keys it takes besides the common ones (type, name,
    material, remove_at, velocity) · parse: ``(reader, w, p) -> geometry`` checks the scene mapping
    ``w`` at key path ``p`` and returns its geometry dict (epdem.scene's WallSpec.geometry); ``reader``
    is the scene parser (its checker ``c``, ``diagonal``, ``size2``, ``in_plane``, ``axisymmetric``) ·
    build_gap: ``(wall, vec3) -> ti.func gap(x) -> (dist, n)`` for a wall dict (its geometry and type; the
    engine's contract in epdem.kernels.walls) · drawing: ``(wall, what) -> [(sub-entity or '', WallMesh |
    WallLines)]`` (epdem.kernels.walls.drawing), raising ValueError that starts with ``what`` ·
    bounds: ``geometry -> (lo, hi)``, the box of a bounded wall at rest; None: an infinite wall, which
    has a ``point`` and a ``normal`` and bounds ``domain: auto`` along its normal's axis only ·
    one_sided: an infinite wall whose particles live on the side its normal points to (a plane): a
    particle behind it is a scene error, and the automatic box ends one margin behind it while it stays · outlet_radius: ``geometry -> radius`` of the outlet the hopper
    report's Beverloo estimate uses (None: no outlet, D = 0) · triangles: ``geometry -> (F, 3, 3)``
    array, for a wall made of triangles (a mesh): the engine's mesh contacts
    (epdem.kernels.engine.mesh_contacts) find its contacts, and its build_gap is None ·
    doc_keys, doc_meaning: its row of the geometry table in docs/scenes.md.
    """

    name: str
    keys: tuple[str, ...]
    parse: Callable
    build_gap: Callable | None
    drawing: Callable
    doc_keys: str
    doc_meaning: str
    bounds: Callable | None = None
    one_sided: bool = False
    outlet_radius: Callable | None = None
    triangles: Callable | None = None


WALL_TYPES: dict[str, WallType] = {}


def register(new: WallType) -> WallType:
    """Add a wall type to the registry (a wall file calls this once at import)."""
    if new.name in WALL_TYPES:
        raise ValueError(f"a wall type named {new.name!r} is already registered")
    WALL_TYPES[new.name] = new
    return new


def unregister(name: str) -> None:
    """Remove a wall type (tests that register a toy one)."""
    del WALL_TYPES[name]


def names() -> tuple[str, ...]:
    """The registered wall types, in the order registered."""
    return tuple(WALL_TYPES)


def wall_type(name) -> WallType:
    try:
        return WALL_TYPES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown wall type {name!r}; expected one of {', '.join(WALL_TYPES)}") from None


def make_gap(wall: dict, vec3):
    """A ti.func gap(x) -> (dist, n) for one wall dict (see epdem.scene WallSpec.geometry); None for a
    wall made of triangles (WallType.triangles)."""
    build = wall_type(wall["type"]).build_gap
    return None if build is None else build(wall, vec3)


def wall_triangles(wall: dict):
    """The (F, 3, 3) triangles of a wall dict made of them, else None."""
    triangles = wall_type(wall["type"]).triangles
    return None if triangles is None else triangles(wall)


def wall_geometry(w, what: str) -> list:
    """[(sub-entity or '', piece)]: how one wall dict is drawn (the recording's meshes and lines;
    the VTK output writes the same); raises ValueError."""
    kind = w.get("type")
    what = f"{what} (type {kind!r})"
    try:
        drawing = wall_type(kind).drawing
    except ValueError as exc:
        raise ValueError(f"{what}: {exc}") from None
    return drawing(w, what)


def walls_table() -> str:
    """The markdown table of the wall types' geometry keys (docs/scenes.md, `walls`)."""
    rows = ["| type | keys | meaning |", "|---|---|---|"]
    rows += [f"| `{t.name}` | {t.doc_keys} | {t.doc_meaning} |" for t in WALL_TYPES.values()]
    return "\n".join(rows)
