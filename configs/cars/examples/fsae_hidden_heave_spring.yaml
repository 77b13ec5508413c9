# Walkthrough car for rig diagnose (rig/diagnose/WALKTHROUGH.md): configs/cars/fsae.yaml plus a truth section
# hiding a 25 kN/m rear heave (third) spring. The car daemon applies truth; the diagnosis sees only fsae.yaml.
name: fsae_hidden_heave_spring
description: FSAE example whose real car hides a rear heave spring (rig diagnose walkthrough)
kind:
- full7
- bounce_pitch
- roll4
- quarter
mass:
  sprung_kg: 230.0
  pitch_inertia_kg_m2: 55.0
  roll_inertia_kg_m2: 18.0
geometry:
  cg_to_front_axle_m: 0.811
  cg_to_rear_axle_m: 0.719
  track_front_m: 1.22
  track_rear_m: 1.2
  cg_height_m: 0.28
corners:
  front:
    spring_n_per_m: 29956.0
    motion_ratio: 0.9
    damper_n_s_per_m: 1300.0
    tyre_k_n_per_m: 130000.0
    tyre_c_n_s_per_m: 100.0
    unsprung_kg: 11.0
  rear:
    spring_n_per_m: 52200.0
    motion_ratio: 0.9
    damper_n_s_per_m: 1720.0
    tyre_k_n_per_m: 130000.0
    tyre_c_n_s_per_m: 100.0
    unsprung_kg: 11.5
arb:
  front_n_m_per_rad: 152550.0
  rear_n_m_per_rad: 124810.0
actuators:
  aero_front:
    x_m: 0.811
    y_m: 0.0
  aero_rear_left:
    x_m: -0.719
    y_m: 0.3
  aero_rear_right:
    x_m: -0.719
    y_m: -0.3
sensors:
  fl:
    x_m: 0.811
    y_m: 0.61
  fr:
    x_m: 0.811
    y_m: -0.61
  rl:
    x_m: -0.719
    y_m: 0.6
  rr:
    x_m: -0.719
    y_m: -0.6
  front:
    x_m: 0.811
    y_m: 0.0
  rear:
    x_m: -0.719
    y_m: 0.0
truth:
  elements:
  - type: heave_spring
    name: truth_heave_spring_rear_0
    axle: rear
    rate_n_per_m: 25000.0
