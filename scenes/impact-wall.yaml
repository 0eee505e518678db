# Validation: normal impact of one aluminium sphere on a rigid plane (elasto-plastic contact).
# R = 5 mm at 2 m/s: far above the yield speed (≈ 1.7 mm/s for these properties), so the contact
# yields and the rebound is inelastic (coefficient of restitution < 1 from plasticity alone,
# no damping). About 350 steps with the automatic dt; well under a minute.
name: impact-wall
description: one aluminium sphere (R = 5 mm) hits a rigid plane normally at 2 m/s, elasto-plastic contact
contact_model: elastoplastic
precision: f64
dt: auto
max_speed: 2.0            # m/s: the impact speed (the auto dt resolves the contact at this speed)
duration: 2.0e-4          # s: 0.1 ms approach + ≈ 0.03 ms contact + rebound
gravity: [0, 0, 0]        # a clean normal impact: gravity changes the speed by < 0.1 % over 0.2 ms
domain: {min: [-0.01, -0.01, -0.005], max: [0.01, 0.01, 0.02]}
materials:
  aluminium:
    # The paper's aluminium (Vu-Quoc & Zhang, Section 4; also the `aluminium-paper` preset of
    # app/materials.py): E = 70 GPa, ν = 0.3, σ_Y = 100 MPa, μ = 0.2. Density 2700 kg/m³ is the
    # handbook value for aluminium (e.g. ASM / MatWeb "Aluminum, Al"); the paper needs no density.
    # C_a and K_c are calibrated from σ_Y by the runner (Kogut–Etsion fit).
    youngs_modulus: 70.0e9
    poisson_ratio: 0.3
    density: 2700
    yield_stress: 100.0e6
    friction: 0.2
particles:
  - {position: [0, 0, 0.0052], radius: 0.005, material: aluminium, velocity: [0, 0, -2.0]}
walls:
  - {type: plane, name: floor, point: [0, 0, 0], normal: [0, 0, 1], extent: 0.02}
record:
  every: 2.0e-6
