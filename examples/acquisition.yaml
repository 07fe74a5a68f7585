# yaml-language-server: $schema=../schemas/run-matrix.schema.json
#
# Data acquisition at every point with the simulated DAQ of this folder
# (examples/sim_daq.py): once a point is settled and measured, cts reads the
# tunnel's conditions and checks them, then takes the balance loads, and the
# operator sees both beside the pose errors (docs/acquisition.md).
#
#   cts validate examples/acquisition.yaml
#   cts run examples/acquisition.yaml --driver sim:inf --yes --log acq.mcap
#   cts analyze acq.mcap --out acq-report
campaign: acquisition-demo
rig: ttp
defaults:
  settle_s: 0.5
  tolerance: {position_mm: 0.05, alpha_deg: 0.01}
  conditions: {command: [python3, sim_daq.py], timeout_s: 10}
  conditions_tolerance: {mach: 0.005, pressure_bar: 0.01}
  acquire:
    command: [python3, sim_daq.py, --files, daq-out]   # writes one scanner CSV per acquisition
    timeout_s: 20
    when: every-attempt
    attach: true                                       # the CSVs go into the log too
runs:
  - id: A01
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - grid: {x_mm: [0, 40], y_mm: [-10, -30], alpha_deg: 0}
  - id: A02
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - grid: {x_mm: 20, y_mm: -20, alpha_deg: [-2, 2, 4]}
