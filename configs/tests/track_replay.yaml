# Track replay (issue 9): the drive file `rig track configs/manoeuvres/step_steer.yaml --car
# configs/cars/fsae.yaml -o configs/tests/track_replay` wrote (wheelpans at neutral, no road; the three
# actuator forces reproduce the manoeuvre's downforce and its inertial pitch/roll loads). Run it with
#   rig session configs/tests/track_replay.yaml --car configs/cars/fsae.yaml -o OUTDIR
name: track_replay
description: 'rig replay of configs/manoeuvres/step_steer.yaml (fsae car): 1 s hold
  + ramp in, step steer from t = 1 s, 1 s ramp out'
test_id: 20
ramp_in_s: 1.0
ramp_out_s: 1.0
rate_hz: 200.0
wheelpan:
- type: replay
  file: track_replay/drive_wheelpan.csv
aero:
- type: aero_replay
  file: track_replay/drive_aero.csv
  scale: 1.0
