"""Session analysis: read, derive the seed 002 channels, estimate FRFs, compare with the nominal car,
identify modes (seed 000 table). :func:`analyse_session` computes, :func:`rig.analysis.report.process_session`
also writes plots, exports and the report.

Reference input: the most strongly driven wheelpan (position feedback ``wheelpan_<c>``, else the
command ``cmd_wheelpan_<c>``), or the most strongly driven aero actuator when no wheelpan moves.
Every FRF is relative to it (seed 002 eqs 17-18 use the front-left wheelpan of a heave test); the
model overlay accounts for how the other inputs moved relative to it (rig.analysis.compare). Inputs
that never move (e.g. aero commands held at 0 N) are left out, so their span (commands are sent only
while the plan runs) does not cut the record.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import yaml

from rig.analysis import compare
from rig.analysis.band import COHERENT_FRACTION, DrivenBand, driven_band, is_coherent
from rig.analysis.frf import (
    COHERENCE_MIN,
    CORNERS,
    INPUT_COHERENT_MIN,
    BodyGeometry,
    FrfOptions,
    FrfSet,
    FrfSpec,
    as_channels,
    derived_signals,
    estimate_frf,
    estimate_mimo_frf,
    frf_specs,
    independent_inputs,
    inputs_fully_coherent,
    shown_frf,
)
from rig.analysis.modal_id import (
    CircleFit,
    DecayFit,
    PeakPick,
    circle_fit,
    find_peaks,
    fit_decays,
    half_power,
)
from rig.analysis.reader import Session
from rig.analysis.results import (
    AnalysisSummary,
    FrfSettings,
    FrfSummary,
    MimoSummary,
    ModalRow,
    TheoryMode,
)
from rig.analysis.streams import Signal
from rig.daq.format import ATTACH_CAR, ATTACH_PLAN
from rig.errors import ConfigError, RigError
from rig.model import CarConfig, Model, build_model, car_from_dict, load_car
from rig.model.frf import input_vectors
from rig.model.modal import Mode, modes

OUTPUT_PREFIXES = ("acc_sprung_", "acc_unsprung_", "load_", "damper_")
MODAL_FRFS = ("heave", "pitch", "roll", *(f"unsprung_{c}" for c in CORNERS))


@dataclass(frozen=True, kw_only=True)
class ProcessOptions:
    """Options of the session analysis (keyword-only). ``reference``: input role or ``auto``;
    ``car_path``: nominal car file overriding the session's ``car.yaml`` attachment; ``event_times_s``:
    the drops or blows of a log without inputs, when the user knows them (else they are detected);
    ``allow_truncated`` / ``allow_damaged``: read a file cut short / with chunks failing their CRC
    (:func:`rig.analysis.reader.read_session`)."""

    frf: FrfOptions = field(default_factory=FrfOptions)
    damping_form: str = "viscous"
    reference: str = "auto"
    car_path: str | None = None
    allow_truncated: bool = True
    allow_damaged: bool = False
    plots: bool = True
    exports: bool = True
    event_times_s: tuple[float, ...] = ()


@dataclass(frozen=True)
class Analysis:
    """Everything computed from one session (shapes: frequency last): the FRF estimate, the FRFs as
    shown (by spec name: FRF, coherence, model overlay, the form each modal fit used, and for a
    multi-input estimate the partial FRFs by input role) and ``summary``, the typed summary.json
    (reference, estimator, FRF peaks and gaps, modal fits and table, notes)."""

    session: Session
    car: CarConfig | None
    model: Model | None
    frfs: FrfSet
    specs: list[FrfSpec]
    shown: dict[str, np.ndarray]
    coherence: dict[str, np.ndarray]
    model_shown: dict[str, np.ndarray]
    fit_frfs: dict[str, tuple[np.ndarray, int, int]]
    summary: AnalysisSummary
    partials: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


@dataclass(frozen=True)
class AnalysisContext:
    """The session-wide state of one FRF analysis, handed from :func:`analyse_session` to the
    multi-input estimate (:func:`_mimo`, :func:`_mimo_views`) and to :func:`_finish`.

    Every signal is on one grid of ``n`` samples from ``t0_s`` (s) at ``fs_hz``, a
    rig.analysis.streams.Signal read block by block (never whole but one channel for a decay fit):
    ``signals`` holds the input and output roles, ``derived`` the seed 002 channels
    (rig.analysis.frf.derived_signals) the FRFs are estimated for.
    ``inputs`` maps each moving input role to its model input (``FL`` .. ``RR``,
    ``f_<actuator>``); ``reference`` is the role every single-input FRF is relative to, ``quantity``
    what it is (``displacement`` or ``force``). ``notes`` collects what the analysis has to say as it
    goes (the one mutable part)."""

    session: Session
    options: ProcessOptions
    car: CarConfig | None
    model: Model | None
    t0_s: float
    n: int
    fs_hz: float
    signals: dict[str, Signal]
    inputs: dict[str, str]
    outputs: list[str]
    reference: str
    quantity: str
    derived: dict[str, Signal]
    notes: list[str]

    @property
    def band_hz(self) -> tuple[float, float]:
        """The analysis band (Hz) of the FRF options."""
        return (self.options.frf.f_min_hz, self.options.frf.f_max_hz)

    @property
    def names(self) -> list[str]:
        """The derived channels, in estimation order."""
        return list(self.derived)

    @property
    def output_orders(self) -> list[int]:
        """Derivative order of each derived channel as measured (2: acceleration, 0: displacement/force)."""
        return [2 if n.endswith("_acc") or n.startswith("acc_") else 0 for n in self.derived]


def nominal_car(session: Session, car_path: str | None = None) -> CarConfig | None:
    """The session's nominal car: ``car_path`` if given, else its ``car.yaml`` attachment, else None."""
    if car_path:
        return load_car(car_path)
    data = session.attachments.get(ATTACH_CAR)
    if data is None:
        return None
    try:
        parsed = yaml.safe_load(data.decode())
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise ConfigError(
            f"{session.path}:{ATTACH_CAR}: not valid YAML ({str(err).splitlines()[0]})"
        ) from err
    return car_from_dict(parsed, path=f"{session.path}:{ATTACH_CAR}")


def body_geometry(car: CarConfig) -> BodyGeometry | None:
    """Sensor geometry for eqs 13-14 from the car's sensor points (front/rear x, left-right y)."""
    s = car.sensors
    if not s or car.a_m is None:
        return None
    front, rear = s.get("front"), s.get("rear")
    a = front.x_m if front else car.a_m
    b = -rear.x_m if rear else car.b_m
    tf = (s["fl"].y_m - s["fr"].y_m) if "fl" in s and "fr" in s else (car.track_front_m or 0.0)
    tr = (s["rl"].y_m - s["rr"].y_m) if "rl" in s and "rr" in s else (car.track_rear_m or 0.0)
    return BodyGeometry(a_m=a, b_m=b, track_front_m=tf, track_rear_m=tr)


def wheelpan_inputs(roles: Iterable[str]) -> dict[str, str]:
    """Wheelpan input role -> model input name (FL..RR), the position feedback ``wheelpan_<c>`` preferred
    to the command ``cmd_wheelpan_<c>``; shared with rig.diagnose.measure."""
    present = set(roles)
    out = {}
    for c, name in compare.CORNER_INPUTS.items():
        role = next((r for r in (f"wheelpan_{c}", f"cmd_wheelpan_{c}") if r in present), None)
        if role:
            out[role] = name
    return out


def _inputs(session: Session) -> dict[str, str]:
    """Input role -> model input name (FL..RR wheelpans, f_<actuator>)."""
    out = wheelpan_inputs(session.channels)
    for role in session.channels:
        if role.startswith("cmd_aero_"):
            out[role] = "f_" + role[len("cmd_aero_") :]
    return out


def _peak(f_hz: np.ndarray, h: np.ndarray, ok: np.ndarray) -> tuple[float, float]:
    """The largest interior local maximum of |h| on trusted lines (modal_id.find_peaks), refined by a
    parabola through it and its neighbours; NaN when |h| has no interior maximum (e.g. it only falls
    or rises across the band: the band-edge value is no peak)."""
    cand = find_peaks(f_hz, h, valid=ok, prominence_rel=0.0, max_peaks=f_hz.size)
    if not cand:
        return float("nan"), float("nan")
    mag = np.abs(h)
    k = max(cand, key=lambda i: mag[i])
    y0, y1, y2 = mag[k - 1], mag[k], mag[k + 1]
    f, m = float(f_hz[k]), float(y1)
    den = y0 - 2 * y1 + y2
    if den < 0:
        d = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))
        f, m = float(f + d * (f_hz[1] - f_hz[0])), float(y1 - 0.25 * (y0 - y2) * d)
    return f, m


def analyse_session(session: Session, options: ProcessOptions | None = None) -> Analysis:
    """FRFs, model comparison and modal identification of a read session (module docstring)."""
    opts = options or ProcessOptions()
    fo = opts.frf
    notes: list[str] = []
    car = nominal_car(session, opts.car_path)
    if car is None:
        notes.append(
            "no nominal car (no car.yaml attachment): no body transforms from geometry, no model overlay"
        )
    model = None
    if car is not None and "full7" in car.kinds:
        model = build_model(car, "full7")
    geometry = body_geometry(car) if car is not None else None
    inputs = _inputs(session)
    if not inputs:
        from rig.analysis.output_only import OutputOnlyOptions, analyse_output_only

        return analyse_output_only(
            session,
            car=car,
            model=model,
            notes=notes,
            band_hz=(fo.f_min_hz, fo.f_max_hz),
            options=OutputOnlyOptions(event_times_s=opts.event_times_s),
        )
    moving = {
        r: m for r, m in inputs.items() if session.channels[r].signal().ptp() > 0 or r == opts.reference
    }
    inputs = moving or inputs
    outputs = [r for r in sorted(session.channels) if r.startswith(OUTPUT_PREFIXES)]
    roles = list(inputs) + outputs
    grid = session.grid(roles)
    t01 = grid.t(0, 2)
    fs_hz = 1.0 / float(t01[1] - t01[0])
    sig = dict(zip(roles, grid.signals(), strict=True))
    spread = {r: float(np.std(sig[r])) for r in inputs}
    wheel = {r: s for r, s in spread.items() if not r.startswith("cmd_aero_")}
    if opts.reference != "auto":
        if opts.reference not in inputs:
            raise ConfigError(f"reference input {opts.reference!r} not in session; inputs: {sorted(inputs)}")
        reference = opts.reference
    else:
        pool = wheel if wheel and max(wheel.values()) > 1e-6 else spread
        reference = max(pool, key=lambda r: pool[r])
    if spread[reference] <= 0:
        raise ConfigError(f"{session.path}: reference input {reference} does not move (std 0)")
    quantity = "force" if reference.startswith("cmd_aero_") else "displacement"
    ctx = AnalysisContext(
        session=session,
        options=opts,
        car=car,
        model=model,
        t0_s=float(t01[0]),
        n=grid.n,
        fs_hz=fs_hz,
        signals=sig,
        inputs=inputs,
        outputs=outputs,
        reference=reference,
        quantity=quantity,
        derived=derived_signals({r: sig[r] for r in outputs}, geometry),
        notes=notes,
    )
    wheels = [r for r in inputs if r in wheel and spread[r] > 1e-3 * spread[reference]]
    mimo = _mimo(ctx, wheels) if quantity == "displacement" and len(wheels) >= 2 else None
    if mimo is not None:
        return _finish(ctx, _mimo_views(ctx, *mimo))
    frfs = estimate_frf(
        [sig[reference]],
        [ctx.derived[n] for n in ctx.names],
        fs_hz,
        options=fo,
        input_names=[reference],
        output_names=ctx.names,
        input_orders=[0],
        output_orders=ctx.output_orders,
    )
    excited = [r for r in inputs if spread[r] > 1e-3 * spread[reference]]
    weights = input_weights(sig, reference, {r: inputs[r] for r in excited}, fs_hz, options=fo)
    specs = frf_specs(ctx.names, input_quantity=quantity)
    shown = {s.name: shown_frf(frfs, s, reference) for s in specs}
    coh = {s.name: frfs.coherence[frfs.index(s.channel, reference)] for s in specs}
    model_shown = compare.model_frfs(model, frfs.f_hz, specs, weights) if model is not None else {}
    return _finish(ctx, FrfViews(frfs, specs, shown, coh, model_shown, {s.name: weights for s in specs}))


def _frf_summary(
    f_hz: np.ndarray,
    h: np.ndarray,
    h_model: np.ndarray | None,
    coherence: np.ndarray,
    fo: FrfOptions,
    driven: DrivenBand,
    *,
    label: str | None,
    unit: str,
) -> FrfSummary:
    """Peak (trusted lines of the driven band, none without coherent content: rig.analysis.band),
    gap to the model and coherence statistics of one shown FRF over the analysis band."""
    band = (fo.f_min_hz, fo.f_max_hz)
    in_band = (f_hz >= band[0]) & (f_hz <= band[1])
    ok = in_band & (coherence >= fo.coherence_min) & np.isfinite(h)
    in_driven = in_band & driven.mask(f_hz)
    coherent = is_coherent(coherence, in_driven, fo.coherence_min)
    pf, pm = _peak(f_hz, h, ok & in_driven) if coherent else (float("nan"), float("nan"))
    gap = (
        compare.gap_db(f_hz, h, h_model, coherence, band_hz=band, coherence_min=fo.coherence_min)
        if h_model is not None
        else float("nan")
    )
    return FrfSummary(
        label=label,
        unit=unit,
        peak_f_hz=pf,
        peak_magnitude=pm,
        gap_db=gap,
        coherence_mean_in_band=float(np.mean(coherence[in_band])) if in_band.any() else float("nan"),
        lines_trusted=int(ok.sum()),
        lines_driven=int(in_driven.sum()),
        lines_trusted_driven=int((ok & in_driven).sum()),
        coherent=coherent,
    )


def input_weights(
    signals: Mapping[str, np.ndarray | Signal],
    reference: str,
    model_input_of: Mapping[str, str],
    fs_hz: float,
    *,
    options: FrfOptions,
) -> dict[str, np.ndarray]:
    """Single-input weights ``G_rc / G_rr`` (the H1 of each moving input role against ``reference``),
    keyed by model input (``model_input_of``: role -> model input), so the model prediction is
    ``sum_c H_yc w_c`` (rig.analysis.compare); shared with rig.diagnose.measure."""
    roles = list(model_input_of)
    est = estimate_frf(
        [signals[reference]],
        [signals[r] for r in roles],
        fs_hz,
        options=options,
        input_names=[reference],
        output_names=roles,
    )
    return {model_input_of[r]: est.h1[i, 0] for i, r in enumerate(roles)}


def road_inputs(
    signals: Mapping[str, np.ndarray | Signal],
    wheels: Sequence[str],
    fs_hz: float,
    *,
    options: FrfOptions,
) -> tuple[list[str], list[str], float]:
    """The multi-input selection over the moving wheelpan roles ``wheels`` (shared by the session analysis
    and rig.diagnose.measure): ``([], [], low)`` when fewer than two move or every pair is coherent (a
    heave, pitch or roll test: single input); otherwise ``(selected, dependent, low)``, the full set when
    its input matrix is well conditioned over the band of ``options``, else the subset of
    rig.analysis.frf.independent_inputs. ``low``: the lowest pair median ordinary coherence in band
    (NaN for fewer than two wheelpans)."""
    if len(wheels) < 2:
        return [], [], float("nan")
    x = as_channels([signals[r] for r in wheels])
    probe = estimate_mimo_frf(x, x[0], fs_hz, options=options)
    f = probe.frfs.f_hz
    band = (options.f_min_hz, options.f_max_hz)
    coherent, low = inputs_fully_coherent(probe.input_coherence, f, band_hz=band)
    if coherent:
        return [], [], low
    in_band = (f >= band[0]) & (f <= band[1])
    if np.median(probe.condition[in_band]) <= probe.cond_max:
        return list(wheels), [], low
    selected, dependent = independent_inputs(x, list(wheels), fs_hz, options, in_band)
    return selected, dependent, low


def _mimo(
    ctx: AnalysisContext, wheels: list[str]
) -> tuple[FrfSet, MimoSummary, dict[str, dict[str, np.ndarray]]] | None:
    """Multi-input H1 over the moving wheelpans when they are not fully coherent with each other
    (rig.analysis.frf.estimate_mimo_frf), with the equivalent heave/pitch/roll inputs of
    rig.model.frf.input_vectors; None (single-input path) when every pair is coherent.

    Reduced rank: when some wheelpans are (nearly) linear functions of others, e.g. a road whose
    rear axle replays the front one wheelbase / speed later, the full input matrix is singular on
    every line. rig.analysis.frf.independent_inputs then keeps a well-conditioned subset and expresses the
    others through their measured transfer ``T`` from it (``x_dep = T x_sel``); each FRF is then the
    response per unit selected input with the dependent inputs moving as they did, and the model
    overlay is the model driven the same way (``H_model [I; T]``). Also returns, per input or
    combination, the model input weights (``FL`` .. ``RR`` -> ``(freq,)``) that reproduce it."""
    sig, inputs, model, notes = ctx.signals, ctx.inputs, ctx.model, ctx.notes
    fs_hz, fo, band = ctx.fs_hz, ctx.options.frf, ctx.band_hz
    selected, dependent, low = road_inputs(sig, wheels, fs_hz, options=fo)
    if not selected:
        return None
    x = [sig[r] for r in selected]
    transfer: dict[str, np.ndarray] = {}
    dep_info: dict[str, float] = {}
    if dependent:
        dep = estimate_mimo_frf(x, [sig[r] for r in dependent], fs_hz, options=fo)
        in_band = (dep.frfs.f_hz >= band[0]) & (dep.frfs.f_hz <= band[1])
        for i, r in enumerate(dependent):
            transfer[r] = dep.frfs.h1[i, : len(selected)]  # (selected, freq)
            dep_info[r] = float(np.median(dep.multiple_coherence[i, in_band]))
    corners = [inputs[r].lower() for r in selected]
    combos: dict[str, np.ndarray] = {}
    if model is not None:
        named = ["heave", "pitch", "roll"]
        try:
            u0, _ = input_vectors(model, named)
        except RigError as err:
            notes.append(f"equivalent inputs unavailable: {err}")
            u0 = None
        if u0 is not None:
            for j, name in enumerate(named):
                w = {
                    c: u0[model.input_index(f"zr_{c}"), j] for c in CORNERS if f"zr_{c}" in model.input_names
                }
                u = np.array([w.get(c, 0.0) for c in corners])
                # full rank: only combinations of the driven corners; reduced: each new direction
                usable = (
                    _spans_new_direction(u, combos.values())
                    if dependent
                    else all(abs(v) == 0 or c in corners for c, v in w.items())
                )
                if usable:
                    combos[name] = u
    else:
        combos["heave"] = np.ones(len(selected))
    est = estimate_mimo_frf(
        x,
        [ctx.derived[n] for n in ctx.names],
        fs_hz,
        options=fo,
        input_names=selected,
        output_names=ctx.names,
        input_orders=[0] * len(selected),
        output_orders=ctx.output_orders,
        combinations=combos,
    )
    f_hz = est.frfs.f_hz
    ones = np.ones(f_hz.size)

    def weights_of(u: np.ndarray) -> dict[str, Any]:
        w: dict[str, Any] = {inputs[r]: u[k] * ones for k, r in enumerate(selected)}
        for r, t_sel in transfer.items():
            w[inputs[r]] = np.einsum("sf,s->f", t_sel, u)
        return w

    eye = np.eye(len(selected))
    model_weights = {r: weights_of(eye[k]) for k, r in enumerate(selected)}
    for name, u in combos.items():
        model_weights[name] = {name: ones} if not dependent else weights_of(u)
    in_band = (f_hz >= band[0]) & (f_hz <= band[1])
    excluded = int((in_band & ~est.valid).sum())
    cond_band = est.condition[in_band]
    notes.append(
        f"multi-input H1 over {', '.join(selected)}: the wheelpans are not fully coherent (lowest pair "
        f"median ordinary coherence {low:.3f} < {INPUT_COHERENT_MIN} over {band[0]:g}-{band[1]:g} Hz); "
        f"corner FRFs are partial FRFs to their own wheelpan, body FRFs the response to the equivalent "
        f"{'/'.join(combos) or '-'} input, coherence is the multiple coherence"
    )
    if dependent:
        notes.append(
            f"reduced rank: {', '.join(dependent)} follow {', '.join(selected)} (median multiple coherence "
            + ", ".join(f"{r} {c:.3f}" for r, c in dep_info.items())
            + "), e.g. a rear axle replaying the front road; FRFs are per unit "
            f"{'/'.join(selected)} input with the dependent wheelpans moving as measured, and so is the "
            "model overlay"
        )
    if excluded:
        notes.append(
            f"{excluded} of {int(in_band.sum())} band lines excluded: input coherence matrix condition "
            f"number > {est.cond_max:g} (median {float(np.median(cond_band)):.3g} in band): the inputs there "
            "are too nearly dependent to separate (e.g. one road component per line)"
        )
    info = MimoSummary(
        inputs=tuple(selected),
        dependent_inputs=dep_info,
        equivalent_inputs={k: tuple(float(v) for v in u.real) for k, u in combos.items()},
        input_pair_coherence_median_min=low,
        cond_max=est.cond_max,
        lines_in_band=int(in_band.sum()),
        lines_excluded=excluded,
        condition_median_in_band=float(np.median(cond_band)) if cond_band.size else float("nan"),
    )
    return est.frfs, info, model_weights


def _spans_new_direction(u: np.ndarray, others: Any, tol: float = 1e-6) -> bool:
    """True when ``u`` is non-zero and not a multiple of any vector in ``others``."""
    if np.linalg.norm(u) <= tol:
        return False
    for v in others:
        if np.linalg.matrix_rank(np.stack([u, v]), tol=tol * max(np.linalg.norm(u), np.linalg.norm(v))) < 2:
            return False
    return True


Partial = tuple[str, np.ndarray, np.ndarray | None, np.ndarray]
"""A partial FRF of a multi-input estimate: unit, FRF, model overlay (None without a model), coherence."""


@dataclass(frozen=True)
class FrfViews:
    """What the single- and multi-input paths hand to :func:`_finish`: the estimate, the FRFs shown
    (by spec name: FRF, coherence, model overlay, model input weights) and, for a multi-input
    estimate, its summary and the partial FRFs against every wheelpan (name -> input role ->
    :data:`Partial`)."""

    frfs: FrfSet
    specs: list[FrfSpec]
    shown: dict[str, np.ndarray]
    coherence: dict[str, np.ndarray]
    model: dict[str, np.ndarray]
    weights: dict[str, dict[str, np.ndarray]]
    mimo_info: MimoSummary | None = None
    partials: dict[str, dict[str, Partial]] | None = None


def _mimo_views(
    ctx: AnalysisContext,
    frfs: FrfSet,
    mimo_info: MimoSummary,
    model_weights: dict[str, dict[str, np.ndarray]],
) -> FrfViews:
    """Shown FRFs of a multi-input estimate: body FRFs (heave, pitch, roll) against their equivalent
    input (per unit road heave in m, road pitch and roll in rad), corner FRFs against their own
    wheelpan (or, for a dependent wheelpan, the selected one it follows most), every FRF also
    against every selected wheelpan (``partials``: name -> input role -> FRF)."""
    inputs, model = ctx.inputs, ctx.model
    wheels = list(mimo_info.inputs)
    base = frf_specs(ctx.names, input_quantity=ctx.quantity)
    own = {inputs[r]: r for r in wheels}
    follows: dict[str, str] = {}  # dependent corner input -> the selected input it follows most
    for r in mimo_info.dependent_inputs:
        strength = {s: float(np.nanmedian(np.abs(model_weights[s][inputs[r]]))) for s in wheels}
        follows[inputs[r]] = max(strength, key=lambda s: strength[s])
    specs: list[FrfSpec] = []
    shown: dict[str, np.ndarray] = {}
    coh: dict[str, np.ndarray] = {}
    model_shown: dict[str, np.ndarray] = {}
    spec_weights: dict[str, dict[str, np.ndarray]] = {}
    partials: dict[str, dict[str, Partial]] = {}
    for s in base:
        corner = s.name.rsplit("_", 1)[-1]
        if s.name in ("heave", "pitch", "roll"):
            if s.name not in frfs.input_names:
                continue
            unit = "m/m" if s.name == "heave" else "rad/rad"
            spec = replace(s, unit=unit, label=f"{s.name} / equivalent {s.name} input (multi-input H1)")
            src = s.name
        elif corner in CORNERS and compare.CORNER_INPUTS[corner] in own:
            spec = replace(s, label=f"{s.label} (partial, multi-input H1)")
            src = own[compare.CORNER_INPUTS[corner]]
        elif corner in CORNERS and compare.CORNER_INPUTS[corner] in follows:
            src = follows[compare.CORNER_INPUTS[corner]]
            spec = replace(s, label=f"{s.name} / {src} (it follows that input; multi-input H1)")
        else:
            continue
        specs.append(spec)
        shown[spec.name] = shown_frf(frfs, spec, src)
        coh[spec.name] = frfs.coherence[frfs.index(spec.channel, src)]
        spec_weights[spec.name] = model_weights[src]
        if model is not None:
            model_shown.update(compare.model_frfs(model, frfs.f_hz, [spec], model_weights[src]))
        partials[spec.name] = {}
        for r in wheels:
            p_spec = replace(s, label=f"{s.name} / {inputs[r]} (partial)")
            h = shown_frf(frfs, p_spec, r)
            hm = (
                compare.model_frfs(model, frfs.f_hz, [p_spec], model_weights[r]).get(s.name)
                if model is not None
                else None
            )
            partials[spec.name][r] = (p_spec.unit, h, hm, frfs.coherence[frfs.index(s.channel, r)])
    return FrfViews(frfs, specs, shown, coh, model_shown, spec_weights, mimo_info, partials)


def _reference_psd(ctx: AnalysisContext, frfs: FrfSet) -> np.ndarray:
    """PSD of the reference input on the FRF lines: its own auto-spectrum when it is an FRF input,
    else (multi-input estimate on equivalent inputs) the sum over the estimate's inputs."""
    if ctx.reference in frfs.input_names:
        return frfs.g_xx[frfs.input_names.index(ctx.reference)]
    return np.sum(frfs.g_xx, axis=0)


def _finish(ctx: AnalysisContext, views: FrfViews) -> Analysis:
    """Peaks, gaps, modal fits, modal table and summary shared by the single- and multi-input paths."""
    frfs, specs, shown, coh = views.frfs, views.specs, views.shown, views.coherence
    fo = ctx.options.frf
    f_hz = frfs.f_hz
    band = ctx.band_hz
    notes = ctx.notes
    driven = driven_band(
        f_hz,
        _reference_psd(ctx, frfs),
        band,
        plan_yaml=ctx.session.attachments.get(ATTACH_PLAN),
        reference=ctx.reference,
        displacement=ctx.quantity == "displacement",
    )
    frf_summary = {
        s.name: _frf_summary(
            f_hz, shown[s.name], views.model.get(s.name), coh[s.name], fo, driven, label=s.label, unit=s.unit
        )
        for s in specs
    }
    incoherent = [n for n, v in frf_summary.items() if not v.coherent]
    if incoherent:
        notes.append(
            f"no coherent content (coherence >= {fo.coherence_min} on fewer than "
            f"{COHERENT_FRACTION:.0%} of the driven band's lines), no peak reported: {', '.join(incoherent)}"
        )
    partial_summary = {
        name: {
            r: _frf_summary(f_hz, h, hm, c, fo, driven, label=None, unit=unit)
            for r, (unit, h, hm, c) in per_input.items()
        }
        for name, per_input in (views.partials or {}).items()
    }
    circles: dict[str, list[CircleFit]] = {}
    peaks: dict[str, list[PeakPick]] = {}
    fit_frfs: dict[str, tuple[np.ndarray, int, int]] = {}
    for s in specs:
        if s.name not in MODAL_FRFS:
            continue
        h_fit, out_order, in_order = fit_frfs[s.name] = modal_form(
            s, shown[s.name], f_hz, views.weights[s.name], ctx.quantity
        )
        kw = {
            "output_order": out_order,
            "input_order": in_order,
            "band_hz": band,
            "valid": coh[s.name] >= fo.coherence_min,
        }
        circles[s.name] = circle_fit(f_hz, h_fit, damping_form=ctx.options.damping_form, **kw)
        peaks[s.name] = half_power(f_hz, h_fit, **kw)
    decays = {}
    for role in ctx.outputs:
        if role.startswith(("acc_unsprung_", "acc_sprung_")):
            fits = fit_decays(np.asarray(ctx.signals[role]), ctx.fs_hz, t0_s=ctx.t0_s)
            if fits:
                decays[role] = fits
    theory = []
    if ctx.model is not None:
        try:
            theory = modes(ctx.model)
        except RigError as err:
            notes.append(f"model modes unavailable: {err}")
    table = modal_table(
        theory,
        circles,
        decays,
        n_averages=frfs.n_averages,
        f_hz=f_hz,
        coherence=coh,
        coherence_min=fo.coherence_min,
        band_hz=band,
    )
    if frfs.n_averages < MIN_AVERAGES:
        record_s = ctx.n / ctx.fs_hz
        block_s = frfs.nperseg / ctx.fs_hz
        nominal_s = fo.block_length(ctx.fs_hz, 2**62) / ctx.fs_hz
        need_s = nominal_s * (1 + (MIN_AVERAGES - 1) * (1 - fo.overlap))
        notes.append(
            f"n_averages = {frfs.n_averages}: a {record_s:.1f} s record with {fo.block_s:g} s blocks "
            f"(nperseg {frfs.nperseg}, {block_s:.2f} s after clipping to the record) gives "
            f"{frfs.n_averages} Welch average(s); coherence is not meaningful "
            f"({'identically 1' if frfs.n_averages == 1 else f'about 1/{frfs.n_averages} even for noise'}), "
            f"so every circle fit is marked unreliable; a record of >= {need_s:.1f} s gives "
            f"{MIN_AVERAGES} averages at this block length"
        )
    mimo = replace(views.mimo_info, partial_frfs=partial_summary) if views.mimo_info is not None else None
    summary = AnalysisSummary(
        session=ctx.session.summary(),
        car=ctx.car.name if ctx.car else None,
        reference_input=ctx.reference,
        input_quantity=ctx.quantity,
        fs_hz=ctx.fs_hz,
        frf=FrfSettings(
            nperseg=frfs.nperseg,
            n_averages=frfs.n_averages,
            df_hz=float(f_hz[1] - f_hz[0]),
            overlap=fo.overlap,
            window=fo.window,
            band_hz=band,
            coherence_min=fo.coherence_min,
            driven_band_hz=(driven.lo_hz, driven.hi_hz),
            driven_band_source=driven.source,
        ),
        estimator="mimo_h1" if mimo is not None else "h1",
        frfs=frf_summary,
        mimo=mimo,
        modal_table=tuple(table),
        circle_fits={k: tuple(v) for k, v in circles.items()},
        half_power={k: tuple(v) for k, v in peaks.items()},
        decay_fits={k: tuple(v) for k, v in decays.items()},
        theory_modes=tuple(TheoryMode.of(m) for m in theory),
        notes=tuple(notes),
    )
    return Analysis(
        session=ctx.session,
        car=ctx.car,
        model=ctx.model,
        frfs=frfs,
        specs=specs,
        shown=shown,
        coherence=coh,
        model_shown=views.model,
        fit_frfs=fit_frfs,
        summary=summary,
        partials={k: {r: v[1] for r, v in d.items()} for k, d in (views.partials or {}).items()},
    )


def relative_motion_fit(spec: FrfSpec, quantity: str) -> bool:
    """True when :func:`modal_form` fits ``spec`` as relative motion per input acceleration: a heave or
    corner transmissibility (shown m/m) under wheelpan displacement."""
    corner = spec.name.rsplit("_", 1)[-1]
    return (
        quantity == "displacement"
        and spec.shown_output_order == 0
        and spec.shown_input_order == 0
        and (
            spec.name == "heave"
            or (spec.name.startswith(("sprung_", "unsprung_")) and corner in compare.CORNER_INPUTS)
        )
    )


def _per_second(unit: str, k: int) -> str:
    """``unit`` differentiated ``k`` times (integrated for k < 0) in time."""
    if k == 0:
        return unit
    return f"({unit}/s{'' if k == 1 else f'^{k}'})" if k > 0 else f"({unit} s{'' if k == -1 else f'^{-k}'})"


def modal_form_unit(spec: FrfSpec, quantity: str, damping_form: str) -> str:
    """Unit of the FRF a mode of ``spec`` is fitted from (:func:`modal_form`), in mobility (``viscous``)
    or receptance form (rig.analysis.modal_id.to_form), e.g. ``(m/s)/(m/s^2)`` for a heave
    transmissibility fitted as relative motion per input acceleration."""
    out, _, inp = spec.unit.partition("/")
    if relative_motion_fit(spec, quantity):
        out_order, in_order, inp = 0, 0, _per_second(inp, 2)
    else:
        out_order, in_order = spec.shown_output_order, spec.shown_input_order
    target = 1 if damping_form == "viscous" else 0
    return f"{_per_second(out, target - (out_order - in_order))}/{inp}"


def modal_form(
    spec: FrfSpec, h: np.ndarray, f_hz: np.ndarray, weights: dict[str, np.ndarray], quantity: str
) -> tuple[np.ndarray, int, int]:
    """The FRF a mode is identified from, with its (output, input) orders for the circle fit.

    Base excitation: under wheelpan motion ``z_r`` a body or wheel mode is a single-DoF system in the
    motion *relative* to the input, driven by the inertial force ``-m z_r''``:
    ``(z - z_r) / z_r'' = -1 / (wn^2 - w^2 + 2j zeta wn w)`` exactly for one DoF. So a heave or corner
    transmissibility ``T = z / z_r`` (shown m/m) is fitted as ``(T - w_c) / (j w)^2`` with the input
    acceleration treated as the force (orders 0, 0), ``w_c`` the corner's input relative to the
    reference (1 for a heave test; the mean of the four for heave). Other FRFs (pitch and roll per
    input, force inputs) are fitted as shown.
    """
    if not relative_motion_fit(spec, quantity):
        return h, spec.shown_output_order, spec.shown_input_order
    if spec.name == "heave":
        base = np.mean([weights.get(k, 0.0) for k in compare.CORNER_INPUTS.values()], axis=0)
    else:
        base = weights.get(compare.CORNER_INPUTS[spec.name.rsplit("_", 1)[-1]], 0.0)
    jw = 2j * np.pi * np.asarray(f_hz, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(jw == 0, np.nan, (h - base) / np.where(jw == 0, 1.0, jw) ** 2)
    return rel, 0, 0


MIN_ARC_POINTS = 8
MIN_AVERAGES = 4
MAX_RESIDUAL_REL = 0.1


def fit_reliability(
    fit: CircleFit,
    *,
    n_averages: int | None = None,
    f_hz: np.ndarray | None = None,
    coherence: np.ndarray | None = None,
    coherence_min: float = COHERENCE_MIN,
    min_arc_points: int = MIN_ARC_POINTS,
    min_averages: int = MIN_AVERAGES,
    max_residual_rel: float = MAX_RESIDUAL_REL,
) -> list[str]:
    """Reasons a circle fit is not to be trusted (empty: reliable).

    Too few arc points (< ``min_arc_points``: 5 fix the circle and the resonance with nothing left to
    check them); too few Welch averages (< ``min_averages``: with ``n`` averages two unrelated
    signals still show a coherence of about ``1/n``, identically 1 for one average, so the coherence
    gate cannot reject noise); a line on the arc below ``coherence_min``; or arc points scattered
    off the circle (RMS > ``max_residual_rel`` x radius: the data is no single-mode circle).
    """
    reasons = []
    if fit.n_points < min_arc_points:
        reasons.append(f"arc has {fit.n_points} points (< {min_arc_points})")
    if fit.residual_rel > max_residual_rel:
        reasons.append(f"arc points off the circle by {fit.residual_rel:.0%} of its radius RMS")
    if n_averages is not None and n_averages < min_averages:
        reasons.append(f"FRF from {n_averages} average(s) (< {min_averages}): coherence not meaningful")
    if coherence is not None and f_hz is not None:
        on_arc = (f_hz >= fit.f_lo_hz) & (f_hz <= fit.f_hi_hz)
        low = float(np.min(coherence[on_arc])) if on_arc.any() else 1.0
        if low < coherence_min:
            reasons.append(f"coherence on the arc down to {low:.2f} (< {coherence_min})")
    return reasons


def modal_table(
    theory: Sequence[Mode],
    circles: dict[str, list[CircleFit]],
    decays: dict[str, list[DecayFit]],
    *,
    window: tuple[float, float] = (0.6, 1.6),
    n_averages: int | None = None,
    f_hz: np.ndarray | None = None,
    coherence: dict[str, np.ndarray] | None = None,
    coherence_min: float = COHERENCE_MIN,
    band_hz: tuple[float, float] | None = None,
) -> list[ModalRow]:
    """Seed 000's table (rig.analysis.results.ModalRow): mode, theoretical fn, measured fn, damping ratio.

    The theoretical fn is the model pole's natural frequency ``|lambda| / 2 pi`` (what a modal fit
    of a measurement identifies); the undamped ``K phi = w^2 M phi`` frequency and the model's
    damping ratio are listed too (they differ by 20 % for the Champcar's heave mode, zeta 0.38).
    Per theoretical mode, the measurement is the ONE circle fit of its FRF (body modes: the heave,
    pitch, roll FRF; each wheel: its unsprung FRF, against the wheel-hop mode in which that wheel
    carries the most energy) nearest the model's pole among those within ``window`` x the pole's
    fn (``match_band_hz``); the FRF's other fits are listed as ``extra_peaks_hz``, not as the mode's
    measurement. An overdamped model mode (two real poles) has no resonance: no fit is matched to it
    (every fit of its FRF is an extra peak). Without a model pole the fit with the largest circle is
    taken. ``reliable`` is
    False with ``unreliable_reasons`` from :func:`fit_reliability`. Hammer-blow decay fits (seed 000
    Figs 5-6) are repeated measurements of one mode: every blow within the window is listed.
    """
    rows = []
    coh = coherence or {}

    def row(
        mode: str, m: Mode | None, method: str, source: str, fits: list[Any], band: tuple[float, float]
    ) -> ModalRow:
        if m is not None and m.overdamped:
            sel = []  # two real poles: no resonance for a fit to measure
        elif method == "circle fit":
            inside = [x for x in fits if band[0] <= x.fn_hz <= band[1]]
            if m is not None:
                sel = [min(inside, key=lambda x: abs(x.fn_hz - m.wn_hz))] if inside else []
            else:
                sel = [max(fits, key=lambda x: x.radius)] if fits else []
        else:
            sel = [x for x in fits if band[0] <= x.fn_hz <= band[1]]
        reasons = (
            fit_reliability(
                sel[0],
                n_averages=n_averages,
                f_hz=f_hz,
                coherence=coh.get(source.removesuffix(" FRF")),
                coherence_min=coherence_min,
            )
            if method == "circle fit" and sel
            else []
        )
        if m is not None and m.overdamped:
            poles = ", ".join(f"{p.real:.1f}" for p in m.poles)
            reasons.append(f"the model mode is overdamped (real poles {poles} 1/s): no resonance to fit")
        elif m is not None and not sel and band_hz is not None and not band_hz[0] <= m.wn_hz <= band_hz[1]:
            reasons.append(f"model pole {m.wn_hz:.2f} Hz outside the analysis band {list(band_hz)} Hz")
        elif m is not None and not sel and method == "circle fit":
            reasons.append(f"no circle fit within the match band {band[0]:.2f}-{band[1]:.2f} Hz")
        return ModalRow.of(
            mode,
            m,
            sel,
            method=method,
            source=source,
            reasons=reasons,
            match_band_hz=(band[0], band[1]) if m else None,
            extra_peaks_hz=tuple(x.fn_hz for x in fits if x not in sel) if method == "circle fit" else (),
        )

    def band_of(m: Mode | None) -> tuple[float, float]:
        return (window[0] * m.wn_hz, window[1] * m.wn_hz) if m else (0.0, np.inf)

    by_name = {m.name: m for m in theory}
    for body in ("heave", "pitch", "roll"):
        m = by_name.get(body)
        rows.append(row(body, m, "circle fit", f"{body} FRF", circles.get(body, []), band_of(m)))
    hops = [m for m in theory if m.name.startswith("wheel_hop")]
    for c in CORNERS:
        m = max(hops, key=lambda mo: mo.energy.get(f"z_u_{c}", 0.0)) if hops else None
        for method, source, fits in (
            ("circle fit", f"unsprung_{c} FRF", circles.get(f"unsprung_{c}", [])),
            ("decay fit", f"acc_unsprung_{c}", decays.get(f"acc_unsprung_{c}", [])),
        ):
            if fits:
                name = f"wheel_{c}" + (f" ({m.name})" if m else "")
                rows.append(row(name, m, method, source, fits, band_of(m)))
    return rows
