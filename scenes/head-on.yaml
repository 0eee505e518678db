# Validation: two identical elastic spheres collide head-on (Hertz normal contact, no damping).
# Each moves at 1 m/s towards the other; with the elastic model the rebound speed equals the
# impact speed (restitution 1) and the contact time follows Hertz' t_c. About 350 steps.
name: head-on
description: two aluminium spheres (R = 5 mm) collide head-on at 1 m/s each, elastic Hertz contact
contact_model: elastic
precision: f64
dt: auto
max_speed: 2.0            # m/s: the relative approach speed
duration: 2.0e-4          # s: 0.1 ms approach + ≈ 0.03 ms contact + separation
gravity: [0, 0, 0]
domain: {min: [-0.02, -0.01, -0.01], max: [0.02, 0.01, 0.01]}
materials:
  aluminium:
    # The paper's aluminium (Vu-Quoc & Zhang, Section 4): E = 70 GPa, ν = 0.3, μ = 0.2;
    # density 2700 kg/m³ from handbook data for aluminium (e.g. MatWeb "Aluminum, Al").
    # yield_stress (the paper's 100 MPa) is kept for reference only: the elastic model ignores it.
    youngs_modulus: 70.0e9
    poisson_ratio: 0.3
    density: 2700
    yield_stress: 100.0e6
    friction: 0.2
particles:
  - {position: [-0.0051, 0, 0], radius: 0.005, material: aluminium, velocity: [1.0, 0, 0]}
  - {position: [0.0051, 0, 0], radius: 0.005, material: aluminium, velocity: [-1.0, 0, 0]}
record:
  every: 2.0e-6
