# Inclined chute (25°) with side walls: a reservoir behind a gate settles, the gate opens and the
# beads flow down the chute; particles leaving the downstream end of the domain are removed.
# The chute is modelled with a horizontal base and tilted gravity, g = 9.81 (sin 25°, 0, −cos 25°),
# so x runs down the slope and z is normal to the base. Sized for ≈ 2 minutes on 2 cores
# (≈ 195 000 steps of 2.6 µs for 1000 beads).
name: chute
description: 25° chute, 20 mm wide, 1000 beads of 2 mm released from a gated reservoir, elasto-plastic contacts
contact_model: elastoplastic
precision: f64
dt: auto
max_speed: 1.5           # m/s: rolling down ≈ 0.2 m at ≤ 5/7 g sin 25° gives ≤ 1.1 m/s; 1.5 adds margin
duration: 0.50           # s of simulated time: settle ≤ 0.08 s, then flow (the front leaves at ≈ 0.35 s)
gravity: [4.1459, 0, -8.8909]    # 9.81 × (sin 25°, 0, −cos 25°) m/s²
domain: {min: [-0.005, -0.012, -0.005], max: [0.20, 0.012, 0.06]}   # beads beyond x = 0.20 leave (outlet)
contact_slots: 16
normal_damping: 0.05     # fraction of critical, as in hopper.yaml: lets the reservoir settle
materials:
  beads:
    # Polyethylene-like beads with a DEM-reduced stiffness: E and σ_Y both divided by 100 from
    # typical handbook values for HDPE (E ≈ 1 GPa, σ_Y ≈ 20 MPa, ρ ≈ 950 kg/m³, ν ≈ 0.4; e.g.
    # MatWeb's HDPE data sheets), which keeps E/σ_Y (the shape of the elasto-plastic
    # force–displacement curves) and allows a ≈ 6× larger time step (dt ∝ E^-0.4: 100^0.4 = 6.3).
    # Yield speed (P_Y of app/materials.py, Hertz loading energy): 0.021 m/s against a wall,
    # 0.042 m/s relative between two beads, so the fill (≤ 0.7 m/s) and flow impacts yield.
    # Friction 0.4: a representative polymer-on-polymer sliding value (handbook tables give
    # ≈ 0.2–0.4 for polyethylene), the same as the beads of scenes/hopper.yaml; it is below
    # tan 25° = 0.47, so the beads can also slide on the base.
    youngs_modulus: 1.0e7
    poisson_ratio: 0.4
    density: 950
    yield_stress: 2.0e5
    friction: 0.4
particles:
  - generate: box
    count: 1000
    material: beads
    seed: 1
    radius: {distribution: uniform, min: 0.95e-3, max: 1.05e-3}
    region: {min: [0.0, -0.01, 0.0], max: [0.04, 0.01, 0.03]}
walls:
  - {type: plane, name: base, point: [0, 0, 0], normal: [0, 0, 1], extent: 0.2}
  - {type: plane, name: side_left, point: [0, -0.01, 0], normal: [0, 1, 0], extent: 0.2}
  - {type: plane, name: side_right, point: [0, 0.01, 0], normal: [0, -1, 0], extent: 0.2}
  - {type: plane, name: back, point: [0, 0, 0], normal: [1, 0, 0], extent: 0.06}
  - {type: plane, name: gate, point: [0.04, 0, 0], normal: [-1, 0, 0], extent: 0.06}
stages:
  - {name: settle, until: {kinetic_energy_below: 1.0e-6, max_time: 0.08}}
  - {name: flow, remove_walls: [gate], duration: 0.50}
record:
  every: 0.005
  color_by: speed
report: {type: chute, flow_axis: 0}
