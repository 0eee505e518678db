# A column of beads poured at a steady rate from an inlet into a square box, then left to settle.
# Shows a pouring generator (particles enter over time; the energy they bring in is the ledger's
# inflow term). About 0.3 s of simulated time, ~30 s on 2 cores.
name: pour
description: 300 polymer beads (3 mm) poured at 1500 per second into a 40 mm square box, elasto-plastic contacts
contact_model: elastoplastic
precision: f64
dt: auto
max_speed: 1.8           # m/s: leaves the inlet at 1 m/s and falls about 8 cm onto the floor
duration: 0.3            # s: 0.2 s of pouring, then the heap settles
gravity: [0, 0, -9.81]
domain: {min: [-0.025, -0.025, -0.005], max: [0.025, 0.025, 0.1]}
contact_slots: 16
normal_damping: 0.05
materials:
  beads:
    # the hopper's HDPE-like beads (scenes/hopper.yaml: handbook E ≈ 1 GPa, σ_Y ≈ 20 MPa, ν ≈ 0.4,
    # ρ ≈ 950 kg/m³, with E and σ_Y both divided by 200 for a larger time step)
    youngs_modulus: 5.0e6
    poisson_ratio: 0.4
    density: 950
    yield_stress: 1.0e5
    friction: 0.4
particles:
  - generate: cylinder
    count: 300
    material: beads
    seed: 3
    radius: {distribution: uniform, min: 1.45e-3, max: 1.55e-3}
    region: {point: [0, 0, 0.07], axis: [0, 0, 1], radius: 0.012, length: 0.02}   # the inlet
    velocity: [0, 0, -1.0]
    pour: {rate: 1500, start: 0.0}
walls:   # side points at mid-height: a plane is drawn as a square of side extent around its point
  - {type: plane, name: floor, point: [0, 0, 0], normal: [0, 0, 1], extent: 0.04}
  - {type: plane, name: x_min, point: [-0.02, 0, 0.02], normal: [1, 0, 0], extent: 0.04}
  - {type: plane, name: x_max, point: [0.02, 0, 0.02], normal: [-1, 0, 0], extent: 0.04}
  - {type: plane, name: y_min, point: [0, -0.02, 0.02], normal: [0, 1, 0], extent: 0.04}
  - {type: plane, name: y_max, point: [0, 0.02, 0.02], normal: [0, -1, 0], extent: 0.04}
record:
  every: 0.005
  color_by: speed
