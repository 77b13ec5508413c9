# Smoke test (3.5 s): a short heave sweep 1 -> 6 Hz at 50 mm/s with a small static downforce.
name: smoke
description: short heave sweep for end-to-end checks
test_id: 9
ramp_in_s: 0.5
ramp_out_s: 0.5
wheelpan:
  - type: swept_sine
    mode: heave
    f_start_hz: 1.0
    f_stop_hz: 6.0
    v_peak_m_per_s: 0.050
    sweep: log
    sweep_s: 2.5
    lead_s: 0.5
    tail_s: 0.5
aero:
  - type: static_downforce
    total_n: 1000.0
    front_fraction: 0.45
