# MAP for logs of the example FSAE DAQ (dbc/fsae_daq.dbc) as candump / ASC / BLF / TRC files:
#   rig import tests/data/fsae_hammer.log --dbc dbc/fsae_daq.dbc --map configs/maps/fsae_daq.yaml -o hammer.mcap
# Channels are DBC "Message.Signal". SI value = sign * (raw - offset) * unit factor (rig/io/mapping.py).
# Sensor conventions (DBC comments): accelerometers include gravity (offset = the 1 g they read at rest),
# front upright accelerometers are mounted z down (sign -1), the IMU uses ISO axes (PitchRate positive
# nose DOWN, so sign -1 for gyro_pitch, which is nose-up positive), rear damper pots are mounted reversed
# (sign -1) and every pot reads an absolute stroke (offset = the static reading: 30 mm front, 70 mm rear).
# Locations: CG origin, x forward, y left (m); the chassis accelerometer points become the attached
# car's sensor points (heave/pitch/roll transforms).
description: FSAE car DAQ, dbc/fsae_daq.dbc
rate_hz: 500
car: ../cars/fsae.yaml
channels:
  acc_unsprung_fl:
    channel: Unsprung_Accel.UnsprungAccFL
    unit: g
    sign: -1
    offset: -1.0
    location: {x_m: 0.811, y_m: 0.61}
  acc_sprung_fl:
    channel: Chassis_Accel.ChassisAccFL
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: 0.811, y_m: 0.61}
  damper_fl:
    channel: Damper_Pots.DamperPotFL
    unit: mm
    sign: 1
    offset: 30.0
    location: {x_m: 0.811, y_m: 0.61}
  acc_unsprung_fr:
    channel: Unsprung_Accel.UnsprungAccFR
    unit: g
    sign: -1
    offset: -1.0
    location: {x_m: 0.811, y_m: -0.61}
  acc_sprung_fr:
    channel: Chassis_Accel.ChassisAccFR
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: 0.811, y_m: -0.61}
  damper_fr:
    channel: Damper_Pots.DamperPotFR
    unit: mm
    sign: 1
    offset: 30.0
    location: {x_m: 0.811, y_m: -0.61}
  acc_unsprung_rl:
    channel: Unsprung_Accel.UnsprungAccRL
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: -0.719, y_m: 0.6}
  acc_sprung_rl:
    channel: Chassis_Accel.ChassisAccRL
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: -0.719, y_m: 0.6}
  damper_rl:
    channel: Damper_Pots.DamperPotRL
    unit: mm
    sign: -1
    offset: 70.0
    location: {x_m: -0.719, y_m: 0.6}
  acc_unsprung_rr:
    channel: Unsprung_Accel.UnsprungAccRR
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: -0.719, y_m: -0.6}
  acc_sprung_rr:
    channel: Chassis_Accel.ChassisAccRR
    unit: g
    sign: 1
    offset: 1.0
    location: {x_m: -0.719, y_m: -0.6}
  damper_rr:
    channel: Damper_Pots.DamperPotRR
    unit: mm
    sign: -1
    offset: 70.0
    location: {x_m: -0.719, y_m: -0.6}
  gyro_pitch:
    channel: IMU_Rates.PitchRate
    unit: deg/s
    sign: -1
    location: {x_m: 0.0, y_m: 0.0}
  gyro_roll:
    channel: IMU_Rates.RollRate
    unit: deg/s
    sign: 1
    location: {x_m: 0.0, y_m: 0.0}
  gyro_yaw:
    channel: IMU_Rates.YawRate
    unit: deg/s
    sign: 1
    location: {x_m: 0.0, y_m: 0.0}
