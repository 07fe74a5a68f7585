# yaml-language-server: $schema=../../schemas/run-matrix.schema.json
#
# A short matrix for a quick demo on the simulator: one tunnel condition, a
# handful of poses of the store below the parent model's pylon.
campaign: quick-demo
rig: ttp
defaults:
  settle_s: 0.5
  tolerance: {position_mm: 0.05, alpha_deg: 0.01}
runs:
  - id: D01
    mach: 0.6
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - {x_mm: 0, y_mm: 0, alpha_deg: 0}
      - {x_mm: 10, y_mm: -5, alpha_deg: 0}
      - {x_mm: 20, y_mm: -10, alpha_deg: 1}
      - {x_mm: 30, y_mm: -20, alpha_deg: 2}
