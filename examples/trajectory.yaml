# yaml-language-server: $schema=../schemas/run-matrix.schema.json
#
# A captive trajectory (docs/trajectory.md): the store is released from its
# carriage pose under the parent's pylon and flown step by step. At each step
# the rig holds the model, the simulated DAQ of this folder (sim_daq.py, an
# aerodynamic model of the store in the parent's flow field) reads the tunnel's
# conditions and the balance's loads, cts integrates the full-scale store's
# equations of motion over one time step and moves the model to the next pose,
# checked by the same gate as every move. This one ends where the store comes
# within the rig's margin of the lower wall (or at 0.6 s of full-scale time).
#
#   cts validate examples/trajectory.yaml
#   cts plan examples/trajectory.yaml
#   cts run examples/trajectory.yaml --driver sim:inf --yes --log traj.mcap
#   cts analyze traj.mcap --out traj-report      # trajectory.png, trajectory.csv, ...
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
    conditions: {command: [python3, sim_daq.py], timeout_s: 10}
    acquire:
      command: [python3, sim_daq.py]
      timeout_s: 10
      limits:                    # the balance's rated loads: beyond them, the rig holds
        normal_force_N: {min: -100, max: 100, stop: true}
        axial_force_N: {min: -50, max: 50, stop: true}
        pitching_moment_Nm: {min: -5, max: 5, stop: true}
    trajectory:
      start: {x_mm: 0, y_mm: 0, alpha_deg: 0}    # the carriage pose, in the model frame
      scale: 0.05                                # 1:20
      store:                                     # at full scale
        mass_kg: 900
        pitch_inertia_kg_m2: 600                 # about the centre of gravity
        cg_forward_m: -0.05                      # 5 cm behind the balance centre P_M
        reference_area_m2: 0.1256637               # the 0.4 m diameter's cross-section
        reference_length_m: 0.4                  # the diameter
      flight:
        altitude_m: 1500                         # standard atmosphere; at the run's Mach
        parent_pitch_deg: 0                      # level flight: gravity along -z
      ejector:                                   # pushes the store away from the parent
        against: stroke
        stroke_m: 0.1
        table:
          - {stroke_m: 0.0, force_N: 40000, moment_Nm: -2000}
          - {stroke_m: 0.1, force_N: 30000, moment_Nm: -1500}
      damping: {cmq_per_rad: -300, cnq_per_rad: 10}   # per rad of q l / 2V
      balance:                                   # the acquire reply's values
        normal_force: {value: normal_force_N, unit: N, positive: up}
        axial_force: {value: axial_force_N, unit: N, positive: aft}
        pitching_moment: {value: pitching_moment_Nm, unit: N*m, positive: nose-up}
      integration: {dt_s: 0.01, method: rk4}     # full-scale seconds
      end: {time_s: 0.6, pitch_limit_deg: 30, margin_mm: 1}
      prediction: trajectory-prediction.csv      # an offline prediction to compare with
