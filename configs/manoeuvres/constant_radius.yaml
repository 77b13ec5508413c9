# Constant-radius ramp steer: a 15.25 m radius (the FSAE skidpad centre line) at 6 m/s for 2 s, then the
# speed ramped to 13 m/s over 18 s while the path-following steer holds the radius (a_y 2.4 -> 11 m/s^2).
name: constant_radius
description: skidpad-radius ramp, speed 6 -> 13 m/s on a 15.25 m left-hand circle
type: constant_radius
duration_s: 20.0
radius_m: 15.25
speed_start_m_per_s: 6.0
speed_end_m_per_s: 13.0
settle_s: 2.0
drive: {rate_hz: 200, pad_in_s: 1.0, pad_out_s: 1.0}
