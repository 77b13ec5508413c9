"""Tyre force models for the double-track vehicle (issue 9; seed 000, Background and Fig 1).

Sign conventions (ISO-like, shared with the vehicle model; SI units, angles in rad)
-------------------------------------------------------------------------------
Tyre axes: x forward along the wheel heading, y to the wheel's left, z up.

* slip angle ``alpha = atan2(v_y_wheel, |v_x_wheel|)``: positive when the contact patch moves to the left of
  where the wheel points.
* lateral force ``Fy = -C_alpha * alpha`` for small ``alpha``: the force opposes the slip (``C_alpha > 0``).
* slip ratio ``kappa = (omega * R - v_x) / |v_x|``: positive when driving (wheel faster than the ground).
* longitudinal force ``Fx = +C_kappa * kappa`` for small ``kappa``: positive forward when driving.
* camber (inclination) ``gamma``: positive when the top of the wheel leans toward the tyre's +y (left); a
  positive camber-thrust coefficient then pushes toward +y.
* vertical load ``fz_n`` positive in compression; ``fz_n <= 0`` (lift-off) gives ``Fx = Fy = 0``.

Every ``forces`` call broadcasts its arguments (numpy arrays of any matching shape); all-scalar arguments
take a pure-``math`` path and return Python floats, which is several times faster for the per-wheel calls of
a 1 kHz vehicle loop. Both paths run the same formula code (:func:`_pure_lateral` etc. with a math or numpy
function namespace).

Models
------
* :class:`LinearTire`: forces proportional to slip and to load, optional friction-circle saturation.
* :class:`PacejkaTire`: the Magic Formula in the MF-5.2 parameterisation (H. B. Pacejka, *Tyre and Vehicle
  Dynamics*, 2nd ed., Butterworth-Heinemann 2006, Section 4.3.2, eqs. (4.E9)-(4.E30) for pure slip and
  (4.E50)-(4.E67) for combined slip; coefficient names as in the book and MF-Tyre ``.tir`` files, lower case,
  all scaling factors lambda = 1). Combined slip uses the MF cosine weighting functions ``G_xa``/``G_yk``.
  Because our ``alpha`` has the opposite sign to the book's (tan alpha_book = -v_cy/|v_cx|), the formula is
  evaluated at ``alpha_mf = -alpha``; ``pky1`` is therefore the positive magnitude (ISO ``.tir`` files list a
  negative PKY1).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Protocol, runtime_checkable

import numpy as np
import yaml

from rig.errors import ConfigError

ArrayLike = float | np.ndarray

_MATH = SimpleNamespace(
    sin=math.sin,
    cos=math.cos,
    atan=math.atan,
    exp=math.exp,
    abs=abs,
    minimum=min,
    sign=lambda x: (x > 0) - (x < 0),
)
_NUMPY = SimpleNamespace(
    sin=np.sin, cos=np.cos, atan=np.arctan, exp=np.exp, abs=np.abs, minimum=np.minimum, sign=np.sign
)


@runtime_checkable
class Tire(Protocol):
    """What the vehicle model needs from a tyre (sign conventions in the module docstring)."""

    def forces(
        self, slip_angle_rad: ArrayLike, slip_ratio: ArrayLike, fz_n: ArrayLike, camber_rad: ArrayLike = 0.0
    ) -> tuple[ArrayLike, ArrayLike]:
        """``(Fx, Fy)`` in N for the given slips, load and camber (broadcast together)."""
        ...

    def cornering_stiffness_n_per_rad(self, fz_n: ArrayLike) -> ArrayLike:
        """Small-slip slope ``-dFy/dalpha`` at ``alpha = kappa = gamma = 0`` (N/rad, positive)."""
        ...

    def longitudinal_stiffness_n(self, fz_n: ArrayLike) -> ArrayLike:
        """Small-slip slope ``dFx/dkappa`` at ``alpha = kappa = gamma = 0`` (N per unit slip ratio)."""
        ...


def _all_scalar(*values: Any) -> bool:
    return all(isinstance(v, int | float) for v in values)


def _load(fz_n: ArrayLike) -> ArrayLike:
    """``max(Fz, 0)``: a Python float for a scalar, an array otherwise."""
    return max(fz_n, 0.0) if _all_scalar(fz_n) else np.maximum(fz_n, 0.0)


@dataclasses.dataclass(frozen=True)
class LinearTire:
    """Linear tyre with explicit load sensitivity: stiffness per unit load.

    ``Fy = -c_alpha_n_per_rad_per_n * Fz * alpha`` and ``Fx = c_kappa_per_n * Fz * kappa``. With ``mu`` set,
    the resultant is limited to the friction circle ``|F| <= mu * Fz`` by scaling both components by the same
    factor (direction kept). Without ``mu`` the forces are unbounded (small-slip analyses only).
    """

    c_alpha_n_per_rad_per_n: float
    c_kappa_per_n: float
    mu: float | None = None

    def __post_init__(self) -> None:
        for name in ("c_alpha_n_per_rad_per_n", "c_kappa_per_n", "mu"):
            value = getattr(self, name)
            if value is None and name == "mu":
                continue
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"LinearTire: {name}: must be a finite number > 0, got {value!r}")

    def forces(
        self, slip_angle_rad: ArrayLike, slip_ratio: ArrayLike, fz_n: ArrayLike, camber_rad: ArrayLike = 0.0
    ) -> tuple[ArrayLike, ArrayLike]:
        """``(Fx, Fy)`` in N; camber is ignored."""
        if _all_scalar(slip_angle_rad, slip_ratio, fz_n):
            if fz_n <= 0:
                return 0.0, 0.0
            fx = self.c_kappa_per_n * fz_n * slip_ratio
            fy = -self.c_alpha_n_per_rad_per_n * fz_n * slip_angle_rad
            if self.mu is not None:
                f = math.hypot(fx, fy)
                limit = self.mu * fz_n
                if f > limit:
                    fx, fy = fx * limit / f, fy * limit / f
            return float(fx), float(fy)
        alpha, kappa, fz = np.broadcast_arrays(
            np.asarray(slip_angle_rad, float), np.asarray(slip_ratio, float), np.asarray(fz_n, float)
        )
        load = np.maximum(fz, 0.0)
        fx = self.c_kappa_per_n * load * kappa
        fy = -self.c_alpha_n_per_rad_per_n * load * alpha
        if self.mu is not None:
            f = np.hypot(fx, fy)
            limit = self.mu * load
            scale = np.where(f > limit, limit / np.where(f > 0, f, 1.0), 1.0)
            fx, fy = fx * scale, fy * scale
        return fx, fy

    def cornering_stiffness_n_per_rad(self, fz_n: ArrayLike) -> ArrayLike:
        """``c_alpha_n_per_rad_per_n * max(Fz, 0)``."""
        return self.c_alpha_n_per_rad_per_n * _load(fz_n)

    def longitudinal_stiffness_n(self, fz_n: ArrayLike) -> ArrayLike:
        """``c_kappa_per_n * max(Fz, 0)``."""
        return self.c_kappa_per_n * _load(fz_n)


# --- Magic Formula coefficient sets (MF-5.2 names, Pacejka 2006 Section 4.3.2) ---------------------------


@dataclasses.dataclass(frozen=True)
class MFLateral:
    """Pure side slip, eqs. (4.E19)-(4.E30). ``pcy1`` shape, ``pdy*`` peak friction, ``pey*`` curvature,
    ``pky*`` cornering stiffness, ``phy*`` horizontal and ``pvy*`` vertical shifts (``*3``/``*4``: camber)."""

    pcy1: float
    pdy1: float
    pky1: float
    pky2: float
    pdy2: float = 0.0
    pdy3: float = 0.0
    pey1: float = 0.0
    pey2: float = 0.0
    pey3: float = 0.0
    pey4: float = 0.0
    pky3: float = 0.0
    phy1: float = 0.0
    phy2: float = 0.0
    phy3: float = 0.0
    pvy1: float = 0.0
    pvy2: float = 0.0
    pvy3: float = 0.0
    pvy4: float = 0.0


@dataclasses.dataclass(frozen=True)
class MFLongitudinal:
    """Pure longitudinal slip, eqs. (4.E9)-(4.E18)."""

    pcx1: float
    pdx1: float
    pkx1: float
    pdx2: float = 0.0
    pdx3: float = 0.0
    pex1: float = 0.0
    pex2: float = 0.0
    pex3: float = 0.0
    pex4: float = 0.0
    pkx2: float = 0.0
    pkx3: float = 0.0
    phx1: float = 0.0
    phx2: float = 0.0
    pvx1: float = 0.0
    pvx2: float = 0.0


@dataclasses.dataclass(frozen=True)
class MFCombined:
    """Combined slip by cosine weighting functions, eqs. (4.E50)-(4.E67):

    ``G_xa = cos(C_xa atan(B_xa a_s - E_xa (B_xa a_s - atan(B_xa a_s)))) / (same at a_s = S_Hxa)``, with
    ``B_xa = rbx1 cos(atan(rbx2 kappa))``, ``a_s = alpha + S_Hxa``, ``S_Hxa = rhx1``, ``C_xa = rcx1``,
    ``E_xa = rex1 + rex2 dfz``; ``Fx = G_xa Fx0``. Likewise ``G_yk`` with ``B_yk = rby1 cos(atan(rby2 (alpha -
    rby3)))``, ``kappa_s = kappa + S_Hyk``; ``Fy = G_yk Fy0 + S_Vyk`` (kappa-induced side force ``S_Vyk``,
    ``rvy1..6``). Side slip reduces Fx and longitudinal slip reduces Fy, both symmetric in the other slip.
    """

    rbx1: float
    rbx2: float
    rby1: float
    rby2: float
    rcx1: float = 1.0
    rcy1: float = 1.0
    rex1: float = 0.0
    rex2: float = 0.0
    rey1: float = 0.0
    rey2: float = 0.0
    rby3: float = 0.0
    rhx1: float = 0.0
    rhy1: float = 0.0
    rhy2: float = 0.0
    rvy1: float = 0.0
    rvy2: float = 0.0
    rvy3: float = 0.0
    rvy4: float = 0.0
    rvy5: float = 0.0
    rvy6: float = 0.0


def _magic(xp: Any, x: Any, b: Any, c: Any, d: Any, e: Any) -> Any:
    """``D sin(C atan(B x - E (B x - atan(B x))))`` (Pacejka 2006 eq. 4.49)."""
    bx = b * x
    return d * xp.sin(c * xp.atan(bx - e * (bx - xp.atan(bx))))


def _pure_lateral(xp: Any, p: MFLateral, fz0: float, alpha_mf: Any, fz: Any, gamma: Any) -> tuple[Any, Any]:
    """``(Fy0, mu_y)`` in the book's sign convention, eqs. (4.E19)-(4.E30)."""
    dfz = (fz - fz0) / fz0
    shy = p.phy1 + p.phy2 * dfz + p.phy3 * gamma
    ay = alpha_mf + shy
    mu_y = (p.pdy1 + p.pdy2 * dfz) * (1.0 - p.pdy3 * gamma * gamma)
    dy = mu_y * fz
    ey = xp.minimum((p.pey1 + p.pey2 * dfz) * (1.0 - (p.pey3 + p.pey4 * gamma) * xp.sign(ay)), 1.0)
    kya = p.pky1 * fz0 * xp.sin(2.0 * xp.atan(fz / (p.pky2 * fz0))) * (1.0 - p.pky3 * xp.abs(gamma))
    by = kya / (p.pcy1 * dy)
    svy = fz * (p.pvy1 + p.pvy2 * dfz + (p.pvy3 + p.pvy4 * dfz) * gamma)
    return _magic(xp, ay, by, p.pcy1, dy, ey) + svy, mu_y


def _pure_longitudinal(xp: Any, p: MFLongitudinal, fz0: float, kappa: Any, fz: Any, gamma: Any) -> Any:
    """``Fx0``, eqs. (4.E9)-(4.E18)."""
    dfz = (fz - fz0) / fz0
    kx = kappa + p.phx1 + p.phx2 * dfz
    dx = (p.pdx1 + p.pdx2 * dfz) * (1.0 - p.pdx3 * gamma * gamma) * fz
    ex = xp.minimum((p.pex1 + p.pex2 * dfz + p.pex3 * dfz * dfz) * (1.0 - p.pex4 * xp.sign(kx)), 1.0)
    kxk = fz * (p.pkx1 + p.pkx2 * dfz) * xp.exp(p.pkx3 * dfz)
    bx = kxk / (p.pcx1 * dx)
    return _magic(xp, kx, bx, p.pcx1, dx, ex) + fz * (p.pvx1 + p.pvx2 * dfz)


def _weight(xp: Any, x: Any, shift: Any, b: Any, c: float, e: Any) -> Any:
    """Cosine weighting ``G = cos(C atan(B x - E(B x - atan(B x)))) / (same at x = shift)`` (4.E55/4.E63)."""

    def w(s: Any) -> Any:
        bs = b * s
        return xp.cos(c * xp.atan(bs - e * (bs - xp.atan(bs))))

    return w(x) / w(shift)


def _combined(
    xp: Any, tire: PacejkaTire, alpha_mf: Any, kappa: Any, fz: Any, gamma: Any
) -> tuple[Any, Any]:
    """``(Fx, Fy)`` in the book's sign convention for positive ``fz``."""
    fz0 = tire.fz0_n
    fy0, mu_y = _pure_lateral(xp, tire.lateral, fz0, alpha_mf, fz, gamma)
    if tire.longitudinal is None:
        return 0.0 * fy0, fy0
    fx0 = _pure_longitudinal(xp, tire.longitudinal, fz0, kappa, fz, gamma)
    r = tire.combined
    dfz = (fz - fz0) / fz0
    bxa = r.rbx1 * xp.cos(xp.atan(r.rbx2 * kappa))
    gxa = _weight(xp, alpha_mf + r.rhx1, r.rhx1, bxa, r.rcx1, r.rex1 + r.rex2 * dfz)
    byk = r.rby1 * xp.cos(xp.atan(r.rby2 * (alpha_mf - r.rby3)))
    shyk = r.rhy1 + r.rhy2 * dfz
    gyk = _weight(xp, kappa + shyk, shyk, byk, r.rcy1, r.rey1 + r.rey2 * dfz)
    dvyk = mu_y * fz * (r.rvy1 + r.rvy2 * dfz + r.rvy3 * gamma) * xp.cos(xp.atan(r.rvy4 * alpha_mf))
    svyk = dvyk * xp.sin(r.rvy5 * xp.atan(r.rvy6 * kappa))
    return gxa * fx0, gyk * fy0 + svyk


@dataclasses.dataclass(frozen=True)
class PacejkaTire:
    """Magic Formula tyre (MF-5.2, Pacejka 2006 Section 4.3.2) with load sensitivity through
    ``dfz = (Fz - fz0_n) / fz0_n``:

    ``Fy0 = D_y sin(C_y atan(B_y a_y - E_y (B_y a_y - atan(B_y a_y)))) + S_Vy`` with ``C_y = pcy1``,
    ``D_y = mu_y Fz``, ``mu_y = (pdy1 + pdy2 dfz)(1 - pdy3 gamma^2)``, ``B_y C_y D_y = K_ya = pky1 fz0 sin(2
    atan(Fz / (pky2 fz0))) (1 - pky3 |gamma|)``, ``E_y = (pey1 + pey2 dfz)(1 - (pey3 + pey4 gamma) sgn a_y)
    <= 1``, ``a_y = alpha_mf + S_Hy``, ``S_Hy = phy1 + phy2 dfz + phy3 gamma``, ``S_Vy = Fz (pvy1 + pvy2 dfz +
    (pvy3 + pvy4 dfz) gamma)``. Longitudinal likewise (``K_xk = Fz (pkx1 + pkx2 dfz) exp(pkx3 dfz)``);
    combined slip by the cosine weighting functions of :class:`MFCombined`.

    ``longitudinal=None`` (a lateral-only fit) gives ``Fx = 0`` and no combined-slip reduction of Fy.
    """

    fz0_n: float
    lateral: MFLateral
    longitudinal: MFLongitudinal | None = None
    combined: MFCombined | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if self.longitudinal is not None and self.combined is None:
            raise ConfigError(f"PacejkaTire {self.name!r}: combined: required when longitudinal is given")

    def forces(
        self, slip_angle_rad: ArrayLike, slip_ratio: ArrayLike, fz_n: ArrayLike, camber_rad: ArrayLike = 0.0
    ) -> tuple[ArrayLike, ArrayLike]:
        """``(Fx, Fy)`` in N (conventions in the module docstring); zero where ``fz_n <= 0``."""
        if _all_scalar(slip_angle_rad, slip_ratio, fz_n, camber_rad):
            if fz_n <= 0:
                return 0.0, 0.0
            fx, fy = _combined(_MATH, self, -slip_angle_rad, slip_ratio, fz_n, camber_rad)
            return float(fx), float(fy)
        alpha, kappa, fz, gamma = np.broadcast_arrays(
            *(np.asarray(v, float) for v in (slip_angle_rad, slip_ratio, fz_n, camber_rad))
        )
        on = fz > 0
        fx, fy = _combined(_NUMPY, self, -alpha, kappa, np.where(on, fz, self.fz0_n), gamma)
        return np.where(on, fx, 0.0), np.where(on, fy, 0.0)

    def cornering_stiffness_n_per_rad(self, fz_n: ArrayLike) -> ArrayLike:
        """``K_ya = pky1 fz0 sin(2 atan(Fz / (pky2 fz0)))`` at zero camber (eq. 4.E25), 0 for ``Fz <= 0``."""
        p = self.lateral
        fz = np.maximum(np.asarray(fz_n, float), 0.0)
        k = p.pky1 * self.fz0_n * np.sin(2.0 * np.arctan(fz / (p.pky2 * self.fz0_n)))
        return float(k) if _all_scalar(fz_n) else k

    def longitudinal_stiffness_n(self, fz_n: ArrayLike) -> ArrayLike:
        """``K_xk = Fz (pkx1 + pkx2 dfz) exp(pkx3 dfz)`` (eq. 4.E15), 0 for ``Fz <= 0`` or no longitudinal."""
        fz = np.maximum(np.asarray(fz_n, float), 0.0)
        p = self.longitudinal
        if p is None:
            k = 0.0 * fz
        else:
            dfz = (fz - self.fz0_n) / self.fz0_n
            k = fz * (p.pkx1 + p.pkx2 * dfz) * np.exp(p.pkx3 * dfz)
        return float(k) if _all_scalar(fz_n) else k

    def peak_mu_y(self, fz_n: ArrayLike) -> ArrayLike:
        """Peak lateral friction ``mu_y = D_y / Fz`` at zero camber (eq. 4.E23)."""
        dfz = (np.asarray(fz_n, float) - self.fz0_n) / self.fz0_n
        mu = self.lateral.pdy1 + self.lateral.pdy2 * dfz
        return float(mu) if _all_scalar(fz_n) else mu

    def to_mapping(self) -> dict[str, Any]:
        """Plain mapping in the YAML layout :func:`load_tire` reads (coefficients at default omitted)."""
        out: dict[str, Any] = {}
        if self.name:
            out["name"] = self.name
        out["fz0_n"] = float(self.fz0_n)
        for section in ("lateral", "longitudinal", "combined"):
            coeffs = getattr(self, section)
            if coeffs is None:
                continue
            values = {}
            for f in dataclasses.fields(coeffs):
                value = float(getattr(coeffs, f.name))
                if f.default is dataclasses.MISSING or value != f.default:
                    values[f.name] = value
            out[section] = values
        return out


# --- YAML loading and validation ----------------------------------------------------------------------

_SECTIONS: dict[str, type] = {"lateral": MFLateral, "longitudinal": MFLongitudinal, "combined": MFCombined}
_TOP_KEYS = ("name", "fz0_n", "lateral", "longitudinal", "combined")
_POSITIVE = ("pdy1", "pky1", "pky2", "pdx1", "pkx1")
_SHAPE = ("pcy1", "pcx1", "rcx1", "rcy1")
_CURVATURE = ("pey1", "pex1")
_MU_CHECK_DFZ = (-1.0, 3.0)


def _fail(source: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{source}: {key}: {message}")


def _number(source: str, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(source, key, f"expected a number, got {type(value).__name__} {value!r}")
    if not math.isfinite(value):
        raise _fail(source, key, f"expected a finite number, got {value!r}")
    return float(value)


def _check_keys(source: str, section: str, raw: Mapping[str, Any], allowed: tuple[str, ...]) -> None:
    for name in raw:
        if name not in allowed:
            raise _fail(source, f"{section}{name}", f"unknown key; valid keys: {', '.join(allowed)}")


def _section(source: str, name: str, raw: Any) -> Any:
    cls = _SECTIONS[name]
    if not isinstance(raw, Mapping):
        raise _fail(source, name, f"expected a mapping, got {type(raw).__name__} {raw!r}")
    fields = dataclasses.fields(cls)
    _check_keys(source, f"{name}.", raw, tuple(f.name for f in fields))
    values: dict[str, float] = {}
    for f in fields:
        key = f"{name}.{f.name}"
        if f.name not in raw:
            if f.default is dataclasses.MISSING:
                raise _fail(source, key, "missing required coefficient")
            continue
        x = _number(source, key, raw[f.name])
        if f.name in _POSITIVE and x <= 0:
            raise _fail(source, key, f"must be > 0 (peak friction / stiffness), got {x!r}")
        if f.name in _SHAPE and not 0.0 < x <= 2.0:
            raise _fail(source, key, f"shape factor C must be in (0, 2], got {x!r}")
        if f.name in _CURVATURE and x > 1.0:
            raise _fail(source, key, f"curvature factor E must be <= 1, got {x!r}")
        values[f.name] = x
    coeffs = cls(**values)
    for lo_hi in _MU_CHECK_DFZ:
        for mu_key, slope_key in (("pdy1", "pdy2"), ("pdx1", "pdx2")):
            if hasattr(coeffs, mu_key):
                mu = getattr(coeffs, mu_key) + getattr(coeffs, slope_key) * lo_hi
                if mu <= 0:
                    raise _fail(
                        source,
                        f"{name}.{slope_key}",
                        f"peak friction {mu_key} + {slope_key} * dfz must stay > 0 for loads up to "
                        f"4 x fz0_n, "
                        f"got {mu:.4g} at dfz = {lo_hi:g}",
                    )
    return coeffs


def tire_from_mapping(raw: Any, source: str = "<memory>") -> PacejkaTire:
    """Validate a tyre mapping (layout of :meth:`PacejkaTire.to_mapping`); one-line ``FILE: key`` errors."""
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{source}: expected a mapping of tyre coefficients, got {type(raw).__name__}")
    _check_keys(source, "", raw, _TOP_KEYS)
    for key in ("fz0_n", "lateral"):
        if key not in raw:
            raise _fail(source, key, "missing required key")
    fz0 = _number(source, "fz0_n", raw["fz0_n"])
    if fz0 <= 0:
        raise _fail(source, "fz0_n", f"nominal load must be > 0 N, got {fz0!r}")
    name = raw.get("name", "")
    if not isinstance(name, str):
        raise _fail(source, "name", f"expected a string, got {type(name).__name__} {name!r}")
    sections = {k: _section(source, k, raw[k]) for k in ("lateral", "longitudinal", "combined") if k in raw}
    if "longitudinal" in sections and "combined" not in sections:
        raise _fail(source, "combined", "required when a longitudinal section is given")
    if "combined" in sections and "longitudinal" not in sections:
        raise _fail(source, "combined", "given without a longitudinal section")
    return PacejkaTire(fz0_n=fz0, name=name, **sections)


def read_yaml(path: str | Path, *, what: str) -> Any:
    """Parsed YAML of ``path``; one-line ConfigError ``cannot read {what}`` or ``malformed YAML: line ...``"""
    p = str(path)
    try:
        text = Path(path).read_text()
    except OSError as err:
        raise ConfigError(f"{p}: cannot read {what}: {err.strerror or err}") from err
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1} column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{p}: malformed YAML: {where}{problem}") from err


def load_tire(path: str | Path) -> PacejkaTire:
    """Read and validate a Magic Formula coefficient YAML file (e.g. ``configs/tires/fsae_10in.yaml``)."""
    tire = tire_from_mapping(read_yaml(path, what="tyre file"), str(path))
    return tire if tire.name else dataclasses.replace(tire, name=Path(path).stem)


def save_tire(tire: PacejkaTire, path: str | Path, *, header: str = "") -> None:
    """Write ``tire`` as YAML that :func:`load_tire` reads back; ``header`` lines become ``#`` comments."""
    comment = "".join(f"# {line}\n" for line in header.splitlines())
    Path(path).write_text(comment + yaml.safe_dump(tire.to_mapping(), sort_keys=False))
