"""Wall types, one file per type, registered by name (epdem.kernels.walls.registry). Importing this
package needs no Taichi: a type's gap builder imports it when a scene compiles.

Each wall is compiled into the kernels with its geometry as constants (a scene
compiles only the wall types it has). ``gap(x)`` returns (dist, n): the distance
from the centre x to the nearest point of the wall surface (signed where the wall
has a side: negative means the centre is behind it) and the unit normal pointing
from that point towards the centre. The overlap is r − dist. Edges and rims (a
rectangle's edges, an orifice rim, a cone's outlet circle) are contacts with a
curve: the nearest point is on the curve and n points from it to the centre.
A mesh wall has no gap: it is a set of triangles whose contacts with a particle (one per distinct
contact, several per wall) the engine finds itself (epdem.kernels.engine.mesh_contacts).
"""
# each registers its type, in the order the scene lists them
from . import plane, rectangle, cylinder, cone, orifice, mesh
from .registry import WALL_TYPES, make_gap, names, wall_geometry, wall_triangles, wall_type

__all__ = ["plane", "rectangle", "cylinder", "cone", "orifice", "mesh",
           "WALL_TYPES", "make_gap", "names", "wall_geometry", "wall_triangles", "wall_type"]
