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
# ASSUMED: where the movers wait while the tunnel is set up and the sting tip is
# changed (downstream of the parent, clear by 37 mm at every theta in range).
park: {dx_mm: 275, dyf_mm: -10, dym_mm: -10}   # ASSUMED
mobile_rail_travel_mm: 25       # ASSUMED: mobile Y torpedo's slide towards the fixed one (|beta| <= 23.6 deg)

axes:
  dx:
    stroke_mm: {min: -50, max: 300} # ASSUMED; D_XT = 0, the initial position (eq. 5), 50 mm from the upstream end
    steps_per_mm: 200               # ASSUMED: 200 full steps/rev on a 1 mm lead screw (0.005 mm a step)
    max_speed_mm_s: 5               # ASSUMED
    max_accel_mm_s2: 20             # ASSUMED
    backlash_mm: 0.02               # ASSUMED
    pot: {counts_at_zero: 10000, counts_per_mm: 180, adc_bits: 16}     # ASSUMED calibration (-50..300 mm in 1000..64000 counts)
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
  # ASSUMED: how long the tunnel keeps the CTS waiting, for the entry's time estimate:
  # a new Mach number, a new pressure, a sting tip change (the tunnel stopped, the tip
  # changed, the tunnel started again) and one data acquisition at a point.
  times: {mach_change_s: 120, pressure_change_s: 60, theta_change_s: 900, acquisition_s: 10}  # ASSUMED

# The software collision envelope (docs/collision.md), in the model frame:
# origin at P_M with all torpedoes at zero and theta = 0, X downstream, Y up.
# The sting enters through the upper wall; the store hangs below the parent.
collision:
  margin_mm: 3                    # ASSUMED: least clearance a move may keep from any fixed part
  section:                        # paper: 0.25 m x 0.30 m x 0.85 m
    floor_y_mm: -130              # ASSUMED: lower wall 130 mm below P_M at rest
    height_mm: 300                # ASSUMED: the 0.30 m side is the height (pitch plane)
    upstream_x_mm: -330           # ASSUMED: the section starts 330 mm upstream of P_M at rest
    length_mm: 850                # paper
    upper_wall_thickness_mm: 20   # ASSUMED
  access_hole: {x_min_mm: 260, x_max_mm: 700}   # ASSUMED: slot in the upper wall for the sting
  sting: {diameter_mm: 16, tip_diameter_mm: 12} # ASSUMED: P1-P2 and P2-P_M diameters
  store:                          # ASSUMED: generic store, balance centre (P_M) 120 mm behind the nose
    body_of_revolution: {nose_x_mm: -120, length_mm: 150, nose_length_mm: 45, diameter_mm: 20}  # ASSUMED
  parent:                         # ASSUMED: generic fuselage and pylon above the store
    - name: parent fuselage
      body_of_revolution: {nose_x_mm: -300, axis_y_mm: 55, length_mm: 420, nose_length_mm: 100, diameter_mm: 50}  # ASSUMED
    - name: parent pylon
      polygon_mm: [[-75, 16], [-15, 16], [-15, 40], [-75, 40]]   # ASSUMED
