# Seed 002 Table 2, "Typical passenger quarter car parameters" (the paper's Fig. 3 root locus).
# The table gives a suspension stiffness at the wheel, so the motion ratio is 1. Assumed: damping 11383 N s/m,
# the paper's marker value (65 lb/(in/s)); tyre damping 0 (the paper neglects it for the root locus).
# Note: the table's 1200 kg "sprung mass" is used as the quarter car's sprung mass, as the paper does
# (it gives a sprung damping ratio near 0.8 at 11383 N s/m).
name: passenger_quarter
description: Seed 002 Table 2 passenger-car quarter car
kind: quarter
mass:
  sprung_kg: 1200.0
corner:
  spring_n_per_m: 39000.0
  motion_ratio: 1.0
  damper_n_s_per_m: 11383.0
  tyre_k_n_per_m: 400000.0
  tyre_c_n_s_per_m: 0.0
  unsprung_kg: 100.0
