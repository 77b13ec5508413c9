# Step steer at 15 m/s: 3 deg road-wheel angle at 1 s with a 0.1 s cosine rise, then held (about 1 g).
# Short (6 s) so its drive file replays on the rig in a quick session (tests/test_track_replay.py).
name: step_steer
description: step steer 3 deg at 15 m/s
type: step_steer
duration_s: 6.0
speed_m_per_s: 15.0
steer_deg: 3.0
at_s: 1.0
rise_s: 0.1
drive: {rate_hz: 200, pad_in_s: 1.0, pad_out_s: 1.0}
