"""The closest point of a triangle to a point, as a ti.func (the mesh walls' contact geometry)."""
import taichi as ti


@ti.func
def closest_point_on_triangle(p, a, b, c):
    """The point of triangle abc nearest to p: Ericson, Real-Time Collision Detection (2005), §5.1.5
    (ClosestPtPointTriangle), which tests p against the Voronoi regions of the vertices, then the
    edges, then takes the face's barycentric projection. Returns that point and whether it lies inside
    the face (not on an edge or at a corner)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = ab.dot(ap)
    d2 = ac.dot(ap)
    bp = p - b
    d3 = ab.dot(bp)
    d4 = ac.dot(bp)
    cp = p - c
    d5 = ab.dot(cp)
    d6 = ac.dot(cp)
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    q = a
    inside = False
    if d1 <= 0.0 and d2 <= 0.0:  # vertex region a
        q = a
    elif d3 >= 0.0 and d4 <= d3:  # vertex region b
        q = b
    elif vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:  # edge region ab
        q = a + (d1 / (d1 - d3)) * ab
    elif d6 >= 0.0 and d5 <= d6:  # vertex region c
        q = c
    elif vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:  # edge region ac
        q = a + (d2 / (d2 - d6)) * ac
    elif va <= 0.0 and d4 - d3 >= 0.0 and d5 - d6 >= 0.0:  # edge region bc
        q = b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b)
    else:  # face region: barycentric (u, v, w) = (va, vb, vc) / (va + vb + vc)
        denom = 1.0 / (va + vb + vc)
        q = a + ab * (vb * denom) + ac * (vc * denom)
        inside = True
    return q, inside
