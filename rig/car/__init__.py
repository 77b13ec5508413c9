"""The real-time car daemon: the ride model on the rig's servo-hydraulic actuators, on a CAN bus.

``rig.car.actuators`` (servo loops, the rig hardware spec), ``rig.car.pacing`` (absolute-deadline
loop with lateness statistics), ``rig.car.batch`` (one socket write per step on the bridge) and
``rig.car.daemon`` (supervisor and watchdog, command jitter buffer, physics, sensors, the loop).
"""
