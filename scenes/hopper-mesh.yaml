# scenes/hopper.yaml with its cone and bin given as a triangle mesh (geometry/hopper.stl, written by
# geometry/make_hopper_stl.py: 128 sides, the outlet's area 0.04 % below the analytic circle's);
# the gate stays an analytic plane.
name: hopper-mesh
description: the main-job hopper with its cone and bin as an STL mesh (1024 triangles), 3 mm polymer beads, elasto-plastic contacts
contact_model: elastoplastic
precision: f64
dt: auto
max_speed: 1.0           # m/s: the fill drops about 5 cm (free fall ≈ 1 m/s)
duration: 0.75           # s of simulated time: settle (≤ 0.3 s), then discharge
gravity: [0, 0, -9.81]
domain: {min: [-0.035, -0.035, -0.02], max: [0.035, 0.035, 0.08]}   # below z = -0.02 particles leave (the sink)
contact_slots: 16
normal_damping: 0.05     # fraction of critical; lets slow (elastic, sub-yield) collisions settle
materials:
  beads:
    # HDPE-like beads (E ≈ 1 GPa, σ_Y ≈ 20 MPa, ν ≈ 0.4, ρ ≈ 950 kg/m³: typical handbook values for
    # high-density polyethylene) with a DEM-reduced stiffness: E and σ_Y are both divided by 200,
    # which keeps E/σ_Y (and so the shape of the elasto-plastic force–displacement curves) and allows
    # a 8× larger time step. The yield speed of a bead on the rigid wall is then about 0.015 m/s, so
    # the filling and discharge impacts (0.1–1 m/s) are plastic, as in the real material.
    youngs_modulus: 5.0e6
    poisson_ratio: 0.4
    density: 950
    yield_stress: 1.0e5
    friction: 0.4
particles:
  - generate: cylinder
    count: 1000
    material: beads
    seed: 1
    radius: {distribution: uniform, min: 1.45e-3, max: 1.55e-3}
    region: {point: [0, 0, 0.036], axis: [0, 0, 1], radius: 0.027, length: 0.035}
walls:
  - {type: mesh, name: hopper, file: geometry/hopper.stl}
  - {type: plane, name: gate, point: [0, 0, 0], normal: [0, 0, 1], extent: 0.03}
stages:
  - {name: settle, until: {kinetic_energy_below: 2.0e-6, max_time: 0.3}}
  - {name: discharge, remove_walls: [gate], duration: 0.75}
record:
  every: 0.01
  color_by: speed
  track_contacts: {first_yielding: 3}   # the P–δn and Q–δ loops of the first three contacts to yield
report: {type: hopper}   # a mesh has no outlet radius for the Beverloo estimate
