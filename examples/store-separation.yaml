# yaml-language-server: $schema=../schemas/run-matrix.schema.json
#
# Store separation from a generic fuselage: a grid survey of the store's
# loads below the carriage position, a release trajectory measured point by
# point, and repeat points for repeatability, at three Mach numbers and two
# pressures. Poses are in the CTS model frame (mm, deg): x downstream, y up,
# origin at the store's carriage position with every mover at zero.
campaign: store-separation-2027-01
rig: ttp
defaults:
  settle_s: 1.5                      # pressure taps and balance settle
  tolerance: {position_mm: 0.05, alpha_deg: 0.02}

runs:
  # Grid survey: x outer, y inner, alpha fixed; the approach order matters
  # (backlash), so plan it as written unless told otherwise.
  - id: GRID
    mach: [0.6, 0.8, 0.95]
    pressure_bar: [0.9, 1.1]
    theta_deg: 0
    points:
      - {x_mm: 0, y_mm: 0, alpha_deg: 0}
      - grid:
          x_mm: {start: 0, stop: 60, step: 20}
          y_mm: [-10, -20, -40, -60]
          alpha_deg: 0

  # Nose-down attitude sweep at the carriage position and just below it.
  - id: PITCH
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 0
    settle_s: 2.0
    points:
      - grid:
          y_mm: [0, -15]
          alpha_deg: {start: 0, stop: -6, step: -2}
          x_mm: 10

  # A release trajectory computed offline, replayed point by point.
  - id: TRAJ
    mach: 0.95
    pressure_bar: 1.0
    theta_deg: 0
    points:
      - csv: release-trajectory.csv

  # Repeatability: the same three points three times, higher angle of attack
  # on a 6 deg sting tip.
  - id: REPEAT
    mach: 0.8
    pressure_bar: 1.0
    theta_deg: 6
    repeat: 3
    tolerance: {alpha_deg: 0.01}
    points:
      - {x_mm: 0, y_mm: -15, alpha_deg: 6}
      - {x_mm: 20, y_mm: -20, alpha_deg: 4}
      - {x_mm: 40, y_mm: -40, alpha_deg: 2}
