"""Modal-only diagnosis of sessions without a known road input: car logs of hammer blows, drop tests and
bump runs (``rig import``), seed 000's experimental modal analysis (issue 7, "works on sessions imported
from car logs"; issue 15, every model kind).

No input channel means no FRF, so the comparison is between modal parameters and response ratios:

1. *model*: the model kind follows from the channels (rig.analysis.output_only.choose_kind: four wheels
   -> 7-DoF, two axles -> bounce-pitch half car, two sides -> roll plane, one corner -> quarter car), and
   so do the search bands and windows (rig.analysis.output_only.search_plan, from the nominal model's
   poles) and the session roles the model predicts (:func:`role_output`).
2. *measure*: rig.analysis.output_only.identify gives the poles that recur across ERA model orders
   (Juang & Pappa 1985): wheel-hop poles from hammer blows and from drops, body poles from the free
   responses after drops and road events, each with fn, zeta, their 1-sigma spreads and its
   contribution to every accelerometer. Response ratios of a pole (front/rear unsprung,
   sprung/unsprung, front/rear sprung) are ratios of its summed contributions over the roles a session
   has. One pole's contributions at two channels are ``C_a psi`` and ``C_b psi`` times the same modal
   amplitude, so the ratio is a property of the mode shape alone, whatever the blow, drop or road (the
   model gives it from its eigenvector, ``|C_a psi| / |C_b psi|``). Poles carrying less than
   ``MIN_WEIGHT`` of their identification's heaviest pole are left out (order-stable but too weak).
3. *pool*: the same mode measured again (another session, another test) is one mode: the poles of the
   identifications (session, source, band) are clustered (:func:`pool`; a pole joins the cluster within
   ``POOL_SIGMA`` in fn and zeta that holds nothing of its own identification, Hungarian assignment per
   identification), and a cluster's fn and zeta are the inverse-variance means of its repeats with the
   spread between them (:func:`pooled`).
4. *localise*: each pooled mode is assigned to a distinct model pole within ``TOL_HOP`` (wheel modes) or
   ``TOL_BODY`` (body modes) of its fn, minimising the summed squared normalised deltas (Hungarian
   assignment; a mode no pole explains costs its tolerance in fn, :func:`assign`). The normalised deltas
   ``(model - measured) / sigma`` per mode say where the nominal model is off; a measured mode without a
   nominal pole is a mode the model lacks (a split mode).
5. *hypothesise and fit*: every linear effect of the library (rig.diagnose.effects) that changes this
   model kind's poles (:func:`testable_effects`; damping ones included: the signed damper scale per axle
   and tyre damping move the measured damping ratios) is scanned over its bounds and fitted
   (scipy.optimize.least_squares, bounded, normalised) to the modal deltas, the assignment redone on the
   modified model's poles (which follows modes whose character changes, and lets a new DoF's mode, e.g.
   the chassis twist, explain a split mode). ``chi2 = sum r^2``, with the soft-L1 cost ``rho(r)``
   instead for the modes seen in one identification only (:func:`robust`: one such mode far off, e.g.
   an ERA blend of modes too damped to separate, cannot pick an effect alone; a mode repeated in other
   sessions or tests counts in full); effects are ranked by ``delta_BIC = chi2_0 - chi2 - k ln N``
   (Schwarz 1978), a winner needs ``BIC_MIN``; the winner is added, all added
   effects are re-fitted jointly, and the loop repeats until nothing passes, the plain chi2 ``sum r^2``
   is within the noise (:func:`noise_floor`, the ``NOISE_LEVEL`` quantile of the chi2 distribution with
   N degrees of freedom) or ``max_effects`` are named.
6. *verdict*: the named effects and the modes whose deltas remain beyond ``UNEXPLAINED_SIGMA`` (or,
   with chi2 above the noise floor, the worst mode; :func:`unexplained`): the verdict never says "no
   significant missing effect" over such residuals.

Sigmas: the ERA spread (over model orders and the leave-one-event-out jackknife) combined with floors
for what the spread does not see: ``FN_FLOOR_REL`` of fn and ``ZETA_FLOOR_REL`` (per source) of zeta
plus ``ZETA_FLOOR_ABS`` (the identification's bias on the shipped sample logs, which the nominal model
generated: up to 1.7 % in fn, 1 % in the hammer log's zetas and 25 % in the bump log's light roll zeta,
forced by the road roughness), ``RATIO_SIGMA`` in log ratio. Pooling divides the statistical part by
sqrt(repeats), never the floors (a bias does not average out). Checked by
tests/test_diagnose_modal_only.py: the nominal model on its own logs is not flagged.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import scipy.optimize
import scipy.special

from rig.analysis.output_only import (
    BODY_MODES,
    SPRUNG_POINTS,
    TOL_BODY,
    TOL_HOP,
    OutputOnlyOptions,
    SearchPlan,
    StablePole,
    choose_kind,
    identify,
    search_plan,
)
from rig.analysis.reader import Session, read_session
from rig.core.corners import CORNERS
from rig.core.html import write_html_report
from rig.core.results import JsonFields, dumps, jsonable
from rig.diagnose.effects import EFFECTS
from rig.diagnose.fit import bounded_fit, grid_scan, realise, verdict
from rig.diagnose.result import DiagnosisResult
from rig.errors import ConfigError
from rig.model import CarConfig, Model, build_model, load_car, save_car
from rig.model.modal import Mode, modes

MIN_WEIGHT = 0.3
FN_FLOOR_REL = 0.015
ZETA_FLOOR_REL = {"hammer": 0.05, "drop": 0.05, "bump": 0.15}
"""Relative zeta floor per source: free decays after blows and drops (the shipped hammer log's ERA zetas
within 1 % of the model's) and responses under road roughness (the bump log's light roll zeta 25 % off)."""
ZETA_FLOOR_ABS = 0.005
RATIO_SIGMA = 0.15
RATIO_MAX = 10.0
POOL_SIGMA = 3.0
BIC_MIN = 10.0
GRID = 9
NOISE_LEVEL = 0.99
UNEXPLAINED_SIGMA = 3.0
RATIOS = {
    "front/rear unsprung": (
        ("acc_unsprung_fl", "acc_unsprung_fr"),
        ("acc_unsprung_rl", "acc_unsprung_rr"),
    ),
    "sprung/unsprung": (
        tuple(f"acc_sprung_{p}" for p in SPRUNG_POINTS),
        tuple(f"acc_unsprung_{c}" for c in CORNERS),
    ),
    "front/rear sprung": (
        ("acc_sprung_fl", "acc_sprung_fr", "acc_sprung_front"),
        ("acc_sprung_rl", "acc_sprung_rr", "acc_sprung_rear"),
    ),
}
"""Response ratios: (numerator roles, denominator roles) of summed pole contributions, over the roles a
measurement has."""
BAND_RATIOS = {"hop": ("front/rear unsprung", "sprung/unsprung"), "body": ("front/rear sprung",)}
"""Ratios used per band: a wheel-hop pole barely moves the body, so its sprung front/rear ratio is noise;
the body ERA sees the sprung channels only."""


def has_road_input(session: Session) -> bool:
    """Whether the session records wheelpan motion (a rig session: FRF diagnosis) or not (a car log)."""
    return any(r.startswith(("wheelpan_", "cmd_wheelpan_")) for r in session.channels)


def role_output(model: Model, role: str, *, corner: str) -> str | None:
    """The model output with the quantity of a session role (magnitudes only: signs do not matter), or
    None when the model kind does not predict it: wheel accelerometers by corner, axle (half car) or side
    (roll plane); sprung accelerometers at their point (the quarter car's one sprung mass for its corner
    and axle); gyros as body rates."""
    kind = model.kind
    if role.startswith("acc_unsprung_"):
        c = role.removeprefix("acc_unsprung_")
        names = [f"acc_u_{c}", f"acc_u_{'front' if c[0] == 'f' else 'rear'}"]
        names.append(f"acc_u_{'left' if c[1] == 'l' else 'right'}")
    elif role.startswith("acc_sprung_"):
        p = role.removeprefix("acc_sprung_")
        axle = "front" if corner[0] == "f" else "rear"
        names = (["z_s_dd"] if p in (corner, axle) else []) if kind == "quarter" else [f"acc_{p}"]
    else:
        names = {"gyro_roll": ["theta_r_d"], "gyro_pitch": ["theta_p_d"]}.get(role, [])
    return next((n for n in names if n in model.output_names), None)


@dataclass(frozen=True)
class ModalView(JsonFields):
    """What the sessions are compared with: the model ``kind``, the quarter car's ``corner`` and the
    session ``roles`` that model predicts (:func:`role_output`)."""

    kind: str
    corner: str
    roles: tuple[str, ...]

    def model(self, car: CarConfig) -> Model:
        return build_model(car, self.kind, corner=self.corner)


def choose_view(car: CarConfig, sessions: Sequence[Session]) -> ModalView:
    """The view of the sessions' channels (all sessions together) on ``car``."""
    channels = sorted({r for s in sessions for r in s.channels})
    kind, corner = choose_kind(car, channels)
    model = build_model(car, kind, corner=corner)
    roles = tuple(r for r in channels if role_output(model, r, corner=corner) is not None)
    return ModalView(kind=kind, corner=corner, roles=roles)


@dataclass(frozen=True)
class Pole:
    """A model pole: ``fn_hz = |lambda| / 2 pi`` (as the ERA reports), zeta and ``response``: ``|C_y psi|``
    per session role of the view, the eigenvector's quantity at each sensor."""

    fn_hz: float
    zeta: float
    response: dict[str, float]


def model_poles(car: CarConfig, view: ModalView) -> list[Pole]:
    """Underdamped poles of the car's linearised model of the view's kind, by frequency."""
    model = view.model(car).linearised()
    ss = model.state_space()
    lam, vec = np.linalg.eig(ss.A)
    rows = {r: model.output_index(role_output(model, r, corner=view.corner)) for r in view.roles}
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
    out = []
    for k in np.flatnonzero(lam.imag > tol):
        psi = vec[:, k]
        out.append(
            Pole(
                fn_hz=float(abs(lam[k]) / (2 * np.pi)),
                zeta=float(-lam[k].real / abs(lam[k])),
                response={r: float(abs(ss.C[i] @ psi)) for r, i in rows.items()},
            )
        )
    return sorted(out, key=lambda p: p.fn_hz)


def ratios(amplitude: Mapping[str, float], names: Iterable[str], roles: Iterable[str]) -> dict[str, float]:
    """Natural-log response ratios (:data:`RATIOS` in ``names``) of per-role amplitudes, each over the
    roles of its groups that are in ``roles`` (both groups non-empty), clipped to ``+-ln RATIO_MAX``: a
    ratio beyond that says only that one side barely moves (its measured share is its sensor's noise)."""
    have = set(roles)
    out = {}
    for name in names:
        num, den = ([r for r in group if r in have] for group in RATIOS[name])
        if num and den:
            a, b = sum(amplitude[r] for r in num), sum(amplitude[r] for r in den)
            if a > 0 and b > 0:
                out[name] = float(np.clip(np.log(a / b), -math.log(RATIO_MAX), math.log(RATIO_MAX)))
    return out


def _sigma_fn(fn_hz: float, std_hz: float) -> float:
    return float(np.hypot(std_hz, FN_FLOOR_REL * fn_hz))


def _sigma_zeta(zeta: float, std: float, floor_rel: float) -> float:
    return float(np.hypot(std, floor_rel * zeta + ZETA_FLOOR_ABS))


@dataclass(frozen=True)
class MeasuredMode:
    """A stable pole of one identification: ``session``, ``source`` (hammer, drop or bump) and ``band``
    (hop or body), fn and zeta with their ERA spreads (``fn_std_hz``, ``zeta_std``) and sigmas (spreads
    with the floors), ``amplitude``: its summed contribution per role the view predicts, ``weight`` and
    ``resolved``: no other pole of its identification within the window's frequency resolution (a pair
    closer than that is found, but its shapes mix: no ratios then). JSON: the fields, with the ratios
    (:data:`BAND_RATIOS`) as plain ratios."""

    session: str
    source: str
    band: str
    fn_hz: float
    zeta: float
    fn_std_hz: float
    zeta_std: float
    amplitude: dict[str, float]
    weight: float
    resolved: bool = True

    @property
    def sigma_fn_hz(self) -> float:
        return _sigma_fn(self.fn_hz, self.fn_std_hz)

    @property
    def sigma_zeta(self) -> float:
        return _sigma_zeta(self.zeta, self.zeta_std, ZETA_FLOOR_REL[self.source])

    @property
    def identification(self) -> tuple[str, str, str]:
        return (self.session, self.source, self.band)

    def ratios(self, roles: Iterable[str] | None = None) -> dict[str, float]:
        """Log response ratios of its band over ``roles`` (default: all it has); none unless resolved."""
        if not self.resolved:
            return {}
        return ratios(self.amplitude, BAND_RATIOS[self.band], self.amplitude if roles is None else roles)

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d |= {"sigma_fn_hz": self.sigma_fn_hz, "sigma_zeta": self.sigma_zeta}
        d["ratios"] = {k: math.exp(v) for k, v in self.ratios().items()}
        return jsonable(d)


def measured_mode(
    session: str, source: str, band: str, p: StablePole, roles: Sequence[str], *, resolved: bool = True
) -> MeasuredMode:
    """A stable ERA pole as a measured mode: its contributions summed over the events, at ``roles``."""
    amp: dict[str, float] = {}
    for window in p.contribution:
        for r, v in window.items():
            if r in roles:
                amp[r] = amp.get(r, 0.0) + v
    return MeasuredMode(
        session=session,
        source=source,
        band=band,
        fn_hz=p.fn_hz,
        zeta=p.zeta,
        fn_std_hz=p.fn_std_hz,
        zeta_std=p.zeta_std,
        amplitude=amp,
        weight=p.weight,
        resolved=resolved,
    )


@dataclass(frozen=True)
class PooledMode:
    """One physical mode: the repeats of it (:class:`MeasuredMode`, one per identification at most),
    their inverse-variance means of fn and zeta, sigmas (statistical part over sqrt(repeats), floors
    kept), the spread (sample standard deviation) between repeats, the log response ratios over
    ``ratio_roles`` (the roles all resolved repeats share; mean over them) and ``label``: the nominal
    model pole it is assigned to (:func:`assign`), or ``unmatched_<fn>hz``."""

    label: str
    band: str
    fn_hz: float
    zeta: float
    sigma_fn_hz: float
    sigma_zeta: float
    spread_fn_hz: float
    spread_zeta: float
    ratios: dict[str, float]
    ratio_roles: tuple[str, ...]
    repeats: tuple[MeasuredMode, ...]

    @property
    def tol(self) -> float:
        return TOL_HOP if self.band == "hop" else TOL_BODY

    @property
    def sessions(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(m.session for m in self.repeats))

    @property
    def sources(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(m.source for m in self.repeats))

    def to_json(self) -> dict[str, Any]:
        """The fields (ratios as plain ratios), ``n_repeats``, ``sessions`` and ``sources``."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["ratios"] = {k: math.exp(v) for k, v in self.ratios.items()}
        return jsonable(
            {**d, "n_repeats": len(self.repeats), "sessions": self.sessions, "sources": self.sources}
        )


def pooled(repeats: Sequence[MeasuredMode], label: str = "") -> PooledMode:
    """The pooled mode of ``repeats`` (class docstring): ``x = sum w_i x_i / sum w_i`` with ``w_i =
    1 / sigma_i^2``; statistical sigma ``max(rms(std_i), spread) / sqrt(n)`` combined with the floors of
    the pooled value; ratios over the roles every repeat has."""
    n = len(repeats)
    fns = np.array([m.fn_hz for m in repeats])
    zetas = np.array([m.zeta for m in repeats])
    w_fn = np.array([m.sigma_fn_hz for m in repeats]) ** -2
    w_z = np.array([m.sigma_zeta for m in repeats]) ** -2
    fn, zeta = float(w_fn @ fns / w_fn.sum()), float(w_z @ zetas / w_z.sum())
    spread_fn = float(np.std(fns, ddof=1)) if n > 1 else 0.0
    spread_z = float(np.std(zetas, ddof=1)) if n > 1 else 0.0
    rms_fn = float(np.sqrt(np.mean([m.fn_std_hz**2 for m in repeats])))
    rms_z = float(np.sqrt(np.mean([m.zeta_std**2 for m in repeats])))
    shaped = [m for m in repeats if m.resolved]
    common = sorted(set.intersection(*(set(m.amplitude) for m in shaped))) if shaped else []
    each = [m.ratios(common) for m in shaped]
    names = [k for k in each[0] if all(k in e for e in each)] if each else []
    bands = {m.band for m in repeats}
    return PooledMode(
        label=label,
        band="hop" if bands == {"hop"} else "body",
        fn_hz=fn,
        zeta=zeta,
        sigma_fn_hz=_sigma_fn(fn, max(rms_fn, spread_fn) / math.sqrt(n)),
        sigma_zeta=_sigma_zeta(
            zeta, max(rms_z, spread_z) / math.sqrt(n), max(ZETA_FLOOR_REL[m.source] for m in repeats)
        ),
        spread_fn_hz=spread_fn,
        spread_zeta=spread_z,
        ratios={k: float(np.mean([e[k] for e in each])) for k in names},
        ratio_roles=tuple(common),
        repeats=tuple(repeats),
    )


def pool(meas: Sequence[MeasuredMode]) -> list[PooledMode]:
    """Cluster the measured modes of all identifications into physical modes (module docstring, step 3):
    identification by identification (heaviest pole first), each pole to the cluster within
    ``POOL_SIGMA`` in fn and in zeta (combined sigmas) that holds nothing of its identification,
    minimising the summed squared normalised distances, else a new cluster; by fn."""
    clusters: list[list[MeasuredMode]] = []
    groups: dict[tuple[str, str, str], list[MeasuredMode]] = {}
    for m in sorted(meas, key=lambda m: -m.weight):
        groups.setdefault(m.identification, []).append(m)
    for key, members in groups.items():
        centres = [pooled(c) for c in clusters]
        big = 1e12
        cost = np.full((len(members), len(centres) + len(members)), big)
        for i, m in enumerate(members):
            for j, (c, members_j) in enumerate(zip(centres, clusters, strict=True)):
                if any(x.identification == key for x in members_j):
                    continue
                d_fn = (m.fn_hz - c.fn_hz) / math.hypot(m.sigma_fn_hz, c.sigma_fn_hz)
                d_z = (m.zeta - c.zeta) / math.hypot(m.sigma_zeta, c.sigma_zeta)
                if abs(d_fn) <= POOL_SIGMA and abs(d_z) <= POOL_SIGMA:
                    cost[i, j] = d_fn**2 + d_z**2
            cost[i, len(centres) + i] = 2 * POOL_SIGMA**2
        rows, cols = scipy.optimize.linear_sum_assignment(cost)
        for r, c in zip(rows, cols, strict=True):
            if c < len(centres):
                clusters[c].append(members[r])
            else:
                clusters.append([members[r]])
    return sorted((pooled(c) for c in clusters), key=lambda p: p.fn_hz)


def label_poles(car: CarConfig, poles: Sequence[Pole], view: ModalView) -> list[str]:
    """rig.model.modal names of the poles (nearest |lambda|)."""
    named = modes(view.model(car))
    return [min(named, key=lambda m: abs(m.wn_hz - p.fn_hz)).name for p in poles]


def _term_names(m: PooledMode) -> list[str]:
    return ["fn", "zeta", *m.ratios]


def _terms(m: PooledMode, p: Pole) -> np.ndarray:
    model_ratios = ratios(p.response, m.ratios, m.ratio_roles)
    return np.array(
        [
            (p.fn_hz - m.fn_hz) / m.sigma_fn_hz,
            (p.zeta - m.zeta) / m.sigma_zeta,
            *((model_ratios.get(k, v) - v) / RATIO_SIGMA for k, v in m.ratios.items()),
        ]
    )


def _missing(m: PooledMode) -> np.ndarray:
    """A measured mode no model pole explains costs its pairing tolerance in fn."""
    return np.array([m.tol * m.fn_hz / m.sigma_fn_hz, 0.0, *([0.0] * len(m.ratios))])


def assign(poles: Sequence[Pole], meas: Sequence[PooledMode]) -> list[int | None]:
    """Each pooled mode -> a distinct model pole within its tolerance (or None), minimising the summed
    squared normalised deltas (Hungarian assignment; "none" costs :func:`_missing`)."""
    n, k = len(meas), len(poles)
    big = 1e12
    cost = np.full((n, k + n), big)
    for i, m in enumerate(meas):
        for j, p in enumerate(poles):
            if abs(p.fn_hz / m.fn_hz - 1) <= m.tol:
                t = _terms(m, p)
                cost[i, j] = float(t @ t)
        miss = _missing(m)
        cost[i, k + i] = float(miss @ miss)
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    out: list[int | None] = [None] * n
    for r, c in zip(rows, cols, strict=True):
        out[r] = int(c) if c < k else None
    return out


def deltas(poles: Sequence[Pole], meas: Sequence[PooledMode]) -> list[np.ndarray]:
    """Normalised modal deltas ``(model - measured) / sigma`` of every pooled mode against the model pole
    assigned to it (fn, zeta, response ratios; module docstring)."""
    return [
        _terms(m, poles[j]) if j is not None else _missing(m)
        for m, j in zip(meas, assign(poles, meas), strict=True)
    ]


def residuals(poles: Sequence[Pole], meas: Sequence[PooledMode]) -> np.ndarray:
    """All modal deltas (:func:`deltas`) in one vector."""
    parts = deltas(poles, meas)
    return np.concatenate(parts) if parts else np.zeros(0)


def robust(r: np.ndarray) -> np.ndarray:
    """Soft-L1 residuals ``sign(r) sqrt(2 (sqrt(1 + r^2) - 1))``: their squares sum to the soft-L1 cost
    (``r^2`` for small deltas, ``2 |r|`` for large ones), so one mode far off (an ERA blend of modes
    too damped to separate, a mode no effect explains) cannot pick the effect alone."""
    return np.sign(r) * np.sqrt(2.0 * (np.sqrt(1.0 + r * r) - 1.0))


def unexplained(poles: Sequence[Pole], meas: Sequence[PooledMode], *, above_noise: bool) -> list[str]:
    """The pooled modes whose deltas against ``poles`` stay beyond ``UNEXPLAINED_SIGMA`` (and, when chi2
    is ``above_noise`` but no single delta is, the mode with the largest chi2 with all its deltas),
    largest chi2 first, each as ``"<label> <fn> Hz (<delta> <value> sigma, ...)"`` or ``"<label> <fn>
    Hz (no model pole within <tol>)"``."""
    rows = []
    for m, j, d in zip(meas, assign(poles, meas), deltas(poles, meas), strict=True):
        terms = list(zip(_term_names(m), d, strict=True))
        big = [(n, x) for n, x in terms if abs(x) > UNEXPLAINED_SIGMA]
        what = (
            f"no model pole within {m.tol:.0%}"
            if j is None
            else ", ".join(f"{n} {x:+.1f} sigma" for n, x in big or terms)
        )
        rows.append((bool(big), float(d @ d), f"{m.label} {m.fn_hz:.3g} Hz ({what})"))
    rows.sort(key=lambda r: -r[1])
    hits = [text for hit, _, text in rows if hit]
    return hits or ([text for _, _, text in rows[:1]] if above_noise else [])


def noise_floor(n: int) -> float:
    """chi2 the modal deltas reach by noise alone: the ``NOISE_LEVEL`` quantile of chi2 with ``n``
    degrees of freedom, ``2 P^-1(n / 2, level)`` (P the regularised lower incomplete gamma function)."""
    return float(2.0 * scipy.special.gammaincinv(max(n, 1) / 2.0, NOISE_LEVEL))


@dataclass(frozen=True)
class FittedEffect(JsonFields):
    """One effect's fitted values and standard deviations (SI, per parameter of ``params``/``units``)."""

    effect: str
    title: str
    signature: str
    params: tuple[str, ...]
    units: tuple[str, ...]
    values: tuple[float, ...]
    std: tuple[float, ...]

    @classmethod
    def of(cls, base: CarConfig, name: str, values: Sequence[float], std: Sequence[float]) -> FittedEffect:
        """Effect ``name`` of the library with its parameters on ``base``."""
        eff, specs = EFFECTS[name], EFFECTS[name].params(base)
        return cls(
            effect=name,
            title=eff.title,
            signature=eff.signature,
            params=tuple(p.name for p in specs),
            units=tuple(p.unit for p in specs),
            values=tuple(values),
            std=tuple(std),
        )


@dataclass(frozen=True)
class Fit(JsonFields):
    """One effect (or the jointly re-fitted set) fitted to the modal deltas: chi2 after and delta BIC."""

    effects: tuple[FittedEffect, ...]
    chi2: float
    delta_bic: float = 0.0

    @property
    def added(self) -> list[tuple[str, list[float]]]:
        """The fitted effects as (name, values), as :func:`rig.diagnose.fit.realise` takes them."""
        return [(e.effect, list(e.values)) for e in self.effects]


MODEL_ERRORS = (np.linalg.LinAlgError, ConfigError, ValueError)
"""A trial car whose model cannot be built or solved (a parameter at a bound that breaks it)."""


class _Problem:
    """The pooled modes against the nominal car: the modal deltas of any set of effects (cached per
    parameter), the residuals the fit minimises and the ranking compares (:meth:`residuals`) and their
    plain chi2 (what the noise floor is for)."""

    def __init__(self, base: CarConfig, meas: Sequence[PooledMode], view: ModalView):
        self.base, self.meas, self.view = base, list(meas), view
        self._cache: dict[tuple, np.ndarray] = {}
        self._once = np.array([len(m.repeats) == 1 for m in meas for _ in _term_names(m)], dtype=bool)

    def poles(self, added: Sequence[tuple[str, Sequence[float]]]) -> list[Pole]:
        car = realise(self.base, added).car if added else self.base
        try:
            return model_poles(car, self.view)
        except MODEL_ERRORS:
            return []

    def deltas(self, added: Sequence[tuple[str, Sequence[float]]]) -> np.ndarray:
        key = tuple((n, tuple(float(x) for x in v)) for n, v in added)
        if key not in self._cache:
            self._cache[key] = residuals(self.poles(added), self.meas)
        return self._cache[key]

    def residuals(self, added: Sequence[tuple[str, Sequence[float]]]) -> np.ndarray:
        """The deltas, soft-L1 (:func:`robust`) for the modes seen in one identification only."""
        d = self.deltas(added)
        return np.where(self._once, robust(d), d)

    def chi2(self, added: Sequence[tuple[str, Sequence[float]]]) -> float:
        """The cost of :meth:`residuals`."""
        r = self.residuals(added)
        return float(r @ r)

    def plain_chi2(self, added: Sequence[tuple[str, Sequence[float]]]) -> float:
        r = self.deltas(added)
        return float(r @ r)

    def fit(
        self, fixed: Sequence[tuple[str, Sequence[float]]], free: Sequence[tuple[str, Sequence[float]]]
    ) -> Fit:
        """Bounded least squares of the ``free`` effects' values (normalised to their bounds)."""
        values, std, chi2, _ = bounded_fit(
            self.base, free, lambda added: self.residuals([*fixed, *added]), diff_step=1e-3, max_nfev=60
        )
        names = [n for n, _ in free]
        effects = tuple(FittedEffect.of(self.base, *e) for e in zip(names, values, std, strict=True))
        return Fit(effects, chi2)

    def scan(self, added: Sequence[tuple[str, Sequence[float]]], name: str) -> tuple[list[float], float]:
        """Best point of a grid over the effect's bounds (``GRID`` per parameter, plus its start), then of
        a ``GRID`` grid over one step either side of it: chi2 of the modal deltas jumps where the
        assignment changes, so the fit must start in the right basin."""
        specs = EFFECTS[name].params(self.base)

        def chi2(v: list[float]) -> float:
            return self.chi2([*added, (name, v)])

        best, _ = grid_scan(specs, chi2, n_single=GRID, n_multi=3)
        steps = [(p.hi - p.lo) / ((GRID if len(specs) == 1 else 3) - 1) for p in specs]
        near = [
            dataclasses.replace(p, lo=max(p.lo, x - h), hi=min(p.hi, x + h), start=x)
            for p, x, h in zip(specs, best, steps, strict=True)
        ]
        return grid_scan(near, chi2, n_single=GRID, n_multi=3)


def linear_effects() -> list[str]:
    """The library's effects a modal comparison can see: the linear model effects."""
    return [n for n, e in EFFECTS.items() if e.kind == "linear"]


def testable_effects(
    base: CarConfig, view: ModalView, names: Sequence[str]
) -> tuple[list[str], dict[str, str]]:
    """The effects of ``names`` that change the view's model poles, probed at 80 % of each parameter's
    range; the others (effect -> why): those the car cannot hold (an anti-roll bar without track
    widths), those this model kind does not see (roll effects on a half car, the other axle of a quarter
    car) and those giving the same poles as an earlier one (front and rear of a quarter-car file)."""
    nominal = model_poles(base, view)
    seen: dict[tuple, str] = {}
    keep, skipped = [], {}
    for name in names:
        try:
            specs = EFFECTS[name].params(base)
            probe = [p.lo + 0.8 * (p.hi - p.lo) for p in specs]
            poles = model_poles(realise(base, [(name, probe)]).car, view)
        except (*MODEL_ERRORS, TypeError):  # a parameter the car does not have (None)
            skipped[name] = "needs what this car does not have (track widths, unsprung masses)"
            continue
        key = tuple(np.round([(p.fn_hz, p.zeta) for p in poles], 9).ravel())
        same = len(poles) == len(nominal) and all(
            abs(p.fn_hz - q.fn_hz) <= 1e-9 * q.fn_hz and abs(p.zeta - q.zeta) <= 1e-9
            for p, q in zip(poles, nominal, strict=True)
        )
        if same:
            skipped[name] = f"does not change the {view.kind} model's poles"
        elif key in seen:
            skipped[name] = f"the same {view.kind} poles as {seen[key]}"
        else:
            seen[key] = name
            keep.append(name)
    return keep, skipped


@dataclass(frozen=True)
class Measurement:
    """What :func:`measure` found: the view (model kind and roles), the search plan, the pooled modes
    labelled by the nominal model and notes on what was identified and looked for."""

    view: ModalView
    plan: SearchPlan
    modes: tuple[PooledMode, ...]
    notes: tuple[str, ...]


def measure(
    sessions: Sequence[Session], base: CarConfig, *, options: OutputOnlyOptions | None = None
) -> Measurement:
    """Identify every session's stable poles (rig.analysis.output_only) where the nominal model's poles
    say, keep those carrying at least ``MIN_WEIGHT`` of their identification's heaviest pole, pool the
    repeats and label the pooled modes by the nominal pole assigned to them."""
    view = choose_view(base, sessions)
    theory = modes(view.model(base))
    nominal = model_poles(base, view)
    plan = search_plan(theory, options=options)
    meas: list[MeasuredMode] = []
    notes = []
    for s in sessions:
        res = identify(s, plan, options)
        found = {
            ("hammer", "hop"): res.hop_poles,
            ("drop", "hop"): res.drop_hop_poles,
            ("drop", "body"): res.drop_body_poles,
            ("bump", "body"): res.body_poles,
        }
        for (source, band), poles in found.items():
            top = max((p.weight for p in poles), default=0.0)
            resolution = 1.0 / (plan.hop_window_s if band == "hop" else plan.body_window_s)
            meas += [
                measured_mode(
                    s.path,
                    source,
                    band,
                    p,
                    view.roles,
                    resolved=resolved(
                        p.fn_hz,
                        [q.fn_hz for q in poles if q is not p],
                        [q.fn_hz for q in nominal],
                        resolution,
                    ),
                )
                for p in poles
                if p.weight >= MIN_WEIGHT * top
            ]
        notes.append(
            f"{s.path}: {len(res.blows)} hammer blow(s), {len(res.drop_events_s)} drop(s), "
            f"{len(res.road_events_s)} road event(s); "
            + ", ".join(f"{len(v)} {src} {band}" for (src, band), v in found.items())
            + " poles stable across ERA orders"
        )
    if not meas:
        raise ConfigError(
            f"{', '.join(s.path for s in sessions)}: no hammer blow, drop or road event with a stable ERA "
            "pole: nothing to compare with the model"
        )
    pooled_modes = pool(meas)
    labels = label_poles(base, nominal, view)
    labelled = [
        dataclasses.replace(m, label=labels[j] if j is not None else f"unmatched_{m.fn_hz:.2f}hz")
        for m, j in zip(pooled_modes, assign(nominal, pooled_modes), strict=True)
    ]
    return Measurement(
        view=view, plan=plan, modes=tuple(labelled), notes=(*notes, *looked_for(theory, plan, labelled))
    )


def resolved(
    fn_hz: float, others_hz: Sequence[float], nominal_hz: Sequence[float], resolution_hz: float
) -> bool:
    """Whether a pole's shape is resolved: no other pole of its identification and at most one nominal
    model pole within the window's frequency resolution ``1 / T`` of it (two modes that close are found
    as one pole or as two whose shapes mix)."""
    near = sum(abs(f - fn_hz) < resolution_hz for f in nominal_hz)
    return near <= 1 and all(abs(f - fn_hz) >= resolution_hz for f in others_hz)


def looked_for(theory: Sequence[Mode], plan: SearchPlan, found: Sequence[PooledMode]) -> list[str]:
    """One note per nominal mode: in which band it was looked for, and whether (and how often) it was
    identified."""
    notes = []
    by_label = {m.label: m for m in found}
    for t in theory:
        band = plan.body_band_hz if t.name in BODY_MODES else plan.hop_band_hz
        where = f"{band[0]:.3g}-{band[1]:.3g} Hz" if band else "no band (no wheel sensors)"
        m = by_label.get(t.name)
        if m is None:
            notes.append(
                f"{t.name} (model {t.wn_hz:.3g} Hz, zeta {t.zeta:.2f}): looked for in {where}, not identified"
            )
        else:
            notes.append(
                f"{t.name} (model {t.wn_hz:.3g} Hz): identified at {m.fn_hz:.3g} Hz in {where}, "
                f"{len(m.repeats)} repeat(s) ({', '.join(m.sources)}), spread {m.spread_fn_hz:.2g} Hz"
            )
    return notes


@dataclass(frozen=True)
class ModalStep:
    """One pass of :func:`diagnose_modal`: the fit's cost before (``chi2_before``, module docstring
    step 5; the candidates' ``chi2`` is the same cost), the candidates ranked, the winner's name (None
    when none passed) and the joint re-fit after adding it. JSON: the fields, ``joint`` only with a
    winner."""

    chi2_before: float
    candidates: tuple[Fit, ...]
    winner: str | None
    joint: Fit | None = None

    def to_json(self) -> dict[str, Any]:
        out = {"chi2_before": self.chi2_before, "candidates": self.candidates, "winner": self.winner}
        return jsonable(out if self.joint is None else {**out, "joint": self.joint})


@dataclass(frozen=True)
class PoleMatch:
    """The model pole assigned to a pooled mode (:func:`assign`), its name and its fn and zeta; all None
    when no pole is within the mode's tolerance."""

    mode: str | None
    fn_hz: float | None
    zeta: float | None


@dataclass(frozen=True)
class ModeRow:
    """Before/after of one pooled mode (:func:`modal_table`): its sessions and sources, repeats and
    spread, measured fn, zeta and their sigmas, the pole assigned to it in the nominal and in the
    corrected model, and its response ratios (``ratio -> {"measured", "nominal", "corrected"}``, plain
    ratios, None without a pole).

    JSON: ``sessions``, ``sources``, ``mode``, ``n_repeats``, ``fn_measured_hz``, ``sigma_fn_hz``,
    ``spread_fn_hz``, ``zeta_measured``, ``sigma_zeta``, ``spread_zeta``, ``mode_nominal``,
    ``fn_nominal_hz``, ``zeta_nominal``, the same for ``corrected``, ``ratios``."""

    sessions: tuple[str, ...]
    sources: tuple[str, ...]
    mode: str
    n_repeats: int
    fn_measured_hz: float
    sigma_fn_hz: float
    spread_fn_hz: float
    zeta_measured: float
    sigma_zeta: float
    spread_zeta: float
    nominal: PoleMatch
    corrected: PoleMatch
    ratios: Mapping[str, Mapping[str, float | None]]

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            f.name: getattr(self, f.name)
            for f in dataclasses.fields(self)
            if f.name not in ("nominal", "corrected", "ratios")
        }
        for key, p in (("nominal", self.nominal), ("corrected", self.corrected)):
            out |= {f"mode_{key}": p.mode, f"fn_{key}_hz": p.fn_hz, f"zeta_{key}": p.zeta}
        return jsonable({**out, "ratios": self.ratios})


@dataclass(frozen=True)
class ModalDiagnosis:
    """Result of :func:`diagnose_modal`: the nominal car ``base``, the corrected ``car`` and the effects
    ``added`` (name, values), the view and plan, the pooled modes, the steps, the before/after table,
    chi2 (plain) of the modal deltas before/after over ``n`` residuals, the final joint fit (None when nothing
    was added), ``unexplained``: the modes whose deltas the corrected model leaves above the noise
    (empty when chi2 is within it, :func:`unexplained`), the effects not tested (effect -> why) and
    notes on what was identified. JSON (diagnosis.json): :meth:`to_json`."""

    base: CarConfig
    car: CarConfig
    added: tuple[tuple[str, list[float]], ...]
    view: ModalView
    plan: SearchPlan
    meas: tuple[PooledMode, ...]
    steps: tuple[ModalStep, ...]
    table: tuple[ModeRow, ...]
    chi2_before: float
    chi2_after: float
    n: int
    final: Fit | None = None
    unexplained: tuple[str, ...] = ()
    not_tested: Mapping[str, str] = dataclasses.field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def named(self) -> list[str]:
        return [n for n, _ in self.added]

    @property
    def verdict(self) -> str:
        """The named effects (rig.diagnose.fit.verdict) and, with residuals above the noise, the modes
        they leave unexplained: never "no significant missing effect" over such residuals."""
        if not self.unexplained:
            return verdict(self.named)
        where = "unexplained residual in " + "; ".join(self.unexplained)
        if self.named:
            return f"{verdict(self.named)} (an approximation: {where})"
        return f"no effect in the library explains the modal deltas: {where}"

    @property
    def final_effects(self) -> tuple[FittedEffect, ...]:
        return self.final.effects if self.final else ()

    def to_json(self) -> dict[str, Any]:
        """``mode``, ``model_kind``, ``verdict``, ``named``, ``final_effects``, ``unexplained``,
        ``chi2_before``, ``chi2_after``, ``n_residuals``, ``noise_floor_chi2``, ``steps``, ``modes`` (the
        table), ``measured`` (the pooled modes with their repeats), ``plan``, ``view``, ``not_tested``,
        ``notes``."""
        return jsonable(
            {
                "mode": "modal-only (no road input: car log)",
                "model_kind": self.view.kind,
                "verdict": self.verdict,
                "named": self.named,
                "final_effects": self.final_effects,
                "unexplained": self.unexplained,
                "chi2_before": self.chi2_before,
                "chi2_after": self.chi2_after,
                "n_residuals": self.n,
                "noise_floor_chi2": noise_floor(self.n),
                "steps": self.steps,
                "modes": self.table,
                "measured": self.meas,
                "plan": self.plan,
                "view": self.view,
                "not_tested": self.not_tested,
                "notes": self.notes,
            }
        )


@dataclass(frozen=True, kw_only=True)
class ModalDiagnosisResult(DiagnosisResult):
    """The modal-only route's result (car logs, :func:`run`): the :class:`ModalDiagnosis`, the files
    written and ``timing_s`` (identify, diagnose, total)."""

    route: ClassVar[str] = "modal_only"
    diagnosis: ModalDiagnosis


def modal_table(
    base: CarConfig, car: CarConfig, meas: Sequence[PooledMode], view: ModalView
) -> list[ModeRow]:
    """Before/after per pooled mode: measured fn, zeta (+- sigma, spread) and ratios against the pole
    assigned to it in the nominal and in the corrected model (and the corrected model's name for it)."""
    rows = []
    sides = {}
    for key, c in (("nominal", base), ("corrected", car)):
        poles = model_poles(c, view)
        sides[key] = (poles, assign(poles, meas), label_poles(c, poles, view))

    def match(key: str, i: int) -> PoleMatch:
        poles, which, labels = sides[key]
        j = which[i]
        if j is None:
            return PoleMatch(None, None, None)
        return PoleMatch(labels[j], poles[j].fn_hz, poles[j].zeta)

    for i, m in enumerate(meas):
        ratio_rows = {
            k: {
                "measured": math.exp(v),
                **{
                    key: math.exp(ratios(poles[which[i]].response, [k], m.ratio_roles)[k])
                    if which[i] is not None
                    else None
                    for key, (poles, which, _) in sides.items()
                },
            }
            for k, v in m.ratios.items()
        }
        rows.append(
            ModeRow(
                sessions=m.sessions,
                sources=m.sources,
                mode=m.label,
                n_repeats=len(m.repeats),
                fn_measured_hz=m.fn_hz,
                sigma_fn_hz=m.sigma_fn_hz,
                spread_fn_hz=m.spread_fn_hz,
                zeta_measured=m.zeta,
                sigma_zeta=m.sigma_zeta,
                spread_zeta=m.spread_zeta,
                nominal=match("nominal", i),
                corrected=match("corrected", i),
                ratios=ratio_rows,
            )
        )
    return rows


def diagnose_modal(
    base: CarConfig,
    measured: Measurement,
    *,
    max_effects: int = 2,
    effects: Sequence[str] | None = None,
) -> ModalDiagnosis:
    """Hypothesise, fit and rank the library's linear effects (``effects``: those of them to try) that
    this model kind sees on the modal deltas (module docstring)."""
    view, meas = measured.view, measured.modes
    prob = _Problem(base, meas, view)
    names, not_tested = testable_effects(
        base, view, list(effects) if effects is not None else linear_effects()
    )
    added: list[tuple[str, list[float]]] = []
    final: Fit | None = None
    steps = []
    n = prob.deltas([]).size
    for _ in range(max_effects):
        if prob.plain_chi2(added) <= noise_floor(n):  # what is left is noise: nothing to explain
            break
        chi_now = prob.chi2(added)
        cands = []
        scans = {nm: prob.scan(added, nm) for nm in names if nm not in {a for a, _ in added}}
        for nm in sorted(scans, key=lambda k: scans[k][1])[:4]:
            fit = prob.fit(added, [(nm, scans[nm][0])])
            k = len(EFFECTS[nm].params(base))
            cands.append(dataclasses.replace(fit, delta_bic=chi_now - fit.chi2 - k * math.log(n)))
        cands.sort(key=lambda f: -f.delta_bic)
        winner = cands[0] if cands and cands[0].delta_bic > BIC_MIN else None
        if winner is None:
            steps.append(ModalStep(chi_now, tuple(cands), None))
            break
        first = winner.effects[0]
        final = prob.fit([], [*added, (first.effect, list(first.values))])
        added = final.added
        steps.append(ModalStep(chi_now, tuple(cands), first.effect, final))
    car = realise(base, added).car if added else base
    chi_after = prob.plain_chi2(added)
    left = unexplained(prob.poles(added), meas, above_noise=chi_after > noise_floor(n))
    return ModalDiagnosis(
        base=base,
        car=car,
        added=tuple(added),
        view=view,
        plan=measured.plan,
        meas=tuple(meas),
        steps=tuple(steps),
        table=tuple(modal_table(base, car, meas, view)),
        chi2_before=prob.plain_chi2([]),
        chi2_after=chi_after,
        n=n,
        final=final,
        unexplained=tuple(left),
        not_tested=not_tested,
        notes=measured.notes,
    )


def _fmt(x: Any) -> str:
    return f"{x:.3g}" if isinstance(x, float) and math.isfinite(x) else "-"


def markdown(d: ModalDiagnosis) -> str:
    lines = [
        f"# Modal-only diagnosis: {d.verdict}",
        "",
        f"Model kind {d.view.kind}; chi2 of the modal deltas {d.chi2_before:.1f} -> {d.chi2_after:.1f} over "
        f"{d.n} residuals (noise floor {noise_floor(d.n):.1f}).",
        "",
    ]
    for nm, v in d.added:
        specs = EFFECTS[nm].params(d.base)
        vals = ", ".join(f"{p.name} = {x:.4g} {p.unit}" for p, x in zip(specs, v, strict=True))
        lines += [f"- {EFFECTS[nm].title} ({nm}): {vals}"]
    lines += [
        "",
        "| mode | repeats | measured fn Hz | zeta | nominal fn | zeta | corrected fn | zeta | corrected"
        " mode |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in d.table:
        lines.append(
            f"| {r.mode} | {r.n_repeats} ({', '.join(r.sources)}) | {_fmt(r.fn_measured_hz)} +- "
            f"{_fmt(r.sigma_fn_hz)} | {_fmt(r.zeta_measured)} | {_fmt(r.nominal.fn_hz)} | "
            f"{_fmt(r.nominal.zeta)} | {_fmt(r.corrected.fn_hz)} | {_fmt(r.corrected.zeta)} | "
            f"{r.corrected.mode or '-'} |"
        )
    lines += ["", *(f"- {n}" for n in d.notes)]
    lines += [f"- not tested: {k}: {v}" for k, v in d.not_tested.items()]
    return "\n".join([*lines, ""])


def run(
    sessions: Sequence[Session | str | Path],
    car: CarConfig | str | Path,
    outdir: str | Path,
    *,
    max_effects: int = 2,
) -> ModalDiagnosisResult:
    """Read (if paths), identify, diagnose and write ``car_corrected.yaml`` (every section of the nominal
    car file kept, rig.model.save_car), ``report.md``, ``report.html`` and ``diagnosis.json`` (the
    diagnosis' JSON, ``files`` and ``timing_s``) into ``outdir``; ``timing_s``: identify (reading
    included), diagnose, total."""
    t0 = time.perf_counter()
    base = car if isinstance(car, CarConfig) else load_car(car)
    read = [s if isinstance(s, Session) else read_session(s) for s in sessions]
    measured = measure(read, base)
    t1 = time.perf_counter()
    d = diagnose_modal(base, measured, max_effects=max_effects)
    t2 = time.perf_counter()
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    save_car(d.car, out / "car_corrected.yaml", header=f"rig diagnose (modal-only): {d.verdict}")
    (out / "report.md").write_text(markdown(d))
    html = write_html_report(out / "report.md", title=f"Modal-only diagnosis: {d.verdict}")
    files = (str(out / "car_corrected.yaml"), str(out / "report.md"), str(html), str(out / "diagnosis.json"))
    timing = {"identify": t1 - t0, "diagnose": t2 - t1, "total": time.perf_counter() - t0}
    doc = jsonable({**d.to_json(), "files": files, "timing_s": timing})
    (out / "diagnosis.json").write_text(dumps(doc, indent=1))
    return ModalDiagnosisResult(diagnosis=d, files=files, timing_s=timing)
