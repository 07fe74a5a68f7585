# yaml-language-server: $schema=../../schemas/run-matrix.schema.json
#
# The matrix of `cts demo --trajectory`: a captive trajectory flown on the simulator,
# the store's loads from the simulated DAQ that `cts daq-sim` serves (the demo starts
# its own and puts its address in place of the one below). docs/trajectory.md.
campaign: trajectory-demo
rig: ttp
defaults:
  settle_s: 0.2
  tolerance: {position_mm: 0.05, alpha_deg: 0.01}
runs:
  - id: T01
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    conditions: {tcp: "127.0.0.1:7600", timeout_s: 10}
    acquire:
      tcp: "127.0.0.1:7600"
      timeout_s: 10
      limits:                    # the balance's rated loads: beyond them, the rig holds
        normal_force_N: {min: -100, max: 100, stop: true}
        axial_force_N: {min: -50, max: 50, stop: true}
        pitching_moment_Nm: {min: -5, max: 5, stop: true}
    trajectory:
      start: {x_mm: 0, y_mm: 0, alpha_deg: 0}
      scale: 0.05
      store:
        mass_kg: 900
        pitch_inertia_kg_m2: 600
        cg_forward_m: -0.05
        reference_area_m2: 0.1256637
        reference_length_m: 0.4
      flight: {altitude_m: 1500, parent_pitch_deg: 0}
      ejector:
        against: stroke
        stroke_m: 0.1
        table:
          - {stroke_m: 0.0, force_N: 40000, moment_Nm: -2000}
          - {stroke_m: 0.1, force_N: 30000, moment_Nm: -1500}
      damping: {cmq_per_rad: -300, cnq_per_rad: 10}
      balance:
        normal_force: {value: normal_force_N, unit: N, positive: up}
        axial_force: {value: axial_force_N, unit: N, positive: aft}
        pitching_moment: {value: pitching_moment_Nm, unit: N*m, positive: nose-up}
      integration: {dt_s: 0.01, method: ab2}     # one rig pose a step
      end: {time_s: 0.6, pitch_limit_deg: 30, margin_mm: 1}
