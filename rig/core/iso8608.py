"""ISO 8608:2016 road classes: the displacement PSD ``Gd(n) = Gd(n0) (n / n0) ** -w`` of each class at the
reference spatial frequency ``n0`` (cycles/m), waviness ``w``. Shared by the rig's random-road signal
(:mod:`rig.controller.signals`), the setup studies' road input (:mod:`rig.study.metrics`), the track's road
and the road analysis, with nothing heavy imported."""

ISO8608_GD_N0_M3 = {
    # ISO 8608:2016 Table 1, geometric mean of each class, Gd(n0) in 1e-6 m^3 at n0 = 0.1 cycles/m.
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}
ISO8608_N0_PER_M = 0.1
ISO8608_WAVINESS = 2.0
