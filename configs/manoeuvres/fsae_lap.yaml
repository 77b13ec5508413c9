# One lap of the synthetic FSAE trace fsae_lap.csv (about 90 s): path-following steer on the trace's
# curvature, speed from the trace. The benchmark (scripts/bench_track.py) runs this lap.
name: fsae_lap
description: synthetic FSAE autocross lap from a speed/curvature trace
type: lap
trace: fsae_lap.csv
max_gap_m: 5.0
max_offset_m: 2.0
drive: {rate_hz: 200, pad_in_s: 2.0, pad_out_s: 2.0}
