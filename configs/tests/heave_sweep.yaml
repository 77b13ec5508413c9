# Seed 002 "Case study": pure heave input, swept sine 0.5 -> 20 Hz at a constant peak wheelpan
# velocity of 100 mm/s (the N = 1 road of eq. 23), with the car's cornering downforce on the aero
# actuators. Log sweep: equal time per octave. The sweep dwells 3 s at 0.5 Hz so the 2 s cosine
# ramp-in is over before the sweep starts; it ends with 1 s at 20 Hz for the 1 s ramp-out.
name: heave_sweep
description: seed 002 heave swept sine 0.5-20 Hz at 100 mm/s peak velocity
test_id: 1
ramp_in_s: 2.0
ramp_out_s: 1.0
wheelpan:
  - type: swept_sine
    mode: heave
    f_start_hz: 0.5
    f_stop_hz: 20.0
    v_peak_m_per_s: 0.100
    sweep: log
    sweep_s: 120.0
    lead_s: 3.0
    tail_s: 1.0
aero:
  - type: static_downforce
    total_n: 5000.0
    front_fraction: 0.45
