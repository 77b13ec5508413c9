"""An independent truth simulator for rig's diagnosis (issue 15): a "real" car with hidden effects on a
seven-post rig or in the workshop, written as a team's DAQ would log it (CSV + MAP + nominal car YAML).

Shares no code with ``rig``: its own equations of motion (:mod:`truthsim.model`, Newton per body), its
own fixed-step RK4 integrator (:mod:`truthsim.integrate`), its own excitation (:mod:`truthsim.excitation`),
sensor model and CSV writer (:mod:`truthsim.daq`); it reads car YAML files with ``yaml`` itself
(:mod:`truthsim.car`). Hidden effects in physical units, with their value in rig's library terms:
:mod:`truthsim.effects`. One case end to end: :func:`truthsim.session.write_case`.
"""

from truthsim.car import CarTruth, half_car_mapping, quarter_car_mapping, read_car_yaml
from truthsim.daq import DaqTruth
from truthsim.excitation import DropTest, HammerTest, RigTest
from truthsim.model import Model
from truthsim.session import simulate_tests, write_case

__all__ = [
    "CarTruth",
    "DaqTruth",
    "DropTest",
    "HammerTest",
    "Model",
    "RigTest",
    "half_car_mapping",
    "quarter_car_mapping",
    "read_car_yaml",
    "simulate_tests",
    "write_case",
]
