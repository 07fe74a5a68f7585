# The TTP (Pilot Transonic Wind Tunnel, IAE) 3-DOF Captive Trajectory System.
#
# Geometry is from the seed paper ("Mathematical modeling of the CTS",
# section 3). Every value marked ASSUMED is not in the paper: it is a plausible
# default to be measured on the real rig before a test entry, and replaced here.
name: ttp
description: TTP transonic tunnel CTS (X mover, fixed-Y and mobile-Y movers)

geometry:
  support_length_mm: 300        # L, eq. 12
  p02_offset_x_mm: 3.25         # eq. 7
  p02_offset_y_mm: 128          # eq. 8
  sting_sx_mm: 299.141          # S_X, eq. 20
  sting_sy_mm: 332              # S_Y, eq. 21
  sting_tip_mm: 182.109         # S_T, eq. 27

theta_deg: {min: -15, max: 15}  # ASSUMED: the sting tip angles that can be mounted
mobile_rail_travel_mm: 25       # ASSUMED: mobile Y torpedo's slide towards the fixed one (|beta| <= 23.6 deg)

axes:
  dx:
    stroke_mm: {min: -50, max: 300} # ASSUMED; D_XT = 0, the initial position (eq. 5), 50 mm from the upstream end
    steps_per_mm: 200               # ASSUMED: 200 full steps/rev on a 1 mm lead screw (0.005 mm a step)
    max_speed_mm_s: 5               # ASSUMED
    max_accel_mm_s2: 20             # ASSUMED
    backlash_mm: 0.02               # ASSUMED
    pot: {counts_at_zero: 2000, counts_per_mm: 200, adc_bits: 16}      # ASSUMED calibration
  dyf:
    stroke_mm: {min: -100, max: 100}  # ASSUMED; zero is mid-course (paper, section 3)
    steps_per_mm: 200               # ASSUMED
    max_speed_mm_s: 5               # ASSUMED
    max_accel_mm_s2: 20             # ASSUMED
    backlash_mm: 0.02               # ASSUMED
    pot: {counts_at_zero: 32768, counts_per_mm: 300, adc_bits: 16}     # ASSUMED calibration
  dym:
    stroke_mm: {min: -100, max: 100}  # ASSUMED; zero is mid-course (paper, section 3)
    steps_per_mm: 200               # ASSUMED
    max_speed_mm_s: 5               # ASSUMED
    max_accel_mm_s2: 20             # ASSUMED
    backlash_mm: 0.02               # ASSUMED
    pot: {counts_at_zero: 32768, counts_per_mm: 300, adc_bits: 16}     # ASSUMED calibration

tunnel:                         # the TTP's operating envelope (paper, abstract)
  mach: {min: 0.2, max: 1.3}
  pressure_bar: {min: 0.5, max: 1.2}
