# Champcar, street-course setup: seed 002 (Kowalczyk-style seven-post damper tuning paper), Appendix A Table 1.
# Table 1 values (representative, not exact, per the paper): front/rear suspension stiffness 251174/97533 N/m,
# front/rear tyre stiffness 315234/332747 N/m, sprung mass 690 kg, front/rear unsprung 35/40 kg, pitch inertia
# 520 kg m^2, roll inertia 25 kg m^2, CG to front/rear axle 1.7/1.4 m.
#
# Assumptions (values the table omits):
# - Motion ratios 1: the table's "suspension stiffness" is used as the wheel rate (the paper folds geometry
#   into "an average vertical rate", seed 002 eq 4 text).
# - Track widths 1.70 m front, 1.64 m rear: typical of a 2000-era open-wheel car (not given in the paper).
# - Front damping 8581 N s/m: the paper's root-locus marker (49 lb/(in/s)) for this front corner.
#   Rear damping 5150 N s/m: chosen so the rear corner's simple ratio c / (2 sqrt(k m_corner)) is 0.6, like
#   the front's 0.69 (assumed; the paper does not publish damper curves).
# - Tyre damping 250 N s/m per tyre: small (about 2 % of critical on the wheel); the paper neglects it.
# - No anti-roll bars (symmetric street setup; the paper's analysis is heave/pitch only).
# - Actuators: the front aero actuator on the centre line at the front axle, the two rear ones at the rear
#   axle, 0.4 m either side of the centre line (rig attachment points, assumed).
# - Sensors: corner accelerometers at the corner points (axle line, half track) and the two centre-line
#   accelerometers on the axle lines of seed 002 eqs 13-14 (the defaults).
name: champcar_street
description: Seed 002 Table 1 Champcar, street-course configuration
kind: [full7, bounce_pitch, roll4, quarter]
mass:
  sprung_kg: 690.0
  pitch_inertia_kg_m2: 520.0
  roll_inertia_kg_m2: 25.0
geometry:
  cg_to_front_axle_m: 1.7
  cg_to_rear_axle_m: 1.4
  track_front_m: 1.70
  track_rear_m: 1.64
  cg_height_m: 0.30            # assumed; not in Table 1, not used by the ride model (for inertial-load actuators)
corners:
  front:
    spring_n_per_m: 251174.0
    motion_ratio: 1.0
    damper_n_s_per_m: 8581.0
    tyre_k_n_per_m: 315234.0
    tyre_c_n_s_per_m: 250.0
    unsprung_kg: 35.0
  rear:
    spring_n_per_m: 97533.0
    motion_ratio: 1.0
    damper_n_s_per_m: 5150.0
    tyre_k_n_per_m: 332747.0
    tyre_c_n_s_per_m: 250.0
    unsprung_kg: 40.0
arb:
  front_n_m_per_rad: 0.0
  rear_n_m_per_rad: 0.0
actuators:
  aero_front: {x_m: 1.7, y_m: 0.0}
  aero_rear_left: {x_m: -1.4, y_m: 0.4}
  aero_rear_right: {x_m: -1.4, y_m: -0.4}
sensors:
  fl: {x_m: 1.7, y_m: 0.85}
  fr: {x_m: 1.7, y_m: -0.85}
  rl: {x_m: -1.4, y_m: 0.82}
  rr: {x_m: -1.4, y_m: -0.82}
  front: {x_m: 1.7, y_m: 0.0}
  rear: {x_m: -1.4, y_m: 0.0}
