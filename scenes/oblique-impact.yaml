# Validation: oblique impact of a non-spinning aluminium sphere on a rigid plane at 45°,
# elasto-plastic normal contact with Coulomb friction μ = 0.3 (tangential law: Algorithm 3.1).
# 2 m/s at 45° (normal and tangential components 1.414 m/s, yield speed ≈ 1.7 mm/s); the contact yields and friction
# spins the sphere up. About 350 steps with the automatic dt.
name: oblique-impact
description: aluminium sphere (R = 5 mm, no spin) hits a rigid plane at 45° and 2 m/s, elasto-plastic, μ = 0.3
contact_model: elastoplastic
precision: f64
dt: auto
max_speed: 2.0            # m/s: the impact speed
duration: 2.0e-4          # s
gravity: [0, 0, 0]
domain: {min: [-0.01, -0.01, -0.005], max: [0.02, 0.01, 0.02]}
materials:
  aluminium:
    # The paper's aluminium (Vu-Quoc & Zhang, Section 4): E = 70 GPa, ν = 0.3, σ_Y = 100 MPa.
    # Friction 0.3 is the value this validation case prescribes (the paper uses μ = 0.2 for its
    # contact histories); density 2700 kg/m³ from handbook data (e.g. MatWeb "Aluminum, Al").
    youngs_modulus: 70.0e9
    poisson_ratio: 0.3
    density: 2700
    yield_stress: 100.0e6
    friction: 0.3
particles:
  - {position: [0, 0, 0.0052], radius: 0.005, material: aluminium,
     velocity: [1.41421356, 0, -1.41421356], angular_velocity: [0, 0, 0]}
walls:
  - {type: plane, name: floor, point: [0, 0, 0], normal: [0, 0, 1], extent: 0.03}
record:
  every: 2.0e-6
