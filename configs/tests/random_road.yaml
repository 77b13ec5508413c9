# ISO 8608 class B road at 20 m/s (72 km/h), 0.5-25 Hz: Gd(n) = 64e-6 m^3 (n / 0.1)^-2.
# Independent left/right tracks (each its own frequencies and phases); the rear axle sees the front's
# road one wheelbase / speed later (wheelbase from --car). 2000 components: at 20 Hz their log bins
# are 0.04 Hz wide, so every 0.1 Hz analysis line of both tracks carries road energy. About 5 mm RMS displacement and 0.11 m/s RMS velocity per wheelpan.
name: random_road
description: ISO 8608 class B road at 20 m/s
test_id: 4
ramp_in_s: 2.0
ramp_out_s: 2.0
wheelpan:
  - type: iso8608_road
    road_class: B
    speed_m_per_s: 20.0
    duration_s: 60.0
    f_min_hz: 0.5
    f_max_hz: 25.0
    seed: 8608
    components: 2000
aero:
  - type: speed_downforce
    cl_area_m2: 3.5
    speed_start_m_per_s: 20.0
    speed_end_m_per_s: 20.0
    duration_s: 60.0
    front_fraction: 0.45
