"""Contacts of particles with mesh walls: exact sphere–triangle distances, one contact per
distinct contact of the surface, each with a history that lives in one of the wall's contact
columns of the wall table (docs/scenes.md, "Mesh walls").

Per step, for particle i and a mesh wall, the candidates are, for a mesh at rest, i's list of the
triangles within r + 2 b_i of it at the last rebuild (gather_triangles: i moves less than its budget
b_i until the next), else (a moving mesh, or a list that overflowed) the triangles listed in the cell of
the mesh's own grid (epdem.kernels.engine.mesh_grid) that holds i's centre p, in the mesh's frame (the
mesh moves with its velocity and turns with its angular velocity about its centre). Each candidate t
within r of p gives its closest point q_t (face, edge or vertex; closest_point_on_triangle) at
distance d_t. The contacts are then chosen by geometry alone, not by
which triangles share edges, so that unwelded vertices and T-junctions need nothing:

1. closest feature: t is no contact of its own if another candidate s holds q_t (q_t lies on s) and
   is nearer to p (d_s < d_t), or as near with a lower index. Then q_t is no local minimum of the
   distance over the surface (the distance is convex on s, so it falls from q_t towards q_s): a
   sphere over an edge or corner that several triangles share, or over a flat floor's seam, has one
   contact, while the faces of a concave groove each keep theirs;
2. one contact per distinct normal: the remaining candidates whose normals (p − q)/d lie within
   SAME_CONTACT_DEGREES of each other are one contact, the nearest of them (the facets of a curved
   surface tessellated in steps smaller than that angle touch a sphere once, not once per facet).

A contact keeps its history (the law's state record) in the column whose normal of the last step (in
the mesh's frame) is
nearest its own within SAME_CONTACT_DEGREES, so a sphere that rolls from one triangle onto the next
of the same surface carries its tangential state (the law rotates it into the new tangent plane,
epdem.kernels.contact_model); a contact with no such column starts fresh in a free one; a column
that found no contact ends its contact. The history is per particle and column, so the neighbour
list's rebuilds do not touch it.
"""
import math

import numpy as np
import taichi as ti

from .constants import ERR_MESH_CONTACTS
from .triangle_geometry import closest_point_on_triangle

MESH_CONTACTS = 4  # the contacts a particle may have with one mesh wall at once: its contact columns
# a particle's list of the triangles of a mesh at rest it may touch before the next rebuild; with more
# it searches its cell's triangles every step
MESH_CANDIDATES = 32
SAME_CONTACT_DEGREES = 5.0
# closest points this close (× the particle radius) are one point: rounding of the run's float
FEATURE_TOLERANCE = {ti.f32: 1e-5, ti.f64: 1e-9}


def make_mesh_contacts(ctx, touch_wall, leave_wall):
    """mesh_forces(i, slip): the contacts of particle i with every mesh wall, added to its force;
    gather_triangles(i): at a rebuild, the triangles of each mesh at rest that i may touch before the
    next one (None without such meshes)."""
    x, r, kind, time, wall_on, error, budget = ctx.x, ctx.r, ctx.kind, ctx.time, ctx.wall_on, ctx.error, ctx.budget
    mesh_cand, mesh_cand_count, n_listed = ctx.mesh_cand, ctx.mesh_cand_count, ctx.n_listed
    tri_a, tri_b, tri_c, tri_n, tri_centre, tri_radius = (ctx.tri_a, ctx.tri_b, ctx.tri_c, ctx.tri_n, ctx.tri_centre,
                                                          ctx.tri_radius)
    mesh_start, mesh_items = ctx.mesh_start, ctx.mesh_items
    wtouch, wnormal, claim, claim_d, claim_n = ctx.wtouch, ctx.wnormal, ctx.claim, ctx.claim_d, ctx.claim_n
    meshes, vec3 = ctx.meshes, ctx.vec3
    cos_same = math.cos(math.radians(SAME_CONTACT_DEGREES))
    tolerance = FEATURE_TOLERANCE[ctx.f]

    @ti.func
    def rotated(u, axis, cos_t, sin_t):
        """u turned by the angle t about the unit axis (Rodrigues' rotation formula)."""
        return u * cos_t + axis.cross(u) * sin_t + axis * (axis.dot(u) * (1.0 - cos_t))

    @ti.func
    def distance_to(p, t):
        """The closest point of triangle t to p, its distance, and whether it lies inside the face."""
        q, inside = closest_point_on_triangle(p, tri_a[t], tri_b[t], tri_c[t])
        return q, (p - q).norm(), inside

    @ti.func
    def candidate(listed, k):
        """The k-th triangle of a particle's list (listed), else of a cell's."""
        t = 0
        if ti.static(n_listed > 0):
            if listed:
                t = mesh_cand[k]
            else:
                t = mesh_items[k]
        else:
            t = mesh_items[k]
        return t

    @ti.func
    def dominated(p, t, q_t, d_t, listed, k0, k1, tol):
        """Rule 1 (module docstring): another candidate s (k0 ≤ k < k1) holds q_t and is nearer to
        p than t (or as near, with a lower index)."""
        out = False
        for k in range(k0, k1):
            s = candidate(listed, k)
            # the distance to s's plane bounds d_s from below: most candidates stop here
            if s != t and ti.abs((p - tri_a[s]).dot(tri_n[s])) <= d_t + tol:
                _q_s, d_s, _inside = distance_to(p, s)
                if d_s < d_t - tol or (d_s <= d_t + tol and s < t):
                    _q, gap, _on_face = distance_to(q_t, s)
                    if gap <= tol:
                        out = True
                        break
        return out

    @ti.func
    def claim_contact(i, col0, d, nrm):
        """Rule 2 and the history (module docstring): the contact (d, nrm) of i joins the contact
        claimed this step within the angle, else takes the column of the nearest last-step normal
        within the angle, else a free column."""
        placed = False
        for k in ti.static(range(MESH_CONTACTS)):
            col = col0 + k
            if not placed and claim[i, col] == 1 and claim_n[i, col].dot(nrm) >= cos_same:
                placed = True
                if d < claim_d[i, col]:
                    claim_d[i, col] = d
                    claim_n[i, col] = nrm
        if not placed:
            best = -1
            best_cos = cos_same
            for k in ti.static(range(MESH_CONTACTS)):
                col = col0 + k
                if claim[i, col] == 0 and wtouch[i, col] == 1:
                    c = wnormal[i, col].dot(nrm)
                    if c >= best_cos:
                        best = col
                        best_cos = c
            for k in ti.static(range(MESH_CONTACTS)):
                col = col0 + k
                if best < 0 and claim[i, col] == 0 and wtouch[i, col] == 0:
                    best = col
            if best >= 0:
                claim[i, best] = 1
                claim_d[i, best] = d
                claim_n[i, best] = nrm
            else:
                error[0] = ERR_MESH_CONTACTS
                error[1] = i

    def make_cell_range(g):
        """cell_range(p) -> (k0, k1): items[k0:k1] are the triangles of mesh g listed in the cell of
        its grid that holds p (none outside the grid)."""
        origin, inv_cell, (gx, gy, gz), start0 = vec3(*g.origin), 1.0 / g.cell, g.dims, g.start0

        @ti.func
        def cell_range(p):
            c = ti.floor((p - origin) * inv_cell)
            k0 = 0
            k1 = 0
            if c[0] >= 0 and c[0] < gx and c[1] >= 0 and c[1] < gy and c[2] >= 0 and c[2] < gz:
                ci = ti.cast(c, ti.i32)
                cell = start0 + (ci[0] * gy + ci[1]) * gz + ci[2]
                k0 = mesh_start[cell]
                k1 = mesh_start[cell + 1]
            return k0, k1
        return cell_range

    cell_ranges = [make_cell_range(g) for g in meshes]
    velocities = [vec3(*g.velocity) for g in meshes]
    centres = [vec3(*g.center) for g in meshes]
    spins = [np.linalg.norm(g.angular_velocity) for g in meshes]
    axes = [vec3(*(np.asarray(g.angular_velocity) / spin if spin > 0 else (0.0, 0.0, 1.0)))
            for g, spin in zip(meshes, spins)]
    omegas = [vec3(*g.angular_velocity) for g in meshes]
    mesh_walls, first_columns = [g.wall for g in meshes], [g.col0 for g in meshes]
    lists = [g.listed for g in meshes]

    @ti.func
    def near_triangle(p, t, reach):
        """Triangle t may lie within reach of p: its bounding sphere does and its plane does (nested
        ifs: Taichi evaluates both sides of an `and`, and most triangles fail the first test)."""
        near = False
        grown = reach + tri_radius[t]
        if (p - tri_centre[t]).norm_sqr() < grown * grown:
            near = ti.abs((p - tri_a[t]).dot(tri_n[t])) < reach
        return near

    @ti.func
    def gather_triangles(i):
        """The triangles of each mesh at rest within r + 2 b_i of i now (their exact distance) (i moves less than b_i before the
        next rebuild), from the cell that holds it; a count of −1 when they do not fit."""
        for m in ti.static(range(len(meshes))):
            if ti.static(lists[m] >= 0):
                count = 0
                if kind[i] == 1:
                    p = x[i]
                    reach = r[i] + 2.0 * budget[i]
                    base = (i * n_listed + lists[m]) * MESH_CANDIDATES
                    k0, k1 = cell_ranges[m](p)
                    for k in range(k0, k1):
                        t = mesh_items[k]
                        if near_triangle(p, t, reach):
                            _q, d, _inside = distance_to(p, t)
                            if d < reach:
                                if count < MESH_CANDIDATES:
                                    mesh_cand[base + count] = t
                                count += 1
                if count > MESH_CANDIDATES:
                    count = -1
                mesh_cand_count[i, lists[m]] = count

    @ti.func
    def mesh_forces(i, slip):
        """The mesh frame at time t: a point X of the mesh is at c + v t + R(t) (X − c) (R: the
        rotation by |ω| t about ω, about the centre c); the contacts are found in the mesh's frame
        and their normals turned back into the world's."""
        if kind[i] == 1:
            r_i = r[i]
            tol = tolerance * r_i
            for m in ti.static(range(len(meshes))):
                wi, col0 = ti.static(mesh_walls[m], first_columns[m])
                for k in ti.static(range(MESH_CONTACTS)):
                    claim[i, col0 + k] = 0
                c_t = centres[m] + velocities[m] * time[None]  # where the centre is now
                cos_t, sin_t = 1.0, 0.0
                if ti.static(spins[m] > 0.0):
                    cos_t, sin_t = ti.cos(spins[m] * time[None]), ti.sin(spins[m] * time[None])
                if wall_on[wi] == 1:
                    p = x[i] - velocities[m] * time[None]  # i's centre in the mesh's frame
                    if ti.static(spins[m] > 0.0):
                        p = centres[m] + rotated(x[i] - c_t, axes[m], cos_t, -sin_t)
                    # the candidates: i's list of a mesh at rest, else its cell's triangles
                    listed = False
                    k0, k1 = 0, 0
                    if ti.static(lists[m] >= 0):
                        count = mesh_cand_count[i, lists[m]]
                        if count >= 0:
                            listed = True
                            k0 = (i * n_listed + lists[m]) * MESH_CANDIDATES
                            k1 = k0 + count
                    if not listed:
                        k0, k1 = cell_ranges[m](p)
                    for k in range(k0, k1):
                        t = candidate(listed, k)
                        if near_triangle(p, t, r_i):
                            q, d, inside = distance_to(p, t)
                            if d < r_i and d > 0.0:
                                # a point inside a face lies on no other triangle (overlapping
                                # duplicates aside, which rule 2 merges): only an edge or corner
                                # point can be another triangle's (nested ifs: Taichi's `or`
                                # evaluates both sides)
                                own = inside
                                if not inside:
                                    own = not dominated(p, t, q, d, listed, k0, k1, tol)
                                if own:
                                    claim_contact(i, col0, d, (p - q) * (1.0 / d))
                for k in ti.static(range(MESH_CONTACTS)):
                    col = col0 + k
                    if claim[i, col] == 1 or wtouch[i, col] == 1:
                        nrm = wnormal[i, col]  # an ending contact: its normal of the last step
                        if claim[i, col] == 1:
                            nrm = claim_n[i, col]
                            wnormal[i, col] = nrm
                        vw = velocities[m]
                        if ti.static(spins[m] > 0.0):  # the world's normal, the wall's velocity at the contact
                            nrm = rotated(nrm, axes[m], cos_t, sin_t)
                            vw += omegas[m].cross(x[i] - claim_d[i, col] * nrm - c_t)
                        if claim[i, col] == 1:
                            touch_wall(i, wi, col, r_i - claim_d[i, col], nrm, vw, slip)
                        else:
                            # its overlap now is not known (no triangle is within reach along its
                            # normal): taken as 0, where its force vanished
                            leave_wall(i, wi, col, 0.0, nrm, vw, slip)

    return mesh_forces, (gather_triangles if any(g >= 0 for g in lists) else None)
