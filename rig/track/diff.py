"""Open, locked and limited-slip differentials (issue 9; seed 000, Background and Fig 2).

Conventions: ``drive_torque_n_m`` is the total torque the differential delivers to the two half-shafts
(``T_left + T_right``; positive = driving, negative = coasting / engine braking). ``locking_torque_n_m`` is
the left-minus-right torque difference ``T_left - T_right`` that the vehicle model computes is needed to keep
both wheel speeds equal (from the wheel inertias and the tyre forces). The outputs are
``T_left = (T + dT) / 2`` and ``T_right = (T - dT) / 2`` with the transferred difference ``dT``:

* ``open``: ``dT = 0`` (equal split), never locked.
* ``locked`` (spool): ``dT = locking`` always, always locked.
* ``lsd`` (seed 000: "locked at the same speed until the ratio of external differential torque to driven
  torque reaches a threshold"): the clutch pack can carry a torque difference up to the capacity

      ``C = preload + (TBR - 1) / (TBR + 1) * |T|``,

  so the torque bias ratio ``T_high / T_low`` cannot exceed ``TBR`` (with zero preload, ``(T + C)/(T - C) =
  TBR``). While ``|locking| <= C`` the diff stays locked and transfers exactly ``dT = locking`` (the
  wheel speeds stay equal); above it the clutches slip and transfer ``dT = C * sign(locking)``: the split
  sits exactly on the bias line and the wheels turn at different speeds. The threshold on the
  external-torque ratio ``|dT| / |T|`` is therefore ``(TBR - 1) / (TBR + 1)`` (plus ``preload / |T|``). One
  ``bias_ratio`` serves drive and coast (a symmetric ramp).

Each kind is a class registered in :data:`DIFFERENTIALS` by its ``kind`` (:class:`OpenDifferential`,
:class:`LockedDifferential`, :class:`LimitedSlipDifferential`) over the base :class:`Differential`; a car
YAML names one in ``driveline.differential`` (:func:`differential_from_mapping`). All functions broadcast
over numpy arrays; all-scalar arguments return Python floats and a bool.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rig.core.registry import Registry
from rig.core.schema import REQUIRED, Param
from rig.errors import ConfigError

ArrayLike = float | np.ndarray


def _number_problem(param: Param, value: Any) -> str | None:
    """What is wrong with ``value`` for a differential parameter (None when it is valid)."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return f"expected a finite number, got {value!r}"
    return f"must be >= {param.min:g}, got {value!r}" if param.min is not None and value < param.min else None


@dataclasses.dataclass(frozen=True)
class DiffSplit:
    """Wheel torques (N m) and whether the differential is locked (wheel speeds held equal)."""

    t_left_n_m: ArrayLike
    t_right_n_m: ArrayLike
    locked: bool | np.ndarray


@dataclasses.dataclass(frozen=True)
class BiasEnvelope:
    """The LSD operating envelope over a drive-torque axis (all arrays share its shape).

    ``capacity_n_m`` is the largest torque difference carried while locked, ``t_high_n_m``/``t_low_n_m``
    the wheel torques on the envelope edge (split at the bias ratio) and ``ratio`` = ``t_high / t_low`` there.
    """

    drive_torque_n_m: np.ndarray
    capacity_n_m: np.ndarray
    t_high_n_m: np.ndarray
    t_low_n_m: np.ndarray
    ratio: np.ndarray


class Differential:
    """Base of the differentials, in the manner of python-can's ``BusABC``: the base does the shared work
    (parameter checks, the clutch law below, ``T_left = (T + dT) / 2`` and ``T_right = (T - dT) / 2``,
    scalars and arrays); a kind is a frozen dataclass whose fields are its ``PARAMS``, registered in
    :data:`DIFFERENTIALS` by ``kind``, and overrides only what differs from the clutch law.

    The clutch law (module docstring): a torque difference up to the capacity
    ``C = preload_n_m + (TBR - 1) / (TBR + 1) |T|`` is carried locked (``dT = locking``), above it the
    clutches slip (``dT = C sign(locking)``). ``bias_ratio`` (TBR) and ``preload_n_m`` describe every
    kind: 1 and 0 for the open diff, inf and 0 for the locked one.
    """

    kind: ClassVar[str] = ""
    #: The kind's YAML parameters (``min``: the lower bound; ``default`` REQUIRED: a required key).
    PARAMS: ClassVar[dict[str, Param]] = {}
    bias_ratio: float
    preload_n_m: float

    def __post_init__(self) -> None:
        for name, param in self.PARAMS.items():
            problem = _number_problem(param, getattr(self, name))
            if problem:
                raise ConfigError(f"Differential: {name}: {problem}")

    @property
    def transfer_fraction(self) -> float:
        """``(TBR - 1) / (TBR + 1)``: the clutch capacity per unit drive torque (0 open, inf locked)."""
        if math.isinf(self.bias_ratio):
            return math.inf
        return (self.bias_ratio - 1.0) / (self.bias_ratio + 1.0)

    def capacity_n_m(self, drive_torque_n_m: ArrayLike) -> ArrayLike:
        """Largest ``|T_left - T_right|`` held locked: ``preload + f |T|`` (0 open, inf locked)."""
        return self.preload_n_m + self.transfer_fraction * np.abs(drive_torque_n_m)

    def transfer_floats(self, drive_torque_n_m: float, locking_torque_n_m: float) -> tuple[float, bool]:
        """The transferred difference ``dT`` and whether the diff is locked, for the drive torque ``T`` and
        the locking torque the vehicle needs (plain floats: the vehicle loop calls it every step)."""
        cap = self.preload_n_m + self.transfer_fraction * abs(drive_torque_n_m)
        locked = abs(locking_torque_n_m) <= cap
        return (locking_torque_n_m if locked else math.copysign(cap, locking_torque_n_m)), locked

    def transfer(
        self, drive_torque_n_m: np.ndarray, locking_torque_n_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`transfer_floats` over arrays of one shape: ``(dT, locked)``."""
        cap = self.capacity_n_m(drive_torque_n_m)
        locked = np.abs(locking_torque_n_m) <= cap
        return np.where(locked, locking_torque_n_m, np.copysign(cap, locking_torque_n_m)), locked

    def split_floats(self, drive_torque_n_m: float, locking_torque_n_m: float) -> tuple[float, float, bool]:
        """Scalar :meth:`split` as a plain ``(T_left, T_right, locked)`` tuple (the vehicle loop calls it)."""
        t = float(drive_torque_n_m)
        dt, locked = self.transfer_floats(t, float(locking_torque_n_m))
        return 0.5 * (t + dt), 0.5 * (t - dt), locked

    def split(self, drive_torque_n_m: ArrayLike, locking_torque_n_m: ArrayLike) -> DiffSplit:
        """Left/right torques for the total ``drive_torque_n_m`` and the required ``locking_torque_n_m``."""
        if isinstance(drive_torque_n_m, int | float) and isinstance(locking_torque_n_m, int | float):
            return DiffSplit(*self.split_floats(drive_torque_n_m, locking_torque_n_m))
        t, need = np.broadcast_arrays(
            np.asarray(drive_torque_n_m, float), np.asarray(locking_torque_n_m, float)
        )
        dt, locked = self.transfer(t, need)
        return DiffSplit(0.5 * (t + dt), 0.5 * (t - dt), locked)


DIFFERENTIALS: Registry[type[Differential]] = Registry("differential kind", plural="kinds", key="kind")
"""The differential kinds by ``kind`` (``@DIFFERENTIALS.register`` on the class)."""


@DIFFERENTIALS.register
@dataclasses.dataclass(frozen=True)
class OpenDifferential(Differential):
    """Open differential: ``dT = 0`` (equal split), never locked (capacity 0, TBR 1)."""

    kind: ClassVar[str] = "open"
    bias_ratio: ClassVar[float] = 1.0
    preload_n_m: ClassVar[float] = 0.0

    def transfer_floats(self, drive_torque_n_m: float, locking_torque_n_m: float) -> tuple[float, bool]:
        return 0.0, False

    def transfer(
        self, drive_torque_n_m: np.ndarray, locking_torque_n_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros_like(drive_torque_n_m), np.zeros(drive_torque_n_m.shape, bool)


@DIFFERENTIALS.register
@dataclasses.dataclass(frozen=True)
class LockedDifferential(Differential):
    """Locked differential (spool): ``dT = locking`` always, always locked (capacity inf, TBR inf)."""

    kind: ClassVar[str] = "locked"
    bias_ratio: ClassVar[float] = math.inf
    preload_n_m: ClassVar[float] = 0.0

    def capacity_n_m(self, drive_torque_n_m: ArrayLike) -> ArrayLike:
        return math.inf + 0.0 * np.abs(drive_torque_n_m)

    def transfer_floats(self, drive_torque_n_m: float, locking_torque_n_m: float) -> tuple[float, bool]:
        return locking_torque_n_m, True


@DIFFERENTIALS.register
@dataclasses.dataclass(frozen=True)
class LimitedSlipDifferential(Differential):
    """Clutch-pack limited-slip differential (seed 000): the clutch law of :class:`Differential`."""

    kind: ClassVar[str] = "lsd"
    PARAMS: ClassVar[dict[str, Param]] = {
        "bias_ratio": Param(min=1.0, doc="torque bias ratio TBR"),
        "preload_n_m": Param(default=0.0, min=0.0, doc="clutch preload, N m"),
    }
    bias_ratio: float
    preload_n_m: float = 0.0


def bias_envelope(diff: Differential, drive_torque_n_m: ArrayLike) -> BiasEnvelope:
    """Envelope edge of ``diff`` at each drive torque: capacity, wheel torques at the edge and their ratio.

    For ``locked`` the capacity is infinite (ratio inf); for ``open`` it is zero (ratio 1).
    """
    t = np.asarray(drive_torque_n_m, float)
    cap = np.asarray(diff.capacity_n_m(t), float) * np.ones_like(t)
    with np.errstate(invalid="ignore", divide="ignore"):
        high = 0.5 * (np.abs(t) + cap)
        low = 0.5 * (np.abs(t) - cap)
        ratio = np.where(low > 0, high / np.where(low > 0, low, 1.0), np.inf)
        return BiasEnvelope(t, cap, np.sign(t) * high, np.sign(t) * low, ratio)


def plot_bias_diagram(
    diff: Differential, path: str | Path, *, max_drive_torque_n_m: float = 1000.0, n: int = 201
) -> Path:
    """Write the bias diagram of seed 000 Fig 2 (PNG) and return its path.

    Left panel: the wheel-torque plane ``T_left`` vs ``T_right`` for drive and coast. The diagonal is the
    open (equal) split; the shaded wedge between the bias lines ``T_high = TBR * T_low`` (shifted by the
    preload) is where the LSD stays locked; outside it the clutches slip and the split is held on the
    bias line.
    Right panel: torque difference ``|T_left - T_right|`` vs drive torque; locked below the capacity line
    ``preload + (TBR - 1)/(TBR + 1) |T|``, slipping (clutch torque = capacity) above it. With a preload the
    wedge has width ``preload`` at zero drive torque (one wheel may then be braked by the other).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.linspace(-max_drive_torque_n_m, max_drive_torque_n_m, n)
    env = bias_envelope(diff, t)
    cap = np.minimum(env.capacity_n_m, 2.0 * max_drive_torque_n_m)  # a locked diff: draw a finite wedge
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 5))
    left_edge, right_edge = 0.5 * (t + cap), 0.5 * (t - cap)
    ax1.fill(
        np.concatenate([left_edge, right_edge[::-1]]),
        np.concatenate([right_edge, left_edge[::-1]]),
        color="tab:blue",
        alpha=0.2,
        label="locked (clutches hold)",
    )
    ax1.plot(t / 2, t / 2, "k--", lw=1, label="open split")
    ax1.plot(left_edge, right_edge, "tab:blue", lw=2, label=f"bias line (TBR {diff.bias_ratio:g})")
    ax1.plot(right_edge, left_edge, "tab:blue", lw=2)
    ax1.set_xlabel("T_left (N m)")
    ax1.set_ylabel("T_right (N m)")
    ax1.set_aspect("equal")
    ax1.grid(True, alpha=0.3)
    ax1.legend(loc="upper left", fontsize=8)
    ax1.set_title("wheel torque plane")
    pos = t >= 0
    ax2.fill_between(t[pos], 0, cap[pos], color="tab:blue", alpha=0.2, label="locked")
    top = max(float(np.max(cap)) * 1.3, max_drive_torque_n_m)
    ax2.fill_between(t[pos], cap[pos], top, color="tab:red", alpha=0.15, label="slipping (dT = capacity)")
    ax2.plot(t[pos], cap[pos], "tab:blue", lw=2, label="capacity preload + (TBR-1)/(TBR+1) |T|")
    ax2.set_ylim(0.0, top)
    ax2.set_xlabel("drive torque T = T_left + T_right (N m); coast is the mirror image")
    ax2.set_ylabel("|T_left - T_right| (N m)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc="upper left", fontsize=8)
    ax2.set_title("external torque vs drive torque")
    fig.suptitle(
        f"{diff.kind} differential bias diagram (TBR {diff.bias_ratio:g}, preload {diff.preload_n_m:g} N m)"
    )
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def differential_from_mapping(raw: Any, source: str, *, key: str = "driveline.differential") -> Differential:
    """Validate a differential mapping ``{kind, <the kind's PARAMS>}`` (:data:`DIFFERENTIALS`) from a car
    YAML.

    ``source`` is the file name and ``key`` the path of the mapping inside it, both used in the one-line
    ConfigError (``car.yaml: driveline.differential.bias_ratio: must be >= 1, got 0.5``). A parameter of
    another kind is rejected (``bias_ratio`` for open/locked would have no effect).
    """
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{source}: {key}: expected a mapping, got {type(raw).__name__} {raw!r}")
    owners: dict[str, list[str]] = {}
    for kind_name, kind_cls in DIFFERENTIALS.items():
        for name in kind_cls.PARAMS:
            owners.setdefault(name, []).append(kind_name)
    for name in raw:
        if name != "kind" and name not in owners:
            raise ConfigError(
                f"{source}: {key}.{name}: unknown key; valid keys: {', '.join(('kind', *owners))}"
            )
    kind = raw.get("kind")
    if kind not in DIFFERENTIALS:
        raise ConfigError(f"{source}: {key}.kind: expected one of {', '.join(DIFFERENTIALS)}, got {kind!r}")
    cls = DIFFERENTIALS[kind]
    for name in raw:
        if name != "kind" and name not in cls.PARAMS:
            raise ConfigError(
                f"{source}: {key}.{name}: only valid for kind {' or '.join(owners[name])}, got kind {kind!r}"
            )
    values: dict[str, float] = {}
    for name, param in cls.PARAMS.items():
        if name not in raw:
            if param.default is REQUIRED:
                raise ConfigError(f"{source}: {key}.{name}: missing required key for kind {kind}")
            continue
        problem = _number_problem(param, raw[name])
        if problem:
            raise ConfigError(f"{source}: {key}.{name}: {problem}")
        values[name] = float(raw[name])
    return cls(**values)
