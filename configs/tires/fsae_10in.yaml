# FSAE 10-inch slick (Hoosier-like 16x7.5-10 class), Magic Formula MF-5.2 coefficients.
# REPRESENTATIVE numbers chosen to be plausible (peak mu ~1.8 at 700 N, falling with load; cornering stiffness
# ~32 kN/rad at 700 N; peak slip ~6 deg lateral, ~12 % longitudinal). They are NOT measured data.
# Units: SI, slip angle and camber in rad; sign conventions in rig/track/tire.py (pky1 is the positive magnitude).
# Coefficient names: Pacejka, Tyre and Vehicle Dynamics, 2nd ed. (2006), Section 4.3.2, lower case.
# scripts/make_tire_sample.py generates tests/data/tire_sample.csv from this file (the fit test's ground truth).
name: fsae_10in
fz0_n: 700.0
lateral:
  pcy1: 1.45     # shape factor C_y
  pdy1: 1.80     # peak friction mu_y at fz0
  pdy2: -0.12    # load sensitivity of mu_y per unit dfz
  pdy3: 4.0      # mu_y reduction with camber^2 (1/rad^2)
  pey1: 0.10     # curvature E_y at fz0
  pey2: -0.30    # curvature load dependence
  pky1: 55.0     # max cornering stiffness / fz0 (at Fz = pky2 * fz0)
  pky2: 2.0      # load at max cornering stiffness / fz0
  pky3: 0.60     # cornering-stiffness reduction with |camber| (1/rad)
  pvy3: 0.80     # camber thrust / Fz per rad
longitudinal:
  pcx1: 1.60
  pdx1: 1.90
  pdx2: -0.10
  pex1: 0.20
  pkx1: 35.0     # longitudinal stiffness / Fz at fz0
combined:
  rbx1: 12.0
  rbx2: 10.0
  rcx1: 1.0
  rby1: 10.0
  rby2: 8.0
  rcy1: 1.0
