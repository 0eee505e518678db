"""Write hopper.stl: the cone and the bin of scenes/hopper.yaml as one triangle mesh (binary STL, in
metres), for scenes/hopper-mesh.yaml.

The cone (outlet radius 9 mm at z = 0, radius 30 mm at z = 35 mm) and the bin (radius 30 mm, up to
z = 80 mm) are polygons of --segments sides whose corners lie on the analytic circles, as a CAD
export tessellates them; the rings split the cone and the bin along their height. The outlet, a
regular polygon inscribed in the 9 mm circle, has the area (n/2π) sin(2π/n) of the circle's: 128
sides give 0.04 % less (the script prints it).

    python scenes/geometry/make_hopper_stl.py [--segments 128] [--cone-rings 2] [--bin-rings 2] [--out F]
"""
import argparse
import math
from pathlib import Path

import numpy as np
import trimesh

OUTLET_RADIUS, TOP_RADIUS, CONE_HEIGHT, BIN_TOP = 0.009, 0.03, 0.035, 0.08


def rings(segments: int, cone_rings: int, bin_rings: int) -> list:
    """The (radius, z) of every ring of corners, from the outlet up."""
    cone = [(OUTLET_RADIUS + (TOP_RADIUS - OUTLET_RADIUS) * k / cone_rings, CONE_HEIGHT * k / cone_rings)
            for k in range(cone_rings + 1)]
    tube = [(TOP_RADIUS, CONE_HEIGHT + (BIN_TOP - CONE_HEIGHT) * k / bin_rings) for k in range(1, bin_rings + 1)]
    return cone + tube


def hopper_mesh(segments: int, cone_rings: int, bin_rings: int) -> trimesh.Trimesh:
    """Each band between two rings is ``segments`` planar quads, two triangles each."""
    phi = 2.0 * math.pi * np.arange(segments) / segments
    levels = rings(segments, cone_rings, bin_rings)
    vertices = np.concatenate([np.stack([r * np.cos(phi), r * np.sin(phi), np.full(segments, z)], axis=1)
                               for r, z in levels])
    faces = []
    for band in range(len(levels) - 1):
        lo, hi = band * segments, (band + 1) * segments
        for k in range(segments):
            k1 = (k + 1) % segments
            faces += [[lo + k, lo + k1, hi + k1], [lo + k, hi + k1, hi + k]]
    return trimesh.Trimesh(vertices=vertices, faces=np.asarray(faces), process=False)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--segments", type=int, default=128)
    ap.add_argument("--cone-rings", type=int, default=2)
    ap.add_argument("--bin-rings", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("hopper.stl"))
    a = ap.parse_args()
    mesh = hopper_mesh(a.segments, a.cone_rings, a.bin_rings)
    mesh.export(a.out)
    ratio = a.segments / (2.0 * math.pi) * math.sin(2.0 * math.pi / a.segments)
    print(f"{a.out}: {len(mesh.faces)} triangles; outlet area / circle's = {ratio:.6f} "
          f"({100 * (1 - ratio):.3f} % less)")


if __name__ == "__main__":
    main()
