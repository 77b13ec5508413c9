"""The discrepancy loop: localise, hypothesise, fit, rank, add, repeat (issue 7 workflow a-e).

Statistic: the normalised FRF residual ``r`` of rig.diagnose.measure (log magnitude and phase over the
H1 standard deviation), ``chi2 = sum r^2`` over every usable line of every session; for the true model
``chi2 / N`` is about 1. Each candidate effect is

1. *hypothesised* by a coarse scan of its parameter over its bounds (``GRID`` points): its signature fits
   the data if some value lowers ``chi2`` by more than its BIC price;
2. *fitted* by ``scipy.optimize.least_squares`` (trust-region, bounded) from the best scan point, in
   parameters normalised to their bounds; the standard deviation comes from the Jacobian at the optimum,
   ``cov = (J^T J)^-1 max(chi2 / (N - k), 1)``;
3. *ranked* by ``delta_BIC = chi2_before - chi2_after - k ln N`` (Schwarz 1978).

The winner (largest ``delta_BIC`` above ``BIC_MIN``) is added and every added effect is re-fitted jointly;
the loop stops when no candidate passes, after ``max_effects``, or when the residual is at the noise floor
(``chi2 / N <= FLOOR_CHI2`` in every session). No winner at the first step is "no significant missing effect".

Non-linear and plan-dependent effects are candidates only when the data show their signature
(``Effect.signatures``: amplitude dependence, a jacked ride height, a clipped contact load, static aero
load); the others are listed in ``Diagnosis.not_tested`` with the data they would need. They enter the
FRFs per session: by a statistical linearisation, by their linear form at the session's static aero load,
or (``Effect.feedback``: bump stop, tyre lift-off) exactly, as forces computed from the recorded travels
or loads that drive the linear model as extra measured inputs (:func:`with_feedback`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize

from rig.analysis.results import ModalRow
from rig.core.results import JsonFields, jsonable
from rig.diagnose.effects import CLIPPED_FRACTION, EFFECTS, Effect, ParamSpec
from rig.diagnose.measure import Gap, SessionFrfs, gap, input_frf, pooled_gap, predict, predict_all, residual
from rig.model import CarConfig, build_model
from rig.model.modal import modes

GRID = 7
DC_SIGMAS = 5.0
"""A mean damper travel this many standard errors off static is a jacked ride height."""
GRID_2D = 3
N_FIT = 3
"""Only the effects whose scan fits best are fitted in full (the others cannot win)."""
BIC_MIN = 25.0
"""A winner must beat its BIC price by this much: adjacent Hann-windowed lines are correlated, so chi2
differences are inflated about twofold; 25 keeps the null sessions of the tests free of false positives."""
FLOOR_CHI2 = 1.03
"""The residual is at the noise floor when chi2 per residual is below this (the loop stops)."""
BANDS_HZ = ((0.5, 4.0), (4.0, 8.0), (8.0, 14.0), (14.0, 20.0))
SIGNATURE_TEXT = {
    "amplitude": "FRFs that change between sessions at different amplitudes",
    "jacking": "mean damper travels off the model's static ride height",
    "clipping": "a contact load clipped at zero (tyre lift-off)",
    "aero": "a session with static aero load in its plan",
}


@dataclass(frozen=True)
class State:
    """The model being corrected: the car, the sensor corrections, and the effects added so far."""

    car: CarConfig
    sensors: dict[str, tuple[float, float]] = field(default_factory=dict)
    added: list[tuple[str, list[float]]] = field(default_factory=list)
    base: CarConfig | None = None

    @property
    def nonlinear(self) -> bool:
        return any(EFFECTS[n].kind == "nonlinear" for n, _ in self.added)

    def linear_car(self, meas: SessionFrfs, *, static: bool = False) -> CarConfig:
        """The car for one session: non-linear effects replaced by their linearisation at its amplitude
        (or, for plan-dependent effects, their linear form at its static aero load). ``static``: for the
        mean ride height, leaving out the dynamic forms of ``feedback`` effects (a lifted-off tyre still
        carries its static load)."""
        if not self.nonlinear:
            return self.car
        car = self.base
        for name, values in self.added:
            eff = EFFECTS[name]
            if eff.kind == "linear":
                car = eff.apply(car, values)
            elif eff.feedback is not None and static:
                continue
            elif eff.session is not None:
                car = eff.session(car, values, meas)
            elif eff.kind == "nonlinear":
                car = eff.linearise(car, values, meas.stats)
        return car


def realise(base: CarConfig, added: Sequence[tuple[str, Sequence[float]]]) -> State:
    """The state of ``base`` with ``added`` effects (name, values) applied in order."""
    car, sensors = base, {}
    for name, values in added:
        eff = EFFECTS[name]
        if eff.kind == "sensor":
            for fam, (g, tau) in eff.sensor(values).items():
                g0, t0 = sensors.get(fam, (1.0, 0.0))
                sensors[fam] = (g0 * g, t0 + tau)
        else:
            car = eff.apply(car, values)
    return State(car, sensors, [(n, list(v)) for n, v in added], base)


def predictions(state: State, meas: Sequence[SessionFrfs]) -> list[np.ndarray]:
    """Model FRFs of every session (a non-linear effect enters through its linearisation per session)."""
    if not state.nonlinear:
        return predict_all(build_model(state.car, "full7"), meas, state.sensors)
    return [
        predict(*with_feedback(state, build_model(state.linear_car(m), "full7"), m), state.sensors)
        for m in meas
    ]


def with_feedback(state: State, model: Any, meas: SessionFrfs) -> tuple[Any, SessionFrfs]:
    """The session's model and measurement with the ``feedback`` forces of the added effects as extra
    measured inputs ``f_feedback_<key>`` weighted by the H1 of the force signal against the reference:
    ``damper_<c>`` a generalised force ``-d`` along the corner's damper connection (the ``damper_x_<c>``
    row), ``tyre_<c>`` a force up on the wheel that adds to ``f_cp_<c>``."""
    forces: dict[str, np.ndarray] = {}
    for name, values in state.added:
        eff = EFFECTS[name]
        if eff.feedback is not None:
            for key, f in eff.feedback(state.base or state.car, values, meas).items():
                forces[key] = forces.get(key, 0.0) + f
    if not forces:
        return model, meas
    lin = model.linearised()
    names = tuple(f"f_feedback_{k}" for k in forces)
    cols = np.zeros((lin.B.shape[0], len(names)))
    ou = np.zeros((lin.Ou.shape[0], len(names)))
    for i, key in enumerate(forces):
        kind, c = key.split("_", 1)
        if kind == "damper":
            cols[:, i] = -lin.Oq[lin.output_index(f"damper_x_{c}")]
        else:
            cols[lin.dof_names.index(f"z_u_{c}"), i] = 1.0
            ou[lin.output_index(f"f_cp_{c}"), i] = 1.0
    ext = dataclasses.replace(
        lin, input_names=(*lin.input_names, *names), B=np.hstack([lin.B, cols]), Ou=np.hstack([lin.Ou, ou])
    )
    weights = {**meas.weights, **{n: input_frf(meas, f) for n, f in zip(names, forces.values(), strict=True)}}
    return ext, dataclasses.replace(meas, weights=weights)


def dc_residual(state: State, meas: SessionFrfs, model: Any) -> np.ndarray:
    """Normalised errors of the mean damper travels: the session's static aero load and the mean forces of
    the even effects (``dc_force``), applied quasi-statically to the linearised model
    (``K q = B u_aero - sum E[law] d``), against the measured means (pots zeroed on the static car)."""
    corners = [c for c in meas.dc if f"damper_x_{c}" in model.output_names]
    forces: dict[str, float] = {}
    for name, values in state.added:
        eff = EFFECTS[name]
        if eff.dc_force is not None:
            for c, f in eff.dc_force(state.base or state.car, values, meas).items():
                forces[c] = forces.get(c, 0.0) + f
    rows = {c: model.Oq[model.output_index(f"damper_x_{c}")] for c in corners}
    pred = dict.fromkeys(corners, 0.0)
    aero = {a: f for a, f in meas.aero_n.items() if f"f_{a}" in model.input_names and f}
    if forces or aero:
        lin = model.linearised()
        gen = lin.B @ lin.static_inputs(aero) - sum(f * rows[c] for c, f in forces.items() if c in rows)
        q = np.linalg.solve(lin.K, gen)
        pred = {c: float(rows[c] @ q) for c in corners}
    return np.array([(pred[c] - meas.dc[c][0]) / meas.dc[c][1] for c in corners])


def residuals(state: State, meas: Sequence[SessionFrfs]) -> np.ndarray:
    """FRF residuals of every session (rig.diagnose.measure.residual) and the mean-damper-travel residuals."""
    if not state.nonlinear:
        model = build_model(state.car, "full7")
        models = [model] * len(meas)
        preds = predict_all(model, meas, state.sensors)
    else:
        models = [build_model(state.linear_car(m), "full7") for m in meas]
        preds = [
            predict(*with_feedback(state, mod, m), state.sensors) for mod, m in zip(models, meas, strict=True)
        ]
    statics = any(EFFECTS[n].dc_force is not None for n, _ in state.added) or any(m.aero_n for m in meas)
    if statics and any(EFFECTS[n].feedback is not None for n, _ in state.added):
        models = [build_model(state.linear_car(m, static=True), "full7") for m in meas]
    parts = []
    for p, m, mod in zip(preds, meas, models, strict=True):
        parts += [residual(p, m), dc_residual(state, m, mod)]
    return np.concatenate(parts)


@dataclass(frozen=True)
class Candidate(JsonFields):
    """One effect fitted in a step: its values and their standard deviations (per parameter, SI, in the
    order of ``params``/``units``), chi2 after, delta BIC, how much of the excess its scan explained
    (``signature_fit``), the pooled gap after, and the effect's signature text. JSON: the fields."""

    effect: str
    title: str
    params: tuple[str, ...]
    units: tuple[str, ...]
    values: tuple[float, ...]
    std: tuple[float, ...]
    chi2: float
    delta_bic: float
    signature_fit: float
    gap: Gap
    signature: str


def bounded_fit(
    base: CarConfig,
    free: Sequence[tuple[str, Sequence[float]]],
    fun: Callable[[list[tuple[str, list[float]]]], np.ndarray],
    **least_squares: Any,
) -> tuple[list[list[float]], list[list[float]], float, int]:
    """Bounded least squares of the ``free`` effects' values (normalised to their bounds, from their
    given starts) on the residuals ``fun(free effects)`` (scipy.optimize.least_squares with the options
    ``least_squares``); returns (values, std per effect, chi2, N), the std from the Jacobian scaled by
    ``max(chi2 / (N - k), 1)``. Shared by the FRF fit and the modal-only fit."""
    specs = [list(EFFECTS[n].params(base)) for n, _ in free]
    flat = [p for s in specs for p in s]
    lo = np.array([p.lo for p in flat])
    span = np.array([p.hi for p in flat]) - lo
    span = np.where(span > 0, span, 1.0)
    x0 = np.clip((np.concatenate([np.asarray(v, float) for _, v in free]) - lo) / span, 0.0, 1.0)

    def unpack(x: np.ndarray) -> list[tuple[str, list[float]]]:
        v, out, i = lo + x * span, [], 0
        for (name, _), s in zip(free, specs, strict=True):
            out.append((name, [float(a) for a in v[i : i + len(s)]]))
            i += len(s)
        return out

    res = scipy.optimize.least_squares(lambda x: fun(unpack(x)), x0, bounds=(0.0, 1.0), **least_squares)
    chi2, n, k = float(res.fun @ res.fun), res.fun.size, x0.size
    try:
        cov = np.linalg.inv(res.jac.T @ res.jac) * max(chi2 / max(n - k, 1), 1.0)
        std_x = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        std_x = np.full(k, np.inf)
    values = unpack(res.x)
    std, i = [], 0
    for s in specs:
        std.append([float(a) for a in (std_x[i : i + len(s)] * span[i : i + len(s)])])
        i += len(s)
    return [v for _, v in values], std, chi2, n


def grid_scan(
    specs: Sequence[ParamSpec], chi2: Callable[[list[float]], float], *, n_single: int, n_multi: int
) -> tuple[list[float], float]:
    """Best point of a grid over the parameters' bounds (``n_single`` points for one parameter,
    ``n_multi`` per parameter for more, each axis plus its start) by ``chi2(point)``; shared by both
    fits."""
    axes = [
        np.unique(np.append(np.linspace(p.lo, p.hi, n_single if len(specs) == 1 else n_multi), p.start))
        for p in specs
    ]
    best: tuple[list[float], float] = ([p.start for p in specs], math.inf)
    for point in itertools.product(*axes):
        values = [float(g) for g in point]
        c = chi2(values)
        if c < best[1]:
            best = (values, c)
    return best


def fit_effects(
    base: CarConfig,
    fixed: Sequence[tuple[str, Sequence[float]]],
    free: Sequence[tuple[str, Sequence[float]]],
    meas: Sequence[SessionFrfs],
) -> tuple[list[list[float]], list[list[float]], float, int]:
    """Least-squares fit of the ``free`` effects' values (from their given starts) on top of ``base`` +
    ``fixed``; returns (values, std per effect, chi2, N)."""
    return bounded_fit(
        base,
        free,
        lambda added: residuals(realise(base, [*fixed, *added]), meas),
        diff_step=1e-4,
        x_scale=0.1,
        max_nfev=40,
    )


def scan(state: State, base: CarConfig, name: str, meas: Sequence[SessionFrfs]) -> tuple[list[float], float]:
    """Hypothesis test by a grid over the bounds (one-parameter effects; more: the start values)."""

    def chi2(values: list[float]) -> float:
        r = residuals(realise(base, [*state.added, (name, values)]), meas)
        return float(r @ r)

    return grid_scan(EFFECTS[name].params(base), chi2, n_single=GRID, n_multi=GRID_2D)


@dataclass(frozen=True)
class StepResult:
    """One pass of the loop: candidates ranked, the winner, and the state after adding it."""

    candidates: tuple[Candidate, ...]
    winner: Candidate | None
    state: State
    gap_before: Gap
    gap_after: Gap

    def to_json(self) -> dict[str, Any]:
        """``winner`` (null when none passed), ``candidates``, ``gap_before``, ``gap_after``."""
        return jsonable(
            {
                "winner": self.winner,
                "candidates": self.candidates,
                "gap_before": self.gap_before,
                "gap_after": self.gap_after,
            }
        )


def step(
    base: CarConfig, state: State, meas: Sequence[SessionFrfs], *, effects: Sequence[str] | None = None
) -> StepResult:
    """Hypothesise, fit and rank every effect not yet added; add the winner and re-fit all added jointly."""
    r0 = residuals(state, meas)
    chi0, n = float(r0 @ r0), r0.size
    g0 = pooled_gap(predictions(state, meas), meas)
    done = {a for a, _ in state.added}
    scans = {}
    for name in effects or list(EFFECTS):
        if name not in done:
            start, c_scan = scan(state, base, name, meas)
            if chi0 - c_scan - len(EFFECTS[name].params(base)) * math.log(n) > 0:
                scans[name] = (start, c_scan)
    cands = []
    for name in sorted(scans, key=lambda nm: scans[nm][1])[:N_FIT]:
        eff: Effect = EFFECTS[name]
        k = len(eff.params(base))
        start, c_scan = scans[name]
        values, std, chi2, _ = fit_effects(base, state.added, [(name, start)], meas)
        trial = realise(base, [*state.added, (name, values[0])])
        cands.append(
            Candidate(
                effect=name,
                title=eff.title,
                params=tuple(p.name for p in eff.params(base)),
                units=tuple(p.unit for p in eff.params(base)),
                values=tuple(values[0]),
                std=tuple(std[0]),
                chi2=chi2,
                delta_bic=chi0 - chi2 - k * math.log(n),
                signature_fit=(chi0 - c_scan) / max(chi0 - n, chi0 - c_scan, 1e-12),
                gap=pooled_gap(predictions(trial, meas), meas),
                signature=eff.signature,
            )
        )
    cands.sort(key=lambda c: -c.delta_bic)
    winner = cands[0] if cands and cands[0].delta_bic > BIC_MIN else None
    if winner is None:
        return StepResult(tuple(cands), None, state, g0, g0)
    free = [*state.added, (winner.effect, winner.values)]
    values, std, chi2, _ = fit_effects(base, [], free, meas)
    new = realise(base, [(nm, v) for (nm, _), v in zip(free, values, strict=True)])
    winner = dataclasses.replace(winner, values=tuple(values[-1]), std=tuple(std[-1]), chi2=chi2)
    return StepResult(tuple(cands), winner, new, g0, pooled_gap(predictions(new, meas), meas))


def verdict(named: Sequence[str]) -> str:
    """The one-line verdict of a diagnosis (FRF or modal-only) that named the effects ``named``."""
    return "missing effect(s): " + ", ".join(named) if named else "no significant missing effect"


@dataclass(frozen=True)
class LocalGap(JsonFields):
    """The gap of one FRF of one session over a band (``band_hz`` None: all its lines), its noise floor
    and excess (:class:`Gap`), its chi2 per line and whether that is a significant excess
    (:func:`localise`)."""

    session: str
    frf: str
    band_hz: tuple[float, float] | None
    gap_db: float
    floor_db: float
    excess_db: float
    chi2_per_line: float
    significant: bool

    def to_json(self) -> dict[str, Any]:
        """The fields, ``band_hz`` ``"all"`` for the whole band."""
        return {**super().to_json(), "band_hz": list(self.band_hz) if self.band_hz else "all"}


@dataclass(frozen=True)
class FrfGap(JsonFields):
    """Before/after gap (dB) of one FRF of one session, its noise floor and excess (:func:`frf_table`)."""

    session: str
    frf: str
    gap_before_db: float
    gap_after_db: float
    floor_db: float
    excess_before_db: float
    excess_after_db: float


@dataclass(frozen=True)
class AmplitudeCheck(JsonFields):
    """Two sessions driven alike at different input levels (RMS wheelpan velocity, m/s): chi2 per line of
    the difference of their measured FRFs and whether it shows amplitude dependence
    (:func:`amplitude_dependence`)."""

    sessions: tuple[str, str]
    input_rms_m_per_s: tuple[float, float]
    chi2_per_line: float
    amplitude_dependent: bool


@dataclass(frozen=True)
class SessionGap:
    """The :class:`Gap` of one session; JSON: ``session`` and the gap's keys."""

    session: str
    gap: Gap

    def to_json(self) -> dict[str, Any]:
        return {"session": self.session, **self.gap.to_json()}


@dataclass(frozen=True)
class Resimulation(JsonFields):
    """Per session, the gap of the time-domain re-simulation of the nominal and of the corrected car
    (:func:`resimulated_gaps`)."""

    nominal: tuple[SessionGap, ...]
    corrected: tuple[SessionGap, ...]


@dataclass(frozen=True)
class ModeComparison:
    """One row of the modal comparison: seed 000's table row for a model state
    (:class:`rig.analysis.results.ModalRow` of rig.analysis.pipeline.modal_table: ``mode``, the model pole's
    ``fn_theory_hz``, the measured circle fits ``fn_measured_hz``/``zeta`` ...) and the same circle fit
    applied to the model's own predicted FRFs (``fn_model_fit_hz``/``zeta_model_fit``, like for like).
    JSON: the table row's keys, then these two."""

    analysis: ModalRow
    fn_model_fit_hz: tuple[float, ...]
    zeta_model_fit: tuple[float, ...]

    @property
    def mode(self) -> str:
        return self.analysis.mode

    @property
    def fn_theory_hz(self) -> float | None:
        return self.analysis.fn_theory_hz

    @property
    def fn_measured_hz(self) -> tuple[float, ...]:
        return self.analysis.fn_measured_hz

    @property
    def zeta(self) -> tuple[float, ...]:
        return self.analysis.zeta

    def to_json(self) -> dict[str, Any]:
        return jsonable(
            {
                **self.analysis.to_json(),
                "fn_model_fit_hz": self.fn_model_fit_hz,
                "zeta_model_fit": self.zeta_model_fit,
            }
        )


@dataclass(frozen=True)
class ModalComparison(JsonFields):
    """The modal comparison of the nominal and the corrected car, row for row (:func:`modal_comparison`)."""

    nominal: tuple[ModeComparison, ...]
    corrected: tuple[ModeComparison, ...]


@dataclass(frozen=True)
class Diagnosis:
    """The whole workflow's result (see :func:`diagnose`): the nominal car ``base``, the corrected state
    ``final``, the steps that added an effect (or the first, when none did), the localisation of the
    nominal gap, the modal comparison, the per-FRF and pooled gaps before/after, the amplitude checks,
    ``excess_reduction`` (:func:`excess_reduction`), the time-domain re-simulation (None unless run),
    the measurements and the effects not tested. JSON (diagnosis.json): :meth:`to_json`."""

    base: CarConfig
    final: State
    steps: tuple[StepResult, ...]
    localisation: tuple[LocalGap, ...]
    modal: ModalComparison
    frf_table: tuple[FrfGap, ...]
    gap_before: Gap
    gap_after: Gap
    amplitude: tuple[AmplitudeCheck, ...]
    excess_reduction: float
    resimulated: Resimulation | None = None
    meas: tuple[SessionFrfs, ...] = field(repr=False, default=())
    not_tested: Mapping[str, str] = field(default_factory=dict)
    """Effects left out because no session shows the data their signature needs (effect -> why)."""

    @property
    def named(self) -> list[str]:
        return [n for n, _ in self.final.added]

    @property
    def verdict(self) -> str:
        return verdict(self.named)

    @property
    def sensor_corrections(self) -> dict[str, dict[str, float]]:
        """Per sensor family the fitted ``gain`` and ``latency_s`` (not part of the ride model)."""
        return {k: {"gain": g, "latency_s": t} for k, (g, t) in self.final.sensors.items()}

    def to_json(self) -> dict[str, Any]:
        """``verdict``, ``named``, ``gap_before``/``gap_after`` (:class:`Gap`), ``excess_reduction``,
        ``steps``, ``final_effects`` (``effect``, ``values``), ``sensor_corrections``, ``localisation``
        (the significant rows), ``modal``, ``frf_table``, ``amplitude_dependence``,
        ``time_domain_resimulation`` ({} unless run), ``not_tested``."""
        return jsonable(
            {
                "verdict": self.verdict,
                "named": self.named,
                "gap_before": self.gap_before,
                "gap_after": self.gap_after,
                "excess_reduction": self.excess_reduction,
                "steps": self.steps,
                "final_effects": [{"effect": n, "values": v} for n, v in self.final.added],
                "sensor_corrections": self.sensor_corrections,
                "localisation": [r for r in self.localisation if r.significant],
                "modal": self.modal,
                "frf_table": self.frf_table,
                "amplitude_dependence": self.amplitude,
                "time_domain_resimulation": self.resimulated or {},
                "not_tested": self.not_tested,
            }
        )


def excess_reduction(base: CarConfig, final: State, meas: Sequence[SessionFrfs]) -> float:
    """Fraction of the excess over the noise floor removed by the corrections: per session
    ``max(chi2 - n, 0)`` (the squared excess gap times the information), summed over sessions so that a
    gap confined to one test is not diluted by the others."""
    before = sum(max(g.chi2 - g.n, 0.0) for g in session_gaps(State(base), meas))
    after = sum(max(g.chi2 - g.n, 0.0) for g in session_gaps(final, meas))
    return float(1.0 - after / before) if before > 0 else 0.0


def session_gaps(state: State, meas: Sequence[SessionFrfs]) -> list[Gap]:
    """:class:`Gap` of each session (a gap confined to one test is not diluted by the others)."""
    return [gap(p, m) for p, m in zip(predictions(state, meas), meas, strict=True)]


def localise(state: State, meas: Sequence[SessionFrfs]) -> list[LocalGap]:
    """Per session, FRF and band: gap, noise floor, excess, and whether the excess is significant
    (the FRF's chi2 per line above ``1 + 4 sqrt(2 / n)``, a 4-sigma chi-square excursion)."""
    out = []
    for pred, m in zip(predictions(state, meas), meas, strict=True):
        for i, name in enumerate(m.names):
            if not m.mask[i].any():
                continue
            for band in (None, *BANDS_HZ):
                sel = m.mask[i] & ((m.f_hz >= band[0]) & (m.f_hz <= band[1]) if band else True)
                if sel.sum() < 3:
                    continue
                lr = np.log(pred[i, sel] / m.h[i, sel]) / m.sigma[i, sel]
                chi = float(np.mean(lr.real**2 + lr.imag**2) / 2)
                g = gap(pred, m, [i], band)
                out.append(
                    LocalGap(
                        session=m.name,
                        frf=name,
                        band_hz=band,
                        gap_db=g.gap_db,
                        floor_db=g.floor_db,
                        excess_db=g.excess_db,
                        chi2_per_line=chi,
                        significant=bool(chi > 1 + 4 * math.sqrt(2 / (2 * sel.sum()))),
                    )
                )
    return out


def frf_table(before: State, after: State, meas: Sequence[SessionFrfs]) -> list[FrfGap]:
    """Before/after gap per FRF of every session."""
    rows = []
    for pb, pa, m in zip(predictions(before, meas), predictions(after, meas), meas, strict=True):
        for i, name in enumerate(m.names):
            if not m.mask[i].any():
                continue
            gb, ga = gap(pb, m, [i]), gap(pa, m, [i])
            rows.append(
                FrfGap(
                    session=m.name,
                    frf=name,
                    gap_before_db=gb.gap_db,
                    gap_after_db=ga.gap_db,
                    floor_db=gb.floor_db,
                    excess_before_db=gb.excess_db,
                    excess_after_db=ga.excess_db,
                )
            )
    return rows


def amplitude_dependence(meas: Sequence[SessionFrfs]) -> list[AmplitudeCheck]:
    """Sessions driven the same way at different amplitudes: the gap between their measured FRFs over
    the floor of both (a linear car gives the same FRF at every amplitude)."""
    out = []
    for i, a in enumerate(meas):
        for b in meas[i + 1 :]:
            if a.reference != b.reference or a.names != b.names or a.f_hz.shape != b.f_hz.shape:
                continue
            same = all(
                np.allclose(np.median(a.weights[k].real), np.median(b.weights[k].real), atol=0.1)
                for k in a.weights
                if k in b.weights
            ) and all(abs(a.aero_n.get(k, 0.0) - b.aero_n.get(k, 0.0)) <= 1.0 for k in {*a.aero_n, *b.aero_n})
            if not same:
                continue
            m = a.mask & b.mask
            lr = np.log(a.h[m] / b.h[m]) / np.hypot(a.sigma[m], b.sigma[m])
            chi = float(np.mean(lr.real**2 + lr.imag**2) / 2) if lr.size else float("nan")
            out.append(
                AmplitudeCheck(
                    sessions=(a.name, b.name),
                    input_rms_m_per_s=(a.input_rms_m_per_s, b.input_rms_m_per_s),
                    chi2_per_line=chi,
                    amplitude_dependent=bool(lr.size and chi > 1 + 4 * math.sqrt(1 / lr.size)),
                )
            )
    return out


def measured_modes(
    meas: Sequence[SessionFrfs], preds: Sequence[np.ndarray] | None = None
) -> dict[str, list[Any]]:
    """Circle fits (rig.analysis.modal_id) of the heave, pitch and roll FRFs, each from the session where
    that FRF is best excited; of the model's predicted FRFs ``preds`` (same lines and validity) if given."""
    from rig.analysis.modal_id import circle_fit
    from rig.analysis.pipeline import modal_form

    out = {}
    for body in ("heave", "pitch", "roll"):
        cands = [k for k, m in enumerate(meas) if body in m.names and m.mask[m.names.index(body)].any()]
        if not cands:
            continue
        k = max(cands, key=lambda j: float(np.mean(meas[j].coherence[meas[j].names.index(body)])))
        best = meas[k]
        i = best.names.index(body)
        frf = best.h[i] if preds is None else preds[k][i]
        h, oo, io = modal_form(best.specs[i], frf, best.f_hz, best.weights, "displacement")
        out[body] = circle_fit(
            best.f_hz, h, output_order=oo, input_order=io, band_hz=(0.5, 20.0), valid=best.coherence[i] >= 0.8
        )
    return out


def modal_comparison(nominal: State, corrected: State, meas: Sequence[SessionFrfs]) -> ModalComparison:
    """Seed 000's table (rig.analysis.pipeline.modal_table) against the nominal and the corrected state,
    plus ``fn_model_fit_hz``/``zeta_model_fit``: the same circle fit applied to the model's own predicted
    FRFs (like for like: a circle fit of a heavily damped, coupled mode is not the pole frequency)."""
    from rig.analysis.pipeline import modal_table

    circles = measured_modes(meas)

    def rows(st: State) -> tuple[ModeComparison, ...]:
        model_fits = measured_modes(meas, predictions(st, meas))
        out = []
        for row in modal_table(modes(build_model(st.car, "full7")), circles, {}):
            fits = model_fits.get(row.mode, [])
            lo, hi = (0.6 * row.fn_theory_hz, 1.6 * row.fn_theory_hz) if row.fn_theory_hz else (0, np.inf)
            sel = [c for c in fits if lo <= c.fn_hz <= hi] if row.mode in model_fits else []
            out.append(ModeComparison(row, tuple(c.fn_hz for c in sel), tuple(c.zeta for c in sel)))
        return tuple(out)

    return ModalComparison(nominal=rows(nominal), corrected=rows(corrected))


def resimulate(car: CarConfig, meas: SessionFrfs, *, physics_dt_s: float = 0.001) -> np.ndarray:
    """Time-domain check of a (possibly non-linear) car: re-simulate the session's recorded wheelpan motion
    (interpolated to the physics step; velocity by ``np.gradient``) through rig.model's stepper and estimate
    the FRFs exactly as from the measurement; returns them on the measured FRFs' lines (n_frf, freq).
    A session's static aero load is applied too, ramped in during an unrecorded lead-in (as recorded,
    rig.diagnose.synthetic.truth_signals)."""
    from rig.analysis.synth import simulate_roles
    from rig.diagnose.measure import frfs_from_signals
    from rig.diagnose.synthetic import aero_ramp

    model = build_model(car, "full7")
    sig = meas.signals
    n = next(iter(sig.values())).size
    t = np.arange(n) / meas.fs_hz
    tf = np.arange(0.0, t[-1], physics_dt_s)
    u = np.zeros((len(model.input_names), tf.size))
    for i, name in enumerate(model.input_names):
        role = f"wheelpan_{name[3:]}" if name.startswith("zr_") else None
        if role in sig:
            u[i] = np.interp(tf, t, sig[role])
            u[model.input_names.index(f"vr_{name[3:]}")] = np.gradient(u[i], physics_dt_s)
    aero = {a: f for a, f in meas.aero_n.items() if f"f_{a}" in model.input_names and f}
    lead, ramp = aero_ramp(tf.size, physics_dt_s) if aero else (0, None)
    if lead:
        u = np.hstack([np.repeat(u[:, :1], lead, axis=1), u])
        u[[i for i, nm in enumerate(model.input_names) if nm.startswith("vr_")], :lead] = 0.0
        for a, f in aero.items():
            u[model.input_index(f"f_{a}")] = f * ramp
    roles = simulate_roles(model, u, physics_dt_s, static_loads_n=model.static_corner_loads_n())
    roles = {r: v[lead:] for r, v in roles.items()}
    step_n = round(1.0 / (meas.fs_hz * physics_dt_s))
    sampled = {r: v[::step_n] for r, v in roles.items() if r in sig}
    sim = frfs_from_signals(meas.name, sampled, meas.fs_hz, car)
    return np.stack(
        [
            sim.h[sim.names.index(nm)] if nm in sim.names else np.full(meas.f_hz.size, np.nan)
            for nm in meas.names
        ]
    )


def resimulated_gaps(car: CarConfig, meas: Sequence[SessionFrfs]) -> tuple[SessionGap, ...]:
    """Per session: the gap of the time-domain re-simulation of ``car`` (:func:`resimulate`)."""
    out = []
    for m in meas:
        h = resimulate(car, m)
        h = np.where(np.isfinite(h), h, m.h)
        out.append(SessionGap(m.name, gap(h, m)))
    return tuple(out)


def _bic(state: State, meas: Sequence[SessionFrfs]) -> float:
    r = residuals(state, meas)
    k = sum(len(EFFECTS[n].params(state.base or state.car)) for n, _ in state.added)
    return float(r @ r) + k * math.log(r.size)


def revisit(base: CarConfig, state: State, steps: Sequence[StepResult], meas: Sequence[SessionFrfs]) -> State:
    """Greedy selection can take an effect that explains two hidden ones partly (a rear wheel-rate error
    looks like a rear heave spring plus roll stiffness): with several effects added, each is swapped for
    the runner-up candidates of its step, all re-fitted jointly, and the swap kept if the BIC drops."""
    best, best_bic = state, _bic(state, meas)
    for i, st in enumerate(steps):
        for alt in st.candidates[1:]:
            names = [n for n, _ in best.added]
            if alt.effect in names:
                continue
            trial = list(best.added)
            trial[i] = (alt.effect, alt.values)
            values, _, _, _ = fit_effects(base, [], trial, meas)
            cand = realise(base, [(n, v) for (n, _), v in zip(trial, values, strict=True)])
            bic = _bic(cand, meas)
            if bic < best_bic - BIC_MIN:
                best, best_bic = cand, bic
    return best


def diagnose(
    base: CarConfig,
    meas: Sequence[SessionFrfs],
    *,
    max_effects: int = 3,
    effects: Sequence[str] | None = None,
    resimulate_check: bool = False,
) -> Diagnosis:
    """Run the loop (module docstring) on measured sessions against the nominal car ``base``.

    When a non-linear effect was added (or ``resimulate_check``), the nominal and corrected cars are also
    re-simulated in the time domain on the recorded inputs (:func:`resimulated_gaps`): the corrected car's
    non-linear elements themselves, not their linearisation, must close the gap."""
    state = State(base)
    steps = []
    loc = localise(state, meas)
    amp = amplitude_dependence(meas)
    nominal = build_model(base, "full7")
    flags = {
        "amplitude": any(a.amplitude_dependent for a in amp),
        "jacking": any(
            np.any(np.abs(dc_residual(State(base), m, nominal)) > DC_SIGMAS) for m in meas if m.dc
        ),
        "clipping": any(f > CLIPPED_FRACTION for m in meas for f in m.unloaded.values()),
        "aero": any(abs(f) > 0 for m in meas for f in m.aero_n.values()),
    }
    not_tested = {}
    if effects is None:
        effects = []
        for n, e in EFFECTS.items():
            if e.signatures is not None:
                ok = any(flags[s] for s in e.signatures)
            else:  # amplitude dependence (friction, digressive), a jacked ride height (asymmetry)
                ok = e.kind != "nonlinear" or flags["jacking" if e.dc_force is not None else "amplitude"]
            if ok:
                effects.append(n)
            else:
                needs = e.signatures or ("jacking" if e.dc_force is not None else "amplitude",)
                not_tested[n] = "not identifiable from these sessions: needs " + " or ".join(
                    SIGNATURE_TEXT[s] for s in needs
                )
    for _ in range(max_effects):
        # a multi-input session's sigma is an upper bound (rig.diagnose.measure): chi2 / N below 1 there
        # is no evidence of the floor, the BIC decides
        floor = [
            g.chi2 / max(g.n, 1) for g, m in zip(session_gaps(state, meas), meas, strict=True) if not m.inputs
        ]
        if floor and max(floor) <= FLOOR_CHI2:
            break
        res = step(base, state, meas, effects=effects)
        if res.winner is None:
            steps.append(res)
            break
        steps.append(res)
        state = res.state
    if len(state.added) > 1:
        state = revisit(base, state, [s for s in steps if s.winner is not None], meas)
    g0 = pooled_gap(predictions(State(base), meas), meas)
    g1 = pooled_gap(predictions(state, meas), meas)
    return Diagnosis(
        base=base,
        final=state,
        steps=tuple(s for s in steps if s.winner is not None) or tuple(steps[:1]),
        localisation=tuple(loc),
        modal=modal_comparison(State(base), state, meas),
        frf_table=tuple(frf_table(State(base), state, meas)),
        gap_before=g0,
        gap_after=g1,
        amplitude=tuple(amp),
        excess_reduction=excess_reduction(base, state, meas),
        resimulated=(
            Resimulation(resimulated_gaps(base, meas), resimulated_gaps(state.car, meas))
            if resimulate_check or state.nonlinear
            else None
        ),
        meas=tuple(meas),
        not_tested=not_tested,
    )
