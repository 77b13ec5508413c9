# Seed 001: 2-DoF bounce-pitch model of a car (university report, Lagrange derivation).
# Seed values: k1 = k2 = 30000 N/m, c1 = c2 = 3000 N s/m, M = 2000 kg, J = 2500 kg m^2, l1 = 1 m, l2 = 1.5 m.
# Seed 001 gives one spring and one damper per axle; this schema is per corner, so each corner carries half
# (15000 N/m, 1500 N s/m), motion ratio 1 (the seed's rates are at the wheel). Assumed: l1 is the front
# (CG to front axle), l2 the rear. No tyres or unsprung masses: the suspension acts on the road (wheelpan)
# directly, as in seed 001. Expected undamped natural frequencies: 5.14 and 6.53 rad/s (seed: 5.1, 6.5).
name: bounce_pitch_2dof
description: Seed 001 two-degree-of-freedom bounce-pitch car
kind: bounce_pitch
mass:
  sprung_kg: 2000.0            # M
  pitch_inertia_kg_m2: 2500.0  # J
geometry:
  cg_to_front_axle_m: 1.0      # l1
  cg_to_rear_axle_m: 1.5       # l2
corners:
  front:
    spring_n_per_m: 15000.0    # k1 / 2 per corner
    motion_ratio: 1.0
    damper_n_s_per_m: 1500.0   # c1 / 2 per corner
  rear:
    spring_n_per_m: 15000.0    # k2 / 2
    motion_ratio: 1.0
    damper_n_s_per_m: 1500.0   # c2 / 2
