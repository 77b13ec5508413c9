"""Vehicle ride models built from YAML car files: quarter car, bounce-pitch and roll half cars, 7-DoF car.

Coordinates and signs (seed 002 Appendix B, with its subscript typos fixed):

- Body axes from the sprung-mass CG: x forward, y left; z up positive for heave, unsprung and wheelpan
  displacements. All displacements are about static equilibrium.
- Pitch ``theta_p`` positive nose UP: the front body point moves ``z_s + a theta_p``,
  the rear ``z_s - b theta_p``.
- Roll ``theta_r`` positive LEFT side UP: a left point moves ``z_s + (t/2) theta_r``.
- Suspension and damper travel are compression positive (wheel moving up towards the body); damper values are
  at the damper (wheel travel x motion ratio); contact-patch loads are compression positive, about static.
- Actuator forces are positive pulling the body DOWN (downforce positive), N.

Appendix B as printed has these typos, fixed here: the pitch equation's rear terms carry ``+b`` (the rear
moment arm is ``-b``), the roll equation's right-side terms carry ``-t/2``, and the wheel equations use each
wheel's own mass, spring, damper and tyre (``m_frr``, ``c_trl`` ... read ``m_tfr``, ``c_rl``; ``tr`` in the
front-right equation reads ``tf``). The model is assembled element by element (:mod:`rig.model.elements`;
the optional elements a car YAML may list are in :mod:`rig.model.library`, named by :data:`ELEMENTS`), so
those equations are never typed in.

Main API: :func:`load_car`, :func:`build_model`, :class:`rig.model.simulate.Stepper`,
:func:`rig.model.simulate.simulate`, :func:`rig.model.modal.modes`, :func:`rig.model.frf.frf`.
"""

from rig.model.config import CarConfig, CornerConfig, Point, car_from_dict, car_to_dict, load_car, save_car
from rig.model.elements import ELEMENTS, ConnectionElement, Element, NonlinearElement
from rig.model.model import Model, build_model
from rig.model.statespace import StateSpace

__all__ = [
    "ELEMENTS",
    "CarConfig",
    "ConnectionElement",
    "CornerConfig",
    "Element",
    "Model",
    "NonlinearElement",
    "Point",
    "StateSpace",
    "build_model",
    "car_from_dict",
    "car_to_dict",
    "load_car",
    "save_car",
]
