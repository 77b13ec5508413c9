"""rig: a virtual seven-post rig service over CAN.

Layout: ``rig.model`` (physics), ``rig.can`` (DBC codec and bus transports), ``rig.car``,
``rig.controller`` and ``rig.daq`` (the three processes), ``rig.analysis`` (offline FRF and modal
tools) and ``rig.cli`` (a thin command-line layer over all of them). SI units everywhere inside.
"""

__version__ = "0.1.0"
