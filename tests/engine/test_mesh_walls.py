"""Mesh walls (epdem.kernels.walls.mesh, epdem.kernels.engine.mesh_contacts): a sphere rolling across a
floor of many triangles feels one steady contact, a sphere on a convex corner or edge has one
contact, one in a concave groove or corner one per face, the paper's pair on a mesh face is the
pair on an analytic plane, a moving mesh's work closes the energy ledger, and bad mesh files are
refused in one line.

The meshes are written here as triangle soups (binary and ASCII STL, OBJ): every triangle has its own
corners, so no test can lean on shared vertices. The engine is loaded directly (eng.load) to place a
sphere at a chosen overlap; its forces after load() are those of the contacts found there.
"""
import math

import numpy as np
import pytest
import trimesh

from cli_support import assert_one_line_error, epdem
from epdem.reports import energy_summary
from epdem.runner import Simulation
from epdem.scene import parse_scene

QUIET = dict(log=lambda *a: None)
E, NU, RHO, R = 1.0e7, 0.3, 2500.0, 1.5e-3
E_STAR = E / (1.0 - NU**2)  # a sphere on a rigid wall
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
YIELD_STRESS = 2.0e5  # elastoplastic only: E/σ_Y = 50, the shipped bead scenes' ratio (P_Y ≈ 13 mN on a wall)


def hertz(delta):
    """Hertz's normal force of the sphere on a rigid flat at overlap delta (R* = R)."""
    return 4.0 / 3.0 * E_STAR * math.sqrt(R) * delta**1.5


def write_mesh(path, triangles, binary=True):
    """A triangle soup (F, 3, 3) as an STL (binary or ASCII) or OBJ file, each triangle its own corners."""
    tri = np.asarray(triangles, float)
    mesh = trimesh.Trimesh(vertices=tri.reshape(-1, 3), faces=np.arange(3 * len(tri)).reshape(-1, 3), process=False)
    if path.suffix == ".stl" and not binary:
        path.write_text(trimesh.exchange.stl.export_stl_ascii(mesh))
    else:
        mesh.export(path)
    return path.name


def grid_floor(lo, hi, n, z=0.0):
    """The square [lo, hi]² at height z as n × n squares, two triangles each (alternating diagonals)."""
    xs = np.linspace(lo, hi, n + 1)
    tri = []
    for i in range(n):
        for j in range(n):
            a, b = (xs[i], xs[j], z), (xs[i + 1], xs[j], z)
            c, d = (xs[i + 1], xs[j + 1], z), (xs[i], xs[j + 1], z)
            tri += [[a, b, c], [a, c, d]] if (i + j) % 2 == 0 else [[a, b, d], [b, c, d]]
    return tri


def quad(a, b, c, d, splits=2):
    """The planar quad abcd as 2 · splits² triangles (a fan of strips, so the faces have inner seams)."""
    a, b, c, d = (np.asarray(p, float) for p in (a, b, c, d))
    tri = []
    for i in range(splits):
        for j in range(splits):
            def at(u, v):
                return (1 - u) * ((1 - v) * a + v * d) + u * ((1 - v) * b + v * c)
            u0, u1, v0, v1 = i / splits, (i + 1) / splits, j / splits, (j + 1) / splits
            tri += [[at(u0, v0), at(u1, v0), at(u1, v1)], [at(u0, v0), at(u1, v1), at(u0, v1)]]
    return tri


def mesh_engine(tmp_path, file_name, gravity=(0.0, 0.0, 0.0), model="hertz-mindlin", dt="auto", **wall):
    """A Simulation's engine with one sphere and the wall ``file_name`` (a mesh file in tmp_path), or
    the wall spec ``wall`` where file_name is None."""
    d = dict(contact_model=model, duration=1.0, gravity=list(gravity), dt=dt,
             domain={"min": [-0.03, -0.03, -0.03], "max": [0.03, 0.03, 0.03]},
             materials={"m": dict(youngs_modulus=E, poisson_ratio=NU, density=RHO, friction=0.5, restitution=0.9,
                                  yield_stress=YIELD_STRESS)},
             particles=[dict(position=[0.0, 0.0, 0.02], radius=R, material="m")],
             walls=[dict(type="mesh", name="mesh", file=file_name, **wall) if file_name else dict(name="mesh", **wall)],
             record={"enabled": False})
    sim = Simulation(parse_scene(d, source="mesh-test", base_dir=tmp_path), **QUIET)
    return sim, sim.engine


def place(eng, x, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)):
    """Load the sphere at x (its forces there come with load())."""
    eng.load(np.array([x], float), np.array([v], float), np.array([w], float), np.array([R]), [RHO],
             np.zeros(1, np.int32), np.zeros(1, bool))


def contact_force(eng):
    return eng.f.to_numpy()[0]


# ------------------------------------------------------------------ rolling on a floor of many triangles
def test_a_sphere_rolls_across_a_floor_of_triangles_with_a_steady_contact(tmp_path):
    """Pure rolling at 1 m/s, started at the static Hertz overlap under gravity (no rolling
    resistance): across 4 × 4 mm squares (unwelded ASCII STL), over their seams, their diagonals and
    their corners, the sphere has one contact at every step, with a normal force within 1 % of mg,
    and keeps its speed within 1 %. Heading (1, 1) rolls along the diagonal edges and through the
    squares' corners; (1, 0.37) crosses seams at every angle."""
    name = write_mesh(tmp_path / "floor.stl", grid_floor(-0.012, 0.012, 6), binary=False)
    sim, eng = mesh_engine(tmp_path, name, gravity=(0.0, 0.0, -9.81))
    mg = MASS * 9.81
    delta0 = (0.75 * mg / (E_STAR * math.sqrt(R))) ** (2.0 / 3.0)
    speed = 1.0
    for heading in ((1.0, 1.0), (1.0, 0.37)):
        u = np.array([heading[0], heading[1], 0.0]) / math.hypot(*heading)
        v0 = speed * u
        w0 = np.cross([0.0, 0.0, 1.0], v0) / (R - 0.5 * delta0)  # the contact point (at R − δ/2) at rest
        start = -0.008 * u + [0.0, 0.0, R - delta0]
        place(eng, start, v0, w0)
        normal, tangential, speeds, counts = [], [], [], []
        for _ in range(int(0.016 / speed / sim.plan.dt)):
            eng.step(1)
            f = contact_force(eng)
            normal.append(f[2])
            tangential.append(math.hypot(f[0], f[1]))
            speeds.append(np.linalg.norm(eng.v.to_numpy()[0]))
            counts.append(int(np.sum(eng.wtouch.to_numpy()[0] == 1)))  # the wall is on throughout
        travelled = eng.x.to_numpy()[0] - start
        assert travelled @ u > 0.015, heading  # it crossed the floor's middle: seams, diagonals, corners
        assert set(counts) == {1}, f"{heading}: contacts per step: {sorted(set(counts))}"
        normal = np.asarray(normal)
        assert np.max(np.abs(normal / mg - 1.0)) < 0.01, (heading, normal.min() / mg, normal.max() / mg)
        assert np.max(tangential) < 0.01 * mg, heading
        assert np.max(np.abs(np.asarray(speeds) / speed - 1.0)) < 0.01, heading


# ------------------------------------------------------------------ the history goes with the contact
def test_a_sticking_contact_keeps_its_tangential_history_across_a_crease(tmp_path):
    """A sphere resting under gravity on a floor of two faces meeting at a shallow concave crease
    (their normals 2° apart, at x = 0), its centre just before the crease, moving at 2 mm/s along x:
    its contact is the first face's until the centre passes x = 0, then the second's (one contact:
    rule 2). It sticks, so the Mindlin spring's stretch grows every step, also across the step at
    which the contact passes to the second face, its history rotated onto that face's plane (a
    history lost there would start again from one step's increment)."""
    tilt, W = math.radians(1.0), 0.004
    rise = W * math.tan(tilt)
    floor = (quad([-W, -W, rise], [0, -W, 0], [0, W, 0], [-W, W, rise], splits=1)
             + quad([0, -W, 0], [W, -W, rise], [W, W, rise], [0, W, 0], splits=1))
    sim, eng = mesh_engine(tmp_path, write_mesh(tmp_path / "crease.stl", floor), gravity=(0.0, 0.0, -9.81))
    steps, speed = 10, 0.002
    delta0 = (0.75 * MASS * 9.81 * math.cos(tilt) / (E_STAR * math.sqrt(R))) ** (2.0 / 3.0)
    x0 = -0.5 * speed * steps * sim.plan.dt
    z0 = (R - delta0 - x0 * math.sin(tilt)) / math.cos(tilt)  # R − δ0 from the first face's plane
    place(eng, (x0, 0.0, z0), v=(speed, 0.0, 0.0))
    stretch, columns, normals = [], [], []
    for _ in range(steps):
        eng.step(1)
        touching = np.flatnonzero(eng.wtouch.to_numpy()[0] == 1)
        assert touching.size == 1
        columns.append(int(touching[0]))
        normals.append(eng.wnormal.to_numpy()[0, touching[0]])
        stretch.append(np.linalg.norm(eng.wstate.to_numpy()["xi"][0, touching[0]]))
    assert eng.x.to_numpy()[0, 0] > 0.0  # the centre passed over the crease
    assert normals[0][0] > 0.0 > normals[-1][0]  # from the first face's normal to the second's
    assert len(set(columns)) == 1
    assert np.all(np.diff(stretch) > 0.0) and stretch[-1] > 5.0 * stretch[0], stretch


@pytest.mark.parametrize("model", ["hertz-mindlin", "elastoplastic"])
def test_a_turning_mesh_carries_a_resting_sphere_along_and_the_ledger_books_its_work(tmp_path, model):
    """A turntable (a floor of triangles turning at 20 rad/s about z through its centre): a sphere
    at rest on it 5 mm off the axis is dragged by friction along the table's motion, ω × r, and
    the energy ledger closes with the work the moving mesh did on it: the sphere's kinetic energy
    and what its contact stored and dissipated (sliding until it rolls with the table) add up to
    that work, within 1e-4 of it (the ledger integrates the contact work by the trapezoid rule)."""
    sim, eng = mesh_engine(tmp_path, write_mesh(tmp_path / "table.stl", grid_floor(-0.012, 0.012, 6)), model=model,
                           gravity=(0.0, 0.0, -9.81), angular_velocity=[0.0, 0.0, 20.0], center=[0.0, 0.0, 0.0])
    delta0 = (0.75 * MASS * 9.81 / (E_STAR * math.sqrt(R))) ** (2.0 / 3.0)
    place(eng, (0.005, 0.0, R - delta0))
    eng.step(1)  # the ledger books work from the first step on, not the energy stored at the start
    start = eng.observe()
    eng.step(int(0.002 / sim.plan.dt))
    v = eng.v.to_numpy()[0]
    assert eng.wall_contact_counts()[0] == 1
    assert v[1] > 0.0 and abs(v[0]) < 0.1 * v[1] and abs(v[2]) < 0.01 * v[1], v  # along ω × r = +y
    obs = eng.observe()
    assert obs["wall_work"] > 0.0
    kinetic = obs["kinetic_translational"] + obs["kinetic_rotational"]
    assert obs["dissipated_tangential"] > 0.01 * kinetic, obs  # it slid before it rolled with the table
    assert abs(energy_summary(start, obs)["balance_error"]) < 1e-4, energy_summary(start, obs)


@pytest.mark.parametrize("model", ["elastic", "elastoplastic"])
def test_the_paper_pair_on_a_mesh_face_is_the_pair_on_a_plane(tmp_path, model):
    """An oblique, spinning impact (2 m/s down, 1 m/s along x, 300 rad/s about y) on a floor of
    triangles and on the analytic plane at the same height: the paper's normal and tangential laws
    (the slip profile's history in every step of the contact) give the same rebound to round-off,
    as a face contact of a mesh is a plane contact (distance and normal from the face's plane)."""
    floor = write_mesh(tmp_path / "floor.stl", grid_floor(-0.012, 0.012, 6))
    runs = []
    for wall in (dict(file_name=floor), dict(file_name=None, type="plane", point=[0, 0, 0], normal=[0, 0, 1])):
        sim, eng = mesh_engine(tmp_path, model=model, dt=1.0e-6, **wall)  # ~250 steps in contact
        place(eng, (0.001, 0.0015, R + 1e-5), v=(1.0, 0.0, -2.0), w=(0.0, 300.0, 0.0))
        touching = 0
        for _ in range(600):
            eng.step(1)
            touching += int(eng.wall_contact_counts()[0])
        assert eng.v.to_numpy()[0, 2] > 0.0 and eng.wall_contact_counts()[0] == 0  # it left the floor
        runs.append((touching, eng.x.to_numpy()[0], eng.v.to_numpy()[0], eng.w.to_numpy()[0]))
    (n_mesh, *mesh), (n_plane, *plane) = runs
    assert n_mesh == n_plane > 0
    for a, b in zip(mesh, plane):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.abs(b).max())
    assert abs(plane[1][0] - 1.0) > 0.01 and abs(plane[2][1] - 300.0) > 1.0  # friction acted


# ------------------------------------------------------------------ a convex part: one contact at a corner or an edge
def test_a_sphere_on_a_convex_corner_or_edge_has_one_contact(tmp_path):
    """A 7.8 mm cube (binary STL, each face split into 8 triangles that meet at its corners and
    edges): a sphere pressed onto a corner or an edge, or deep onto a face next to an edge (where the
    next face's edge is within reach, 9° off the face's normal), has exactly one contact, with
    Hertz's force at its overlap along the corner's, the edge's or the face's normal."""
    h = 2.0**-8  # the half side, exact in the STL's float32 (as are the corners of the split faces)
    c = [np.array(p, float) * h for p in
         [(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1), (-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)]]
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    name = write_mesh(tmp_path / "cube.stl", [t for f in faces for t in quad(*(c[k] for k in f))])
    _sim, eng = mesh_engine(tmp_path, name)
    corner, edge = np.array([h, h, h]), np.array([h, h, 0.0])
    deep = 0.05 * R
    lateral = 0.5 * math.sqrt(2.0 * R * deep)  # the foot on the top face, this far from its edge
    cases = {
        "corner": (corner, np.ones(3) / math.sqrt(3.0), 1e-3 * R),
        "edge": (edge, np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0), 1e-3 * R),
        "face next to an edge": (np.array([h - lateral, 0.001, h]), np.array([0.0, 0.0, 1.0]), deep),
    }
    for what, (point, nrm, delta) in cases.items():
        place(eng, point + (R - delta) * nrm)
        assert eng.wall_contact_counts()[0] == 1, what
        np.testing.assert_allclose(contact_force(eng), hertz(delta) * nrm, rtol=1e-6, atol=1e-9 * hertz(delta),
                                   err_msg=what)


# ------------------------------------------------------------------ concave: one contact per face
def test_a_sphere_in_a_concave_groove_or_corner_has_one_contact_per_face(tmp_path):
    """One OBJ file holds a 90° V-groove (along x, at y = −0.015), the inner corner of three
    orthogonal faces (at y = +0.01) and a shallow concave crease whose facets' normals differ by 3° (at
    x = +0.015): a sphere in
    the groove touching both faces has two contacts, in the corner three, each with Hertz's force
    along its face's normal; on the crease, whose facets differ by less than the angle within which
    contacts are one, it has one."""
    W = 0.006
    g0, k0, s0 = np.array([-0.012, -0.015, 0.0]), np.array([-0.01, 0.01, -0.01]), np.array([0.015, 0.0, 0.0])
    groove = (quad(g0 + [0, 0, 0], g0 + [0.02, 0, 0], g0 + [0.02, W, W], g0 + [0, W, W])
              + quad(g0 + [0, -W, W], g0 + [0.02, -W, W], g0 + [0.02, 0, 0], g0 + [0, 0, 0]))
    ex, ey, ez = np.eye(3) * W
    corner = quad(k0, k0 + ex, k0 + ex + ey, k0 + ey) + quad(k0, k0 + ey, k0 + ey + ez, k0 + ez) \
        + quad(k0, k0 + ez, k0 + ez + ex, k0 + ex)
    tilt = math.radians(1.5)  # each facet's: their normals differ by 3°
    rise = W * math.tan(tilt)
    crease = (quad(s0 + [-W, -W, rise], s0 + [0, -W, 0], s0 + [0, W, 0], s0 + [-W, W, rise])
              + quad(s0 + [0, -W, 0], s0 + [W, -W, rise], s0 + [W, W, rise], s0 + [0, W, 0]))
    path = tmp_path / "concave.obj"
    name = write_mesh(path, groove + corner + crease)
    _sim, eng = mesh_engine(tmp_path, name)
    delta = 1e-3 * R
    n_a, n_b = np.array([0.0, -1.0, 1.0]) / math.sqrt(2.0), np.array([0.0, 1.0, 1.0]) / math.sqrt(2.0)
    place(eng, g0 + [0.01, 0.0, math.sqrt(2.0) * (R - delta)])
    assert eng.wall_contact_counts()[0] == 2
    np.testing.assert_allclose(contact_force(eng), hertz(delta) * (n_a + n_b), rtol=1e-6, atol=1e-9 * hertz(delta))
    place(eng, k0 + (R - delta) * np.ones(3))
    assert eng.wall_contact_counts()[0] == 3
    np.testing.assert_allclose(contact_force(eng), hertz(delta) * np.ones(3), rtol=1e-6, atol=1e-9 * hertz(delta))
    # over the crease: each facet alone would give nearly the full force (two would double it)
    place(eng, s0 + [0.0, 0.0, (R - delta) / math.cos(tilt)])
    assert eng.wall_contact_counts()[0] == 1
    f = contact_force(eng)
    assert 0.95 * hertz(delta) < np.linalg.norm(f) < 1.05 * hertz(delta)


# ------------------------------------------------------------------ bad mesh files: one line each
BAD_MESHES = {
    "missing": (None, "file not found"),
    "unreadable.stl": (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n", "holds no triangles"),
    "empty.stl": (b"solid empty\nendsolid empty\n", "holds no triangles"),
    "not-finite.obj": (b"v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n", "vertex 2 is not finite"),
    "degenerate.obj": (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 4\n", "triangle 2 has zero area"),
    "mesh.ply": (b"ply\n", "not an STL or OBJ file"),
}


@pytest.mark.parametrize("file_name", list(BAD_MESHES))
def test_a_bad_mesh_file_is_refused_in_one_line(tmp_path, file_name):
    content, problem = BAD_MESHES[file_name]
    mesh = file_name if content is not None else "missing.stl"
    if content is not None:
        (tmp_path / mesh).write_bytes(content)
    (tmp_path / "scene.yaml").write_text(
        "contact_model: hertz-mindlin\nduration: 0.01\n"
        "domain: {min: [-0.1, -0.1, -0.1], max: [0.1, 0.1, 0.1]}\n"
        "materials: {m: {youngs_modulus: 1.0e7, poisson_ratio: 0.3, density: 2500, restitution: 0.5}}\n"
        "particles: [{position: [0, 0, 0.05], radius: 0.002, material: m}]\n"
        f"walls: [{{type: mesh, file: {mesh}}}]\n")
    res = epdem("validate", "scene.yaml", cwd=tmp_path)
    assert_one_line_error(res, "walls.0.file", mesh, problem)
