# A representative Formula SAE car (not a specific team's car). Values are engineering assumptions in the
# range typical of FSAE/Formula Student cars; the ride rates, pitch inertia split and anti-roll bars were then
# SOLVED so that the 7-DoF model's undamped heave, pitch and roll natural frequencies equal seed 000's
# theoretical row (3.31, 5.24, 10.88 Hz; UVic FSAE suspension study):
#
#   1. Fixed by assumption: masses, inertias, geometry, tyre rate, motion ratios, an anti-roll-bar split of
#      55 % front / 45 % rear of the total bar roll stiffness.
#   2. Heave and pitch do not depend on the bars (symmetric car), so the front and rear spring rates were
#      solved together (scipy.optimize.least_squares on the 7-DoF modes, from several starting points). At
#      this pitch inertia there are two solutions; the one kept has the rear ride frequency about 19 % above
#      the front (Olley's "flat ride" guidance; the other solution is front-stiff). A pitch inertia above
#      about 50 kg m^2 is needed for any solution: with heave at 3.31 Hz, pitch at 5.24 Hz needs a compact
#      pitch inertia (radius of gyration 0.49 m, dynamic index k^2/(a b) = 0.41) plus a front/rear rate
#      imbalance that pushes the coupled heave and pitch frequencies apart.
#   3. Then the bar roll stiffness total was solved (brentq) for roll = 10.88 Hz. Roll this high needs stiff
#      bars: the roll mode is the body rolling largely on its tyres, limited by tyre rate and roll inertia
#      (with 105 kN/m tyres and 20 kg m^2 the roll mode cannot pass about 10.1 Hz).
#   tests/test_model_modal.py checks all three within 1 %. Consequence of the stiff bars: the roll mode's
#   damping ratio is only about 0.05 (the dampers barely move in roll; the body rolls on its tyres).
#
# Assumptions and typical sources (representative ranges, values rounded):
# - Sprung mass 230 kg (car ~220 kg + 70 kg driver, minus ~45 kg unsprung); 47 % front weight.
#   Typical FSAE: 180-250 kg car without driver (FSAE rules / published team specs).
# - Wheelbase 1.53 m (rules minimum 1525 mm); tracks 1.22 m front, 1.20 m rear.
# - Pitch inertia 55 kg m^2, roll inertia 18 kg m^2 (sprung, about the CG): compact FSAE layouts; compare
#   Milliken & Milliken, "Race Car Vehicle Dynamics" (SAE, 1995), ch. 16 (ride), and published FSAE
#   inertia-swing measurements of order 15-25 kg m^2 (roll) and 50-100 kg m^2 (pitch).
# - Unsprung 11.0 kg front, 11.5 kg rear per corner (10-inch or 13-inch wheels with uprights and brakes).
# - Tyre vertical rate 130 kN/m (10-inch FSAE tyres around 12 psi are of order 100-150 kN/m in FSAE Tire
#   Test Consortium data); tyre damping 100 N s/m (small, assumed).
# - Motion ratio 0.9 (pushrod/bellcrank, damper travel per wheel travel); wheel rate = spring rate x 0.81.
# - Dampers 1300 N s/m front, 1720 N s/m rear at the damper: about 0.5 of critical for each corner's ride
#   rate (seed 000 and RCVD suggest 0.5-0.7 for race cars) -- damping does not change the undamped fn.
# - Actuators (rig attachment points): aero_front on the centre line at the front axle; the two rear ones at
#   the rear axle, 0.3 m either side. Sensors: the defaults (corner points and centre-line axle points).
name: fsae
description: Representative Formula SAE car tuned to seed 000's theoretical heave/pitch/roll frequencies
kind: [full7, bounce_pitch, roll4, quarter]
mass:
  sprung_kg: 230.0
  pitch_inertia_kg_m2: 55.0
  roll_inertia_kg_m2: 18.0
geometry:
  cg_to_front_axle_m: 0.811
  cg_to_rear_axle_m: 0.719
  track_front_m: 1.22
  track_rear_m: 1.20
  cg_height_m: 0.28           # assumed typical FSAE CG height; not used by the ride model (for inertial-load actuators)
corners:
  front:
    spring_n_per_m: 29956.0     # solved (step 2); wheel rate 24264 N/m
    motion_ratio: 0.9
    damper_n_s_per_m: 1300.0
    tyre_k_n_per_m: 130000.0
    tyre_c_n_s_per_m: 100.0
    unsprung_kg: 11.0
  rear:
    spring_n_per_m: 52200.0     # solved (step 2); wheel rate 42282 N/m
    motion_ratio: 0.9
    damper_n_s_per_m: 1720.0
    tyre_k_n_per_m: 130000.0
    tyre_c_n_s_per_m: 100.0
    unsprung_kg: 11.5
arb:
  front_n_m_per_rad: 152550.0   # solved (step 3): 55 % of 277360 N m/rad
  rear_n_m_per_rad: 124810.0    # 45 %
actuators:
  aero_front: {x_m: 0.811, y_m: 0.0}
  aero_rear_left: {x_m: -0.719, y_m: 0.3}
  aero_rear_right: {x_m: -0.719, y_m: -0.3}
# Track-model sections (issue 9; read by rig.track.vehicle, ignored by the ride model). Representative
# FSAE values (assumptions, not a measured car): whole-car yaw inertia ~110 kg m^2 with driver (Milliken
# RCVD ch. 5 scaling, k_z ~ 0.63 m); 10-inch wheels (18-inch tyres, rolling radius 0.228 m), spin inertia
# 0.3 kg m^2 per wheel (rear includes its driveline share); an undertray + wings package CL.A 2.5 m^2,
# CD.A 1.2 m^2, 48 % front; ~60 kW at the wheels, 700 N m wheel torque limit; Drexler-type LSD.
vehicle:
  yaw_inertia_kg_m2: 110.0
  wheel_radius_m: 0.228
  wheel_inertia_kg_m2: 0.3
  rolling_resistance: 0.015
  aero:
    cl_area_m2: 2.5
    cd_area_m2: 1.2
    front_fraction: 0.48
    cp_height_m: 0.35
driveline:
  driven_axle: rear
  differential: {kind: lsd, bias_ratio: 2.5, preload_n_m: 20.0}
  max_drive_torque_n_m: 700.0
  max_power_w: 60000.0
  max_brake_torque_n_m: 1800.0
  brake_front_fraction: 0.62
tires:
  front: {file: ../tires/fsae_10in.yaml}
  rear: {file: ../tires/fsae_10in.yaml}
