"""The rig controller: test plans, excitation signals and the paced command streamer.

``rig.controller.signals`` holds the excitation generators (a registry by name),
``rig.controller.plans`` the test-plan schema, rendering and limit checks, and
``rig.controller.streamer`` the process that streams a rendered plan onto the bus.
"""
