"""The wall-type registry (epdem.kernels.walls): every registered type has its parts, the scene schema,
the recording, the VTK output and ``domain: auto`` take every type from it, and a new type is one file
(here: a toy sphere registered by this module) that the scene accepts and the engine compiles."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from epdem.errors import UserError
from epdem.kernels.walls import drawing, registry
from epdem.scene import parse_scene
from wall_support import gap_of

ROOT = Path(__file__).resolve().parents[2]

# one wall of each type, inside the box of _scene (a new type adds its sample here)
SAMPLES = {
    "plane": dict(type="plane", point=[0, 0, 0], normal=[0, 0, 1]),
    "rectangle": dict(type="rectangle", center=[0.05, 0, 0.02], normal=[-1, 0, 0], u=[0, 1, 1], size=[0.04, 0.02]),
    "cylinder": dict(type="cylinder", point=[0, 0, 0], axis=[0, 0, 1], radius=0.06, length=0.05),
    "cone": dict(type="cone", point=[0, 0, 0.05], axis=[0, 0, 1], radius_bottom=0.01, radius_top=0.06, height=0.02),
    "orifice": dict(type="orifice", point=[0, 0, 0.07], normal=[0, 0, 1], shape="rectangle", size=[0.02, 0.01],
                    u=[1, 0, 0]),
    "mesh": dict(type="mesh", file=str(ROOT / "scenes" / "geometry" / "hopper.stl"), scale=0.5, translate=[0, 0, 0.01]),
    "toy_sphere": dict(type="toy_sphere", center=[0.0, 0.0, 0.03], radius=0.01),
}


def _scene(walls, domain=None):
    glass = {"youngs_modulus": 1e7, "poisson_ratio": 0.3, "density": 2500, "restitution": 0.5}
    return {"contact_model": "hertz-mindlin", "duration": 0.01,
            "domain": domain or {"min": [-0.1, -0.1, -0.01], "max": [0.1, 0.1, 0.1]},
            "materials": {"glass": glass},
            "particles": [{"position": [0.0, 0.0, 0.0425], "radius": 0.002, "material": "glass"}],
            "walls": walls}


# ------------------------------------------------------------------ a toy wall type, registered by the test
def toy_parse(reader, w, p):
    c = reader.c
    return {"center": c.vec3(w, "center", p), "radius": c.number(w, "radius", p, gt=0.0, hint="m")}


def toy_gap(g, vec3):
    """Particles outside a sphere: dist = |x − c| − R, n radial."""
    import taichi as ti

    c, radius = vec3(*g["center"]), float(g["radius"])

    @ti.func
    def gap(x):
        d = x - c
        rho = d.norm()
        return rho - radius, d * (1.0 / rho)
    return gap


def toy_drawing(w, what):
    c = drawing.point(w, "center", what)
    r = drawing.number(w, "radius", what)
    e = np.eye(3)
    return [("", drawing.WallLines([drawing.circle(c, e[i], e[(i + 1) % 3], r) for i in range(3)]))]


def toy_bounds(g):
    c = np.asarray(g["center"], float)
    return c - g["radius"], c + g["radius"]


@pytest.fixture
def toy_sphere():
    """Register the toy sphere wall type; remove it afterwards."""
    registry.register(registry.WallType(
        name="toy_sphere", keys=("center", "radius"), parse=toy_parse, build_gap=toy_gap, drawing=toy_drawing,
        bounds=toy_bounds, doc_keys="`center`, `radius` > 0", doc_meaning="particles outside"))
    yield "toy_sphere"
    registry.unregister("toy_sphere")


# ------------------------------------------------------------------ every type has its parts
def test_every_registered_type_has_its_parts():
    assert registry.names() == ("plane", "rectangle", "cylinder", "cone", "orifice", "mesh")
    assert set(registry.names()) <= set(SAMPLES), "add a sample wall of the new type to SAMPLES"
    for kind in registry.WALL_TYPES.values():
        assert kind.keys and all(isinstance(k, str) for k in kind.keys), kind.name
        for part in (kind.parse, kind.drawing):
            assert callable(part), kind.name
        # a gap, or triangles whose contacts the engine finds (a mesh)
        assert callable(kind.build_gap) != callable(kind.triangles), kind.name
        assert kind.bounds is None or callable(kind.bounds), kind.name
        if kind.bounds is None:  # an infinite wall: domain: auto reads its point and normal
            assert {"point", "normal"} <= set(kind.keys), kind.name
        assert kind.doc_keys and kind.doc_meaning, kind.name


def test_the_registry_and_the_wall_users_load_without_taichi():
    code = ("import sys, epdem.kernels.walls, epdem.scene, epdem.auto_domain, epdem.reports, epdem.outputs.vtk; "
            "assert 'taichi' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)


def test_docs_list_the_registered_types():
    docs = (ROOT / "docs" / "scenes.md").read_text()
    assert registry.walls_table() in docs, "docs/scenes.md: paste the output of python -m epdem.kernels.walls"
    assert "| `type` | " + " \\| ".join(f"`{n}`" for n in registry.names()) + " |" in docs


def test_an_unknown_type_is_refused_with_the_registered_names(toy_sphere):
    with pytest.raises(UserError, match="unknown value 'sphere'") as exc:
        parse_scene(_scene([dict(type="sphere")]))
    assert "use one of: " + ", ".join(registry.names()) in str(exc.value) and toy_sphere in str(exc.value)
    with pytest.raises(ValueError, match="unknown wall type 'sphere'; expected one of plane, .*, toy_sphere"):
        registry.wall_geometry(dict(type="sphere"), "wall 'x'")


# ------------------------------------------------------------------ the scene, the drawing and the box take every type
@pytest.fixture
def every_type(toy_sphere):
    """A scene with one wall of each registered type (the toy's included)."""
    return parse_scene(_scene([dict(SAMPLES[n], name=n) for n in registry.names()]))


def test_the_scene_recording_and_vtk_handle_every_type(every_type, tmp_path):
    from epdem.outputs.vtk import _wall_cells
    from epdem.recording import Recorder

    scene = every_type
    assert [w.type for w in scene.walls] == list(registry.names())
    with Recorder(tmp_path / "walls.rrd") as rec:
        rec.log_walls([dict(w.geometry, type=w.type, name=w.name) for w in scene.walls])
    points, connectivity, offsets, types, wall_of = _wall_cells(scene, list(range(len(scene.walls))), 0.0)
    assert sorted(set(wall_of)) == list(range(len(scene.walls)))
    assert len(offsets) == len(types) == len(wall_of) and connectivity.max() < len(points)


def test_domain_auto_bounds_the_bounded_types(toy_sphere):
    scene = parse_scene(_scene([dict(SAMPLES[toy_sphere], name="ball")], domain="auto"))
    margin = 4.0 * 0.002
    np.testing.assert_allclose(scene.domain_min, [-0.01 - margin, -0.01 - margin, 0.02 - margin])
    np.testing.assert_allclose(scene.domain_max, [0.01 + margin, 0.01 + margin, 0.0425 + 0.002 + margin])


# ------------------------------------------------------------------ the toy compiles
def test_the_toy_gap_compiles_and_gives_the_distance(toy_sphere):
    from epdem.kernels import runtime

    runtime.init()
    gap = gap_of(dict(SAMPLES[toy_sphere]))
    dist, normal = gap(np.array([[0.0, 0.0, 0.045], [0.02, 0.0, 0.03], [0.003, 0.004, 0.03]]))
    np.testing.assert_allclose(dist, [0.005, 0.01, -0.005], rtol=0, atol=1e-15)
    np.testing.assert_allclose(normal, [[0, 0, 1], [1, 0, 0], [0.6, 0.8, 0]], rtol=0, atol=1e-12)


def test_a_particle_bounces_off_the_toy_wall_in_a_dem_run(toy_sphere, tmp_path):
    """A bead 0.1 mm above the toy sphere, moving down at 0.2 m/s, lands on it and bounces back up
    (300 steps of the automatic dt: the contact is over by 1.5 ms)."""
    import yaml

    from epdem import cli

    top = 0.03 + 0.01 + 0.002  # the sphere's top plus the bead's radius: where the bead touches
    d = _scene([dict(SAMPLES[toy_sphere], name="ball")])
    d["particles"][0].update(position=[0.0, 0.0, top + 1e-4], velocity=[0.0, 0.0, -0.2])
    scene = tmp_path / "toy.yaml"
    scene.write_text(yaml.safe_dump(d))
    assert cli.main(["run", str(scene), "--steps", "300", "--no-record", "--no-ledger",
                     "--state", str(tmp_path / "state.npz")]) == 0
    state = np.load(tmp_path / "state.npz")
    (x, y, z), (vx, vy, vz) = state["position"][0], state["velocity"][0]
    assert x == y == vx == vy == 0.0 and vz > 0.05 and top < z < top + 1e-3, (z, vz)  # on its way up
