# Rig file for the rig iterate tests: the default actuators (wheelpan servo 40 Hz, damping 0.7, velocity
# feed-forward; stroke +-50 mm, 1 m/s, 150 m/s^2) played through a 250 ms command jitter buffer, and sensor
# imperfections (white noise, offsets, a 1 % damper gain error and a 2 ms damper-pot latency), so targets and
# iterations both carry irreproducible noise. Watchdogs are relaxed (0.5 s commands, 1 s heartbeat) for a
# loaded 2-core test machine.
# Why the buffer: without it (command_buffer_s 0, the default) the car follows each command frame as it
# arrives, so bus and scheduling jitter on a loaded machine is played back as drive error (measured here:
# 6-8 % RMS deviation of the wheelpan feedback from the commanded drive through the servo, peaks of 20 %),
# different in every run, which no iteration can remove.
rig:
  wheelpan: {bandwidth_hz: 40.0, damping: 0.7}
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
