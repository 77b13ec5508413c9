# Rig file for the rig iterate "unreachable target" test: configs/tests/iterate_rig.yaml with the wheelpan
# stroke cut to +-5 mm, less than a target made on the normal rig needs (its drive peaks near 8 mm).
rig:
  wheelpan: {bandwidth_hz: 40.0, damping: 0.7, stroke_m: 0.005}
  command_buffer_s: 0.25
  watchdog_s: 0.5
  heartbeat_timeout_s: 1.0
daq:
  seed: 7
  sensors:
    damper: {noise_sd: 2.0e-5, offset: 1.0e-3, gain: 1.01, latency_s: 0.002}
    acc_sprung: {noise_sd: 0.02}
    acc_unsprung: {noise_sd: 0.1}
    load: {noise_sd: 2.0}
    wheelpan: {noise_sd: 5.0e-6}
