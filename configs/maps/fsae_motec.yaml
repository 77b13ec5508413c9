# MAP for MoTeC i2 CSV exports of the example FSAE car (same sensors as configs/maps/fsae_daq.yaml,
# i2 channel names and units):
#   rig import tests/data/fsae_hammer_motec.csv --map configs/maps/fsae_motec.yaml -o hammer.mcap
# The export is at one rate (its "Sample Rate"); conventions as in fsae_daq.yaml.
description: FSAE car, MoTeC i2 CSV export
car: ../cars/fsae.yaml
time_column: Time
channels:
  acc_unsprung_fl:
    channel: Acc Unsprung FL
    unit: g
    sign: -1
    offset: -1.0
    location: {x_m: 0.811, y_m: 0.61}
  acc_sprung_fl:
    channel: Acc Chassis FL
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: 0.811, y_m: 0.61}
  damper_fl:
    channel: Damper Pos FL
    unit: mm
    sign: 1
    offset: 30.0
    location: {x_m: 0.811, y_m: 0.61}
  acc_unsprung_fr:
    channel: Acc Unsprung FR
    unit: g
    sign: -1
    offset: -1.0
    location: {x_m: 0.811, y_m: -0.61}
  acc_sprung_fr:
    channel: Acc Chassis FR
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: 0.811, y_m: -0.61}
  damper_fr:
    channel: Damper Pos FR
    unit: mm
    sign: 1
    offset: 30.0
    location: {x_m: 0.811, y_m: -0.61}
  acc_unsprung_rl:
    channel: Acc Unsprung RL
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: -0.719, y_m: 0.6}
  acc_sprung_rl:
    channel: Acc Chassis RL
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: -0.719, y_m: 0.6}
  damper_rl:
    channel: Damper Pos RL
    unit: mm
    sign: -1
    offset: 70.0
    location: {x_m: -0.719, y_m: 0.6}
  acc_unsprung_rr:
    channel: Acc Unsprung RR
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: -0.719, y_m: -0.6}
  acc_sprung_rr:
    channel: Acc Chassis RR
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: -0.719, y_m: -0.6}
  damper_rr:
    channel: Damper Pos RR
    unit: mm
    sign: -1
    offset: 70.0
    location: {x_m: -0.719, y_m: -0.6}
  gyro_pitch:
    channel: Pitch Rate
    unit: deg/s
    sign: -1
    location: {x_m: 0.0, y_m: 0.0}
  gyro_roll:
    channel: Roll Rate
    unit: deg/s
    sign: 1
    location: {x_m: 0.0, y_m: 0.0}
  gyro_yaw:
    channel: Yaw Rate
    unit: deg/s
    sign: 1
    location: {x_m: 0.0, y_m: 0.0}
