# A university half-car rig (roll plane: body on two wheel stations, left and right) as scripts/make_lab_drop.py
# generates its drop test. rig models it as kind roll4 (pitch locked, the front and rear corners of a side
# tied), so each side's wheel station is written as a front and a rear corner with half its values each:
# per side 22 kg unsprung, 48.6 kN/m wheel rate (2 x 30000 N/m x 0.9^2), 648 N s/m wheel damping,
# 260 kN/m tyre. Light dampers, so the body modes ring for several cycles after a drop.
name: halfcar_lab
description: Roll-plane half-car drop rig (LVDTs on the body and the wheels), see scripts/make_lab_drop.py
kind: [roll4]
mass:
  sprung_kg: 230.0
  roll_inertia_kg_m2: 18.0
geometry:
  cg_to_front_axle_m: 0.5
  cg_to_rear_axle_m: 0.5
  track_front_m: 1.2
  track_rear_m: 1.2
corners:
  front:
    spring_n_per_m: 30000.0
    motion_ratio: 0.9
    damper_n_s_per_m: 400.0
    tyre_k_n_per_m: 130000.0
    tyre_c_n_s_per_m: 50.0
    unsprung_kg: 11.0
  rear:
    spring_n_per_m: 30000.0
    motion_ratio: 0.9
    damper_n_s_per_m: 400.0
    tyre_k_n_per_m: 130000.0
    tyre_c_n_s_per_m: 50.0
    unsprung_kg: 11.0
