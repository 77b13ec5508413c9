# Pitch swept sine: front wheelpans up while the rear go down (nose up positive), 0.5 -> 20 Hz at
# 100 mm/s peak velocity per wheelpan, as the heave sweep of seed 002 but out of phase front/rear.
name: pitch_sweep
description: pitch swept sine 0.5-20 Hz at 100 mm/s peak velocity
test_id: 2
ramp_in_s: 2.0
ramp_out_s: 1.0
wheelpan:
  - type: swept_sine
    mode: pitch
    f_start_hz: 0.5
    f_stop_hz: 20.0
    v_peak_m_per_s: 0.100
    sweep: log
    sweep_s: 90.0
    lead_s: 3.0
    tail_s: 1.0
aero:
  - type: static_downforce
    total_n: 5000.0
    front_fraction: 0.45
