# Sine steer at 15 m/s: two cycles of 2 deg road-wheel angle at 1 Hz, starting at 1 s, over an ISO 8608
# class B road (wheelpan inputs in the drive file).
name: sine_steer
description: sine steer 2 deg, 1 Hz, 2 cycles at 15 m/s over an ISO 8608 class B road
type: sine_steer
duration_s: 5.0
speed_m_per_s: 15.0
amplitude_deg: 2.0
frequency_hz: 1.0
cycles: 2
at_s: 1.0
road: {type: iso8608, road_class: B, seed: 3}
drive: {rate_hz: 200, pad_in_s: 1.0, pad_out_s: 1.0}
