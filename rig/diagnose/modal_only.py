"""Modal-only diagnosis of sessions without a known road input: car logs of hammer and bump tests
(``rig import``), seed 000's experimental modal analysis (issue 7, "works on sessions imported from car
logs").

No input channel means no FRF, so the comparison is between modal parameters and response ratios:

1. *measure*: rig.analysis.output_only.identify gives the poles that recur across ERA model orders
   (Juang & Pappa 1985): wheel-hop poles from the hammer blows, body poles from the free responses after
   road events, each with fn, zeta, their 1-sigma spreads and its contribution to every accelerometer.
   Response ratios of a pole (front/rear unsprung, sprung/unsprung, front/rear sprung) are ratios of its
   summed contributions. One pole's contributions at two channels are ``C_a psi`` and ``C_b psi`` times the
   same modal amplitude, so the ratio is a property of the mode shape alone, whatever the blow or the road
   (the model gives it from its eigenvector, ``|C_a psi| / |C_b psi|``).
2. *localise*: each measured pole is assigned to a distinct model pole within ``TOL_HOP`` (hammer) or
   ``TOL_BODY`` (bump) of its fn, minimising the summed squared normalised deltas (Hungarian assignment; a
   mode no pole explains costs its tolerance in fn, :func:`assign`); poles carrying less than
   ``MIN_WEIGHT`` of their source's heaviest pole are left out (order-stable but too weak to trust). The
   normalised deltas ``(model - measured) / sigma`` per mode say where the nominal model is off; a
   measured mode without a nominal pole is a mode the model lacks (a split mode).
3. *hypothesise and fit*: every linear effect of the library (rig.diagnose.effects) is scanned over its
   bounds and fitted (scipy.optimize.least_squares, bounded, normalised) to the modal deltas, the
   assignment redone on the modified model's poles (which follows modes whose character changes, and
   lets a new DoF's mode, e.g. the chassis twist, explain a split mode). ``chi2 = sum r^2``; effects are
   ranked by ``delta_BIC = chi2_0 - chi2 - k ln N`` (Schwarz 1978), a winner needs ``BIC_MIN``; the winner
   is added, all added effects are re-fitted jointly, and the loop repeats until nothing passes
   (``max_effects`` at most). No winner: "no significant missing effect".

Sigmas: the ERA spread (over model orders and the leave-one-window-out jackknife) combined with floors
for what the spread does not see: ``FN_FLOOR_REL`` of fn and ``ZETA_FLOOR_REL`` of zeta plus
``ZETA_FLOOR_ABS`` (output_only's module docstring: the identification's bias on the shipped sample logs,
which the nominal model generated, reaches 1.7 % in fn and 25 % in a light zeta), ``RATIO_SIGMA`` in
log ratio. Checked by tests/test_diagnose_modal_only.py: the nominal model on its own logs is not flagged.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import scipy.optimize

from rig.analysis.output_only import OutputOnlyOptions, StablePole, identify
from rig.analysis.reader import Session, read_session
from rig.core.corners import CORNERS
from rig.core.results import JsonFields, jsonable
from rig.diagnose.effects import EFFECTS
from rig.diagnose.fit import bounded_fit, grid_scan, realise, verdict
from rig.diagnose.result import DiagnosisResult
from rig.errors import ConfigError
from rig.model import CarConfig, build_model, load_car, save_car
from rig.model.modal import modes

TOL_HOP = 0.15
TOL_BODY = 0.25
MIN_WEIGHT = 0.3
FN_FLOOR_REL = 0.015
ZETA_FLOOR_REL = 0.15
ZETA_FLOOR_ABS = 0.005
RATIO_SIGMA = 0.15
BIC_MIN = 10.0
GRID = 9
ROLE_OUTPUTS = {
    **{f"acc_unsprung_{c}": f"acc_u_{c}" for c in CORNERS},
    **{f"acc_sprung_{p}": f"acc_{p}" for p in (*CORNERS, "front", "rear")},
    "gyro_roll": "theta_r_d",
    "gyro_pitch": "theta_p_d",
}
"""Session role -> the model output with the same quantity (magnitudes only: signs do not matter)."""
RATIOS = {
    "front/rear unsprung": (
        ("acc_unsprung_fl", "acc_unsprung_fr"),
        ("acc_unsprung_rl", "acc_unsprung_rr"),
    ),
    "sprung/unsprung": (
        tuple(f"acc_sprung_{c}" for c in CORNERS),
        tuple(f"acc_unsprung_{c}" for c in CORNERS),
    ),
    "front/rear sprung": (("acc_sprung_fl", "acc_sprung_fr"), ("acc_sprung_rl", "acc_sprung_rr")),
}
"""Response ratios: (numerator roles, denominator roles) of summed pole contributions."""
SOURCE_RATIOS = {
    "hammer": ("front/rear unsprung", "sprung/unsprung"),
    "bump": ("front/rear sprung",),
}
"""Ratios used per source: a wheel-hop pole barely moves the body, so its sprung front/rear ratio is noise."""


def has_road_input(session: Session) -> bool:
    """Whether the session records wheelpan motion (a rig session: FRF diagnosis) or not (a car log)."""
    return any(r.startswith(("wheelpan_", "cmd_wheelpan_")) for r in session.channels)


@dataclass(frozen=True)
class Pole:
    """A model pole: ``fn_hz = |lambda| / 2 pi`` (as the ERA reports), zeta and ``response``: ``|C_y psi|``
    per session role (ROLE_OUTPUTS), the eigenvector's acceleration at each sensor."""

    fn_hz: float
    zeta: float
    response: dict[str, float]


def model_poles(car: CarConfig) -> list[Pole]:
    """Underdamped poles of the car's linearised full model, by frequency."""
    model = build_model(car, "full7").linearised()
    ss = model.state_space()
    lam, vec = np.linalg.eig(ss.A)
    rows = {r: model.output_index(o) for r, o in ROLE_OUTPUTS.items() if o in model.output_names}
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
    out = []
    for k in np.flatnonzero(lam.imag > tol):
        psi = vec[:, k]
        resp = {r: float(abs(ss.C[i] @ psi)) for r, i in rows.items()}
        out.append(
            Pole(
                fn_hz=float(abs(lam[k]) / (2 * np.pi)),
                zeta=float(-lam[k].real / abs(lam[k])),
                response=resp,
            )
        )
    return sorted(out, key=lambda p: p.fn_hz)


def ratios(amplitude: Mapping[str, float], names: Sequence[str] = tuple(RATIOS)) -> dict[str, float]:
    """Natural-log response ratios (RATIOS, those in ``names``) available from per-role amplitudes."""
    out = {}
    for name, (num, den) in RATIOS.items():
        if name not in names:
            continue
        if all(r in amplitude for r in (*num, *den)):
            a, b = sum(amplitude[r] for r in num), sum(amplitude[r] for r in den)
            if a > 0 and b > 0:
                out[name] = float(np.log(a / b))
    return out


@dataclass(frozen=True)
class MeasuredMode:
    """A measured pole of one session (``source``: hammer or bump) with its sigmas and log response ratios;
    ``label``: the nominal model pole it is assigned to (:func:`assign`), or ``unmatched_<fn>hz``. JSON:
    the fields, the ratios as plain ratios (not their logs)."""

    session: str
    source: str
    label: str
    fn_hz: float
    zeta: float
    sigma_fn_hz: float
    sigma_zeta: float
    ratios: dict[str, float]
    weight: float

    @property
    def tol(self) -> float:
        return TOL_HOP if self.source == "hammer" else TOL_BODY

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["ratios"] = {k: math.exp(v) for k, v in self.ratios.items()}
        return jsonable(d)


def measured_mode(session: str, source: str, p: StablePole) -> MeasuredMode:
    """A stable ERA pole as a measured mode: sigmas with their floors, ratios of its summed contributions."""
    amp: dict[str, float] = {}
    for window in p.contribution:
        for r, v in window.items():
            amp[r] = amp.get(r, 0.0) + v
    return MeasuredMode(
        session=session,
        source=source,
        label="",
        fn_hz=p.fn_hz,
        zeta=p.zeta,
        sigma_fn_hz=float(np.hypot(p.fn_std_hz, FN_FLOOR_REL * p.fn_hz)),
        sigma_zeta=float(np.hypot(p.zeta_std, ZETA_FLOOR_REL * p.zeta + ZETA_FLOOR_ABS)),
        ratios=ratios(amp, SOURCE_RATIOS[source]),
        weight=p.weight,
    )


def label_poles(car: CarConfig, poles: Sequence[Pole]) -> list[str]:
    """rig.model.modal names of the poles (nearest |lambda|)."""
    named = modes(build_model(car, "full7"))
    return [min(named, key=lambda m: abs(m.wn_hz - p.fn_hz)).name for p in poles]


def _terms(m: MeasuredMode, p: Pole) -> np.ndarray:
    model_ratios = ratios(p.response, tuple(m.ratios))
    return np.array(
        [
            (p.fn_hz - m.fn_hz) / m.sigma_fn_hz,
            (p.zeta - m.zeta) / m.sigma_zeta,
            *((model_ratios.get(k, v) - v) / RATIO_SIGMA for k, v in m.ratios.items()),
        ]
    )


def _missing(m: MeasuredMode) -> np.ndarray:
    """A measured mode no model pole explains costs its pairing tolerance in fn."""
    return np.array([m.tol * m.fn_hz / m.sigma_fn_hz, 0.0, *([0.0] * len(m.ratios))])


def assign(poles: Sequence[Pole], meas: Sequence[MeasuredMode]) -> list[int | None]:
    """Each measured mode -> a distinct model pole within its tolerance (or None), minimising the summed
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


def residuals(poles: Sequence[Pole], meas: Sequence[MeasuredMode]) -> np.ndarray:
    """Normalised modal deltas ``(model - measured) / sigma`` of every measured mode against the model pole
    assigned to it (fn, zeta, response ratios; module docstring)."""
    parts = [
        _terms(m, poles[j]) if j is not None else _missing(m)
        for m, j in zip(meas, assign(poles, meas), strict=True)
    ]
    return np.concatenate(parts) if parts else np.zeros(0)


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


class _Problem:
    """The measured modes against the nominal car: chi2 of any set of effects (cached per parameter)."""

    def __init__(self, base: CarConfig, meas: Sequence[MeasuredMode]):
        self.base, self.meas = base, list(meas)
        self._cache: dict[tuple, np.ndarray] = {}

    def residuals(self, added: Sequence[tuple[str, Sequence[float]]]) -> np.ndarray:
        key = tuple((n, tuple(float(x) for x in v)) for n, v in added)
        if key not in self._cache:
            car = realise(self.base, added).car if added else self.base
            try:
                trial = model_poles(car)
            except (np.linalg.LinAlgError, ConfigError, ValueError):
                trial = []
            self._cache[key] = residuals(trial, self.meas)
        return self._cache[key]

    def chi2(self, added: Sequence[tuple[str, Sequence[float]]]) -> float:
        r = self.residuals(added)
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
        """Best point of a grid over the effect's bounds (``GRID`` per parameter, plus its start)."""
        specs = EFFECTS[name].params(self.base)
        return grid_scan(specs, lambda v: self.chi2([*added, (name, v)]), n_single=GRID, n_multi=3)


def linear_effects() -> list[str]:
    """The library's effects a modal comparison can see: the linear model effects."""
    return [n for n, e in EFFECTS.items() if e.kind == "linear"]


@dataclass(frozen=True)
class ModalStep:
    """One pass of :func:`diagnose_modal`: chi2 before, the candidates ranked, the winner's name (None when
    none passed) and the joint re-fit after adding it. JSON: the fields, ``joint`` only with a winner."""

    chi2_before: float
    candidates: tuple[Fit, ...]
    winner: str | None
    joint: Fit | None = None

    def to_json(self) -> dict[str, Any]:
        out = {"chi2_before": self.chi2_before, "candidates": self.candidates, "winner": self.winner}
        return jsonable(out if self.joint is None else {**out, "joint": self.joint})


@dataclass(frozen=True)
class PoleMatch:
    """The model pole assigned to a measured mode (:func:`assign`), its name and its fn and zeta; all None
    when no pole is within the mode's tolerance."""

    mode: str | None
    fn_hz: float | None
    zeta: float | None


@dataclass(frozen=True)
class ModeRow:
    """Before/after of one measured mode (:func:`modal_table`): measured fn, zeta and their sigmas, the
    pole assigned to it in the nominal and in the corrected model, and its response ratios
    (``ratio -> {"measured", "nominal", "corrected"}``, plain ratios, None without a pole).

    JSON: ``session``, ``source``, ``mode``, ``fn_measured_hz``, ``sigma_fn_hz``, ``zeta_measured``,
    ``sigma_zeta``, ``mode_nominal``, ``fn_nominal_hz``, ``zeta_nominal``, the same for ``corrected``,
    ``ratios``."""

    session: str
    source: str
    mode: str
    fn_measured_hz: float
    sigma_fn_hz: float
    zeta_measured: float
    sigma_zeta: float
    nominal: PoleMatch
    corrected: PoleMatch
    ratios: Mapping[str, Mapping[str, float | None]]

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "session": self.session,
            "source": self.source,
            "mode": self.mode,
            "fn_measured_hz": self.fn_measured_hz,
            "sigma_fn_hz": self.sigma_fn_hz,
            "zeta_measured": self.zeta_measured,
            "sigma_zeta": self.sigma_zeta,
        }
        for key, p in (("nominal", self.nominal), ("corrected", self.corrected)):
            out |= {f"mode_{key}": p.mode, f"fn_{key}_hz": p.fn_hz, f"zeta_{key}": p.zeta}
        return jsonable({**out, "ratios": self.ratios})


@dataclass(frozen=True)
class ModalDiagnosis:
    """Result of :func:`diagnose_modal`: the nominal car ``base``, the corrected ``car`` and the effects
    ``added`` (name, values), the measured modes, the steps, the before/after table, chi2 of the modal
    deltas before/after over ``n`` residuals, the final joint fit (None when nothing was added) and notes
    on what was identified. JSON (diagnosis.json): :meth:`to_json`."""

    base: CarConfig
    car: CarConfig
    added: tuple[tuple[str, list[float]], ...]
    meas: tuple[MeasuredMode, ...]
    steps: tuple[ModalStep, ...]
    table: tuple[ModeRow, ...]
    chi2_before: float
    chi2_after: float
    n: int
    final: Fit | None = None
    notes: tuple[str, ...] = ()

    @property
    def named(self) -> list[str]:
        return [n for n, _ in self.added]

    @property
    def verdict(self) -> str:
        return verdict(self.named)

    @property
    def final_effects(self) -> tuple[FittedEffect, ...]:
        return self.final.effects if self.final else ()

    def to_json(self) -> dict[str, Any]:
        """``mode``, ``verdict``, ``named``, ``final_effects``, ``chi2_before``, ``chi2_after``,
        ``n_residuals``, ``steps``, ``modes`` (the table), ``measured``, ``notes``."""
        return jsonable(
            {
                "mode": "modal-only (no road input: car log)",
                "verdict": self.verdict,
                "named": self.named,
                "final_effects": self.final_effects,
                "chi2_before": self.chi2_before,
                "chi2_after": self.chi2_after,
                "n_residuals": self.n,
                "steps": self.steps,
                "modes": self.table,
                "measured": self.meas,
                "notes": self.notes,
            }
        )


@dataclass(frozen=True, kw_only=True)
class ModalDiagnosisResult(DiagnosisResult):
    """The modal-only route's result (car logs, :func:`run`): the :class:`ModalDiagnosis`, the files
    written and ``timing_s`` (identify, diagnose, total)."""

    route: ClassVar[str] = "modal_only"
    diagnosis: ModalDiagnosis


def modal_table(base: CarConfig, car: CarConfig, meas: Sequence[MeasuredMode]) -> list[ModeRow]:
    """Before/after per measured mode: measured fn, zeta (+- sigma) and ratios against the pole assigned to
    it in the nominal and in the corrected model (and the corrected model's name for it)."""
    rows = []
    sides = {}
    for key, c in (("nominal", base), ("corrected", car)):
        poles = model_poles(c)
        sides[key] = (poles, assign(poles, meas), label_poles(c, poles))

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
                    key: math.exp(ratios(poles[which[i]].response)[k]) if which[i] is not None else None
                    for key, (poles, which, _) in sides.items()
                },
            }
            for k, v in m.ratios.items()
        }
        rows.append(
            ModeRow(
                session=m.session,
                source=m.source,
                mode=m.label,
                fn_measured_hz=m.fn_hz,
                sigma_fn_hz=m.sigma_fn_hz,
                zeta_measured=m.zeta,
                sigma_zeta=m.sigma_zeta,
                nominal=match("nominal", i),
                corrected=match("corrected", i),
                ratios=ratio_rows,
            )
        )
    return rows


def measure(
    sessions: Sequence[Session], base: CarConfig, *, options: OutputOnlyOptions | None = None
) -> tuple[list[MeasuredMode], list[str]]:
    """Identify every session's stable poles (rig.analysis.output_only), keep those carrying at least
    ``MIN_WEIGHT`` of their source's heaviest pole, and label them by the nominal pole assigned to them."""
    meas: list[MeasuredMode] = []
    notes = []
    for s in sessions:
        res = identify(s, options)
        for source, poles in (("hammer", res.hop_poles), ("bump", res.body_poles)):
            top = max((p.weight for p in poles), default=0.0)
            meas += [measured_mode(s.path, source, p) for p in poles if p.weight >= MIN_WEIGHT * top]
        notes.append(
            f"{s.path}: {len(res.blows)} hammer blow(s), {len(res.road_events_s)} road event(s); "
            f"{len(res.hop_poles)} wheel-hop and {len(res.body_poles)} body poles stable across ERA orders"
        )
    if not meas:
        raise ConfigError(
            f"{', '.join(s.path for s in sessions)}: no hammer blow or road event with a stable ERA pole: "
            "nothing to compare with the model"
        )
    poles = model_poles(base)
    labels = label_poles(base, poles)
    labelled = [
        dataclasses.replace(m, label=labels[j] if j is not None else f"unmatched_{m.fn_hz:.2f}hz")
        for m, j in zip(meas, assign(poles, meas), strict=True)
    ]
    return labelled, notes


def diagnose_modal(
    base: CarConfig,
    meas: Sequence[MeasuredMode],
    *,
    max_effects: int = 2,
    effects: Sequence[str] | None = None,
) -> ModalDiagnosis:
    """Hypothesise, fit and rank the library's linear effects on the modal deltas (module docstring)."""
    prob = _Problem(base, meas)
    names = list(effects) if effects is not None else linear_effects()
    added: list[tuple[str, list[float]]] = []
    final: Fit | None = None
    steps = []
    chi0 = prob.chi2([])
    n = prob.residuals([]).size
    for _ in range(max_effects):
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
        if prob.chi2(added) <= n:  # at the noise floor
            break
    car = realise(base, added).car if added else base
    return ModalDiagnosis(
        base=base,
        car=car,
        added=tuple(added),
        meas=tuple(meas),
        steps=tuple(steps),
        table=tuple(modal_table(base, car, meas)),
        chi2_before=chi0,
        chi2_after=prob.chi2(added),
        n=n,
        final=final,
    )


def _fmt(x: Any) -> str:
    return f"{x:.3g}" if isinstance(x, float) and math.isfinite(x) else "-"


def markdown(d: ModalDiagnosis) -> str:
    lines = [
        f"# Modal-only diagnosis: {d.verdict}",
        "",
        f"chi2 of the modal deltas {d.chi2_before:.1f} -> {d.chi2_after:.1f} over {d.n} residuals.",
        "",
    ]
    for nm, v in d.added:
        specs = EFFECTS[nm].params(d.base)
        vals = ", ".join(f"{p.name} = {x:.4g} {p.unit}" for p, x in zip(specs, v, strict=True))
        lines += [f"- {EFFECTS[nm].title} ({nm}): {vals}"]
    lines += [
        "",
        "| session | mode | measured fn Hz | zeta | nominal fn | zeta | corrected fn | zeta | corrected mode"
        " |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in d.table:
        lines.append(
            f"| {Path(r.session).name} | {r.mode} | {_fmt(r.fn_measured_hz)} +- "
            f"{_fmt(r.sigma_fn_hz)} | {_fmt(r.zeta_measured)} | {_fmt(r.nominal.fn_hz)} | "
            f"{_fmt(r.nominal.zeta)} | {_fmt(r.corrected.fn_hz)} | {_fmt(r.corrected.zeta)} | "
            f"{r.corrected.mode or '-'} |"
        )
    lines += ["", *(f"- {n}" for n in d.notes), ""]
    return "\n".join(lines)


def run(
    sessions: Sequence[Session | str | Path],
    car: CarConfig | str | Path,
    outdir: str | Path,
    *,
    max_effects: int = 2,
) -> ModalDiagnosisResult:
    """Read (if paths), identify, diagnose and write ``car_corrected.yaml``, ``report.md`` and
    ``diagnosis.json`` (the diagnosis' JSON, ``files`` and ``timing_s``) into ``outdir``; ``timing_s``:
    identify (reading included), diagnose, total."""
    t0 = time.perf_counter()
    base = car if isinstance(car, CarConfig) else load_car(car)
    read = [s if isinstance(s, Session) else read_session(s) for s in sessions]
    meas, notes = measure(read, base)
    t1 = time.perf_counter()
    d = dataclasses.replace(diagnose_modal(base, meas, max_effects=max_effects), notes=tuple(notes))
    t2 = time.perf_counter()
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    save_car(d.car, out / "car_corrected.yaml", header=f"rig diagnose (modal-only): {d.verdict}")
    (out / "report.md").write_text(markdown(d))
    files = (str(out / "car_corrected.yaml"), str(out / "report.md"), str(out / "diagnosis.json"))
    timing = {"identify": t1 - t0, "diagnose": t2 - t1, "total": time.perf_counter() - t0}
    doc = jsonable({**d.to_json(), "files": files, "timing_s": timing})
    (out / "diagnosis.json").write_text(json.dumps(doc, indent=1))
    return ModalDiagnosisResult(diagnosis=d, files=files, timing_s=timing)
