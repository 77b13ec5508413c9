# Roll swept sine: left wheelpans up while the right go down (left up positive), 0.5 -> 20 Hz at
# 100 mm/s peak velocity per wheelpan.
name: roll_sweep
description: roll swept sine 0.5-20 Hz at 100 mm/s peak velocity
test_id: 3
ramp_in_s: 2.0
ramp_out_s: 1.0
wheelpan:
  - type: swept_sine
    mode: roll
    f_start_hz: 0.5
    f_stop_hz: 20.0
    v_peak_m_per_s: 0.100
    sweep: log
    sweep_s: 90.0
    lead_s: 3.0
    tail_s: 1.0
