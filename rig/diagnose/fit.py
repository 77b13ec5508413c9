"""The discrepancy loop: localise, hypothesise, fit, rank, add, confirm, repeat (issue 7 workflow a-e,
issue 15).

Statistic: the normalised FRF residual ``r`` of rig.diagnose.measure (log magnitude and phase over the
H1 standard deviation), ``chi2 = sum r^2`` over every usable line of every session, plus the normalised
errors of the mean damper travels; for the true model ``chi2 / N`` is about 1. Each candidate effect is

1. *hypothesised* by a scan of its parameters over its bounds (``GRID`` points for one parameter,
   ``GRID_2D`` per axis for two, geometric where the bounds span a decade; or the effect's own scan
   points): its signature fits the data if some value lowers ``chi2`` by more than its BIC price;
2. *fitted* by ``scipy.optimize.least_squares`` (trust-region, bounded) from the best scan point, in
   parameters normalised to their bounds; the standard deviation comes from the Jacobian at the optimum,
   ``cov = (J^T J)^-1 max(chi2 / (N - k), 1)``;
3. *ranked* by ``delta_BIC = chi2_before - chi2_after - k ln N`` (Schwarz 1978).

The winner (largest ``delta_BIC`` above ``BIC_MIN``) is added and every added effect is re-fitted jointly
on all sessions at once; the loop stops when no candidate passes or after ``max_effects`` (not on chi2 / N
alone: an effect confined to a few FRFs of one session can leave the session's chi2 / N near 1 while its
BIC gain is large). Greedy choices are then revisited (each added effect
swapped for its step's runners-up) and *confirmed* (:func:`confirm`): an effect is named only if dropping
it from the joint re-fit costs more than its BIC price, and if, fitted on alternate 1 Hz bands of the FRFs
(and alternate sessions' mean travels), it improves the bands it was not fitted on.

The model of a session (:func:`session_model`) is the car's linear elements (with its aero ride-height
elements in their linear form at the session's static aero load) plus its non-linear elements, those of
the nominal car and those of the effects alike: a non-linear element on a corner's damper connection
(friction, digressive or bilinear damper, bump stop) enters as one more measured input, its own force law
evaluated on the recorded damper travel and velocity (internal feedback of the outputs, Adams & Allemang
2000, "NIFO"), exact at every frequency and amplitude where a statistical linearisation is not; tyre
lift-off enters by the recorded contact load where the load cell shows the tyre in the air. The mean
forces of those laws jack the car: they enter the mean damper travels (:func:`dc_residual`).

Non-linear and plan-dependent effects are candidates only when the data show their signature
(``Effect.signatures``: amplitude dependence, a jacked ride height, a clipped contact load, static aero
load), and every effect only where it exists in the sessions' model kind (``Effect.applies``); the others
are listed in ``Diagnosis.not_tested`` with the reason. The verdict never contradicts the residuals: when
the named effects leave a significant excess (or sit at a bound of the library, or only explain the data
together), it calls them the best approximation and says where the residual is; when nothing is named but
the residual is above the floor, it says that no effect of the library explains it, and where.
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
from rig.core.corners import CORNERS
from rig.core.results import JsonFields, jsonable
from rig.diagnose.effects import EFFECTS, Effect, ParamSpec
from rig.diagnose.measure import (
    Gap,
    SessionFrfs,
    corner_group,
    gap,
    input_frf,
    log_ratio,
    pooled_gap,
    residual,
    response,
    responses,
    sensor_factors,
)
from rig.model import CarConfig, Model
from rig.model.elements import ELEMENTS, ConnectionElement
from rig.model.library import AeroRideHeight, TyreLiftoff, axle_actuators
from rig.model.modal import modes
from rig.model.model import Assembly

GRID = 7
GRID_2D = 5
"""Scan points per axis of a two-parameter effect, refined by half steps around the best (9 per axis)."""
DC_SIGMAS = 5.0
"""A mean damper travel this many standard errors off static is a jacked ride height."""
N_FIT = 3
"""Only the effects whose scan fits best are fitted in full (the others cannot win)."""
BIC_MIN = 25.0
"""A winner must beat its BIC price by this much: adjacent Hann-windowed lines are correlated, so chi2
differences are inflated about twofold; 25 keeps the null sessions of the tests free of false positives."""
HELDOUT_MIN = 16.0
"""A named effect must lower chi2 on the held-out bands by this much (about four standard deviations of
what fitting one parameter on noise does to the other bands, with the twofold line correlation)."""
FOLD_HZ = 1.0
"""Width of the alternating frequency bands of the held-out check."""
BIN_HZ = 1.0
LOCAL_SIGMAS = 5.0
"""An FRF family's band is unexplained when its chi2 excess is this many standard deviations (the
twofold line correlation included) above the noise floor and ``LOCAL_EXCESS`` above it in size."""
LOCAL_EXCESS = 0.25
TRUSTED_COHERENCE = 0.8
LOCAL_CAP = 3.0
LINE_CORRELATION = 2.0
"""Variance inflation of chi2 sums over adjacent lines (75 %-overlapped Hann blocks)."""
CORRELATED = 0.95
"""Two named effects whose fitted values correlate more than this only approximate the data together."""
CLIPPED_FRACTION = 0.005
"""A contact load piled up at its floor this often (rig.diagnose.measure.load_floor) is clipped."""
UNLOADED_BAND = 0.03
"""Load-cell samples within this fraction of the static load above the record's floor (and the filter's
ringing below it) count as in the air."""
POT_BAND = 1.5
"""The damper pots are low-passed above this multiple of the analysis band's top (:func:`pot_motion`)."""
RESIMULATION_DT_S = 0.0005
"""Physics step of the time-domain check: the 1 ms default of the rig leaves 1.1-1.8 dB for exact friction
(issue 15), 0.5 ms 0.03 dB."""
BANDS_HZ = ((0.5, 4.0), (4.0, 8.0), (8.0, 14.0), (14.0, 20.0), (20.0, 45.0))
SIGNATURE_TEXT = {
    "amplitude": "FRFs that change between sessions at different amplitudes",
    "jacking": "mean damper travels off the model's static ride height",
    "clipping": "a contact load clipped at zero (tyre lift-off)",
    "aero": "a session with static aero load in its plan",
}
FAMILY_LABEL = {
    "heave": "heave",
    "pitch": "pitch",
    "roll": "roll",
    "pitch_rate": "pitch-gyro",
    "roll_rate": "roll-gyro",
    "sprung": "body-acceleration",
    "unsprung": "unsprung-acceleration",
    "cp_load": "contact-load",
    "damper_vel": "damper-velocity",
}
"""How the verdict names an FRF family (its rows' name without corner and input)."""


@dataclass(frozen=True)
class State:
    """The model being corrected: the car, the sensor corrections (role family -> gain, latency), and the
    effects added so far to ``base``."""

    car: CarConfig
    sensors: dict[str, tuple[float, float]] = field(default_factory=dict)
    added: list[tuple[str, list[float]]] = field(default_factory=list)
    base: CarConfig | None = None

    @property
    def key(self) -> str:
        """What the model's own response (sensor corrections aside) depends on: the car."""
        return repr(self.car)


def known_sensors(car: CarConfig) -> dict[str, tuple[float, float]]:
    """The sensor corrections a car file already states (role family -> gain, latency_s): its
    ``truth.sensors``, what the real car's DAQ does besides the rig file's (rig.core.sensors; where a
    diagnosis writes the sensor effects it fitted, so that the corrected car's recordings, and a diagnosis
    against it, have them)."""
    raw = (car.truth or {}).get("sensors") or {}
    return {
        fam: (float(imp.get("gain", 1.0)), float(imp.get("latency_s", 0.0)))
        for fam, imp in raw.items()
        if imp.get("gain", 1.0) != 1.0 or imp.get("latency_s", 0.0)
    }


def sensor_table(sensors: Mapping[str, tuple[float, float]]) -> dict[str, dict[str, float]]:
    """Sensor corrections (role family -> gain, latency_s) as a ``truth.sensors`` mapping."""
    return {fam: {"gain": g, "latency_s": t} for fam, (g, t) in sensors.items()}


def realise(base: CarConfig, added: Sequence[tuple[str, Sequence[float]]]) -> State:
    """The state of ``base`` (with the sensor corrections its file states, :func:`known_sensors`) with
    ``added`` effects (name, values) applied in order."""
    car, sensors = base, known_sensors(base)
    for name, values in added:
        eff = EFFECTS[name]
        if eff.kind == "sensor":
            for fam, (g, tau) in eff.sensor(values).items():
                g0, t0 = sensors.get(fam, (1.0, 0.0))
                sensors[fam] = (g0 * g, t0 + tau)
        else:
            car = eff.apply(car, values)
    return State(car, sensors, [(n, list(v)) for n, v in added], base)


# ---------------------------------------------------------------------------------- the session model


@dataclass(frozen=True)
class SessionModel:
    """The linear model of one session (:func:`session_model`): ``model`` with the feedback inputs
    ``f_feedback_<i>``, the input ``weights`` (the session's plus each feedback force's H1), the mean
    forces ``(generalised direction, E[F])`` of the feedback laws, and the linear model of the static
    ride height (``static``, without the in-air tyres' removal)."""

    model: Model
    weights: dict[str, np.ndarray]
    mean_forces: tuple[tuple[np.ndarray, float], ...] = ()
    static: Model | None = None


def has_nonlinear(car: CarConfig) -> bool:
    """Whether the car's own elements include non-linear ones (their session model needs the records)."""
    return any(not ELEMENTS[s["type"]].linear for s in car.elements)


def pot_motion(
    meas: SessionFrfs, corner: str, correction: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """The damper travel (m about static, compression positive) and velocity (m/s) at ``corner`` as the pot
    saw them, with the fitted pot ``correction`` (gain, latency) undone, ``x(t) = x_rec(t + tau) / gain``,
    and the pot noise above the motion's band taken out; all in one spectral step over the record (even
    extension, so the ends do not ring):

        X(f) = FFT(x_rec) exp(+j 2 pi f tau) W(f) / gain,   V(f) = j 2 pi f X(f),

    ``W`` a raised-cosine low-pass from ``POT_BAND`` x the analysis band's top over a third of that (a
    white pot noise differentiated grows with frequency; near a velocity reversal it decides the sign a
    friction or bilinear law sees, and the left and right corners' independent noise would feign an
    asymmetric force)."""
    key = ("pot", corner, correction)
    if key not in meas.cache:
        gain, tau = correction
        x = np.asarray(meas.signals[f"damper_{corner}"], float)
        n = x.size
        spec = np.fft.rfft(np.concatenate([x, x[::-1]]))
        f = np.fft.rfftfreq(2 * n, 1.0 / meas.fs_hz)
        fc = min(POT_BAND * float(meas.f_hz[-1]), 0.35 * meas.fs_hz)
        ramp = np.clip((f - fc) / (fc / 3), 0.0, 1.0)
        spec = spec * (0.5 + 0.5 * np.cos(np.pi * ramp)) * np.exp(2j * np.pi * f * tau) / gain
        xs = np.fft.irfft(spec, 2 * n)[:n]
        vs = np.fft.irfft(2j * np.pi * f * spec, 2 * n)[:n]
        meas.cache[key] = (xs, vs)
    return meas.cache[key]


def _on_pot(e: Any, model: Model, meas: SessionFrfs) -> bool:
    """A connection element along its corner's damper (its travel is what the pot records)."""
    if (
        not isinstance(e, ConnectionElement)
        or isinstance(e, TyreLiftoff)
        or f"damper_{e.corner}" not in meas.signals
    ):
        return False
    key = ("on_pot", model.kind, type(e).__name__, e.corner)
    if key not in meas.cache:  # the connection is geometry: the same for every car of the fit
        d, ez, _ = e.connection
        i = model.output_index(f"damper_x_{e.corner}")
        meas.cache[key] = bool(np.allclose(d, model.Oq[i]) and np.allclose(-ez, model.Ou[i]))
    return meas.cache[key]


def law_input(
    e: ConnectionElement, meas: SessionFrfs, correction: tuple[float, float]
) -> tuple[np.ndarray, float, tuple[float, float]]:
    """The H1 (rig.diagnose.measure.input_frf), the mean and the linear part of a pot-fed element's force
    ``F = law(x, v)`` on the session's corrected pot record (:func:`pot_motion`), cached per element law
    parameters: a scan of other effects reuses it. The linear part ``(k, c)`` is the least-squares fit
    ``F ~ k (x - E[x]) + c v`` over the record (the statistical linearisation of the law on this motion,
    Roberts & Spanos, "Random vibration and statistical linearization", ch. 5)."""
    params = tuple(
        (k, v) for k, v in vars(e).items() if isinstance(v, int | float) and not isinstance(v, bool)
    )
    key = ("law", type(e).__name__, e.corner, params, correction)
    if key not in meas.cache:
        x, v = pot_motion(meas, e.corner, correction)
        f = np.frompyfunc(e.law, 3, 1)(x, v, 0.0).astype(float)
        basis = np.column_stack([x - np.mean(x), v])
        k, c = np.linalg.lstsq(basis, f - np.mean(f), rcond=None)[0]
        meas.cache[key] = (input_frf(meas, f), float(np.mean(f)), (float(k), float(c)))
    return meas.cache[key]


def pot_frfs(
    meas: SessionFrfs, corner: str, correction: tuple[float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """The H1 of the corrected pot's travel and velocity (:func:`pot_motion`) at ``corner``, cached."""
    key = ("pot_frfs", corner, correction)
    if key not in meas.cache:
        meas.cache[key] = tuple(input_frf(meas, s) for s in pot_motion(meas, corner, correction))
    return meas.cache[key]


SYMMETRIC_INPUT = 0.02
"""An axle's two wheelpans move alike when their input weights agree within this (median relative)."""


def _mirror(a: ConnectionElement, b: ConnectionElement, meas: SessionFrfs) -> bool:
    """``a`` is ``b``'s twin on the other side of its axle, with the same law, in a session whose input
    moves that axle's two wheelpans alike: the model (left-right symmetric) then moves both corners alike,
    so both laws see one motion and their force is one, the mean of the two pots' laws (the pots'
    independent noise would otherwise feign an asymmetric force, a roll input that a heave test lacks)."""
    if type(a) is not type(b) or a.corner[0] != b.corner[0] or a.corner == b.corner:
        return False
    return _law_params(a) == _law_params(b) and a.corner[0] in _symmetric_axles(meas)


def _law_params(e: ConnectionElement) -> tuple[tuple[str, float], ...]:
    """The numbers an element's law depends on (its parameters and what it bound)."""
    return tuple((k, v) for k, v in vars(e).items() if isinstance(v, int | float) and not isinstance(v, bool))


def _symmetric_axles(meas: SessionFrfs) -> set[str]:
    """The axles (``f``, ``r``) whose two wheelpans the session moves alike (input weights within
    ``SYMMETRIC_INPUT``, median relative)."""
    if "symmetric_axles" not in meas.cache:
        out = set()
        for left, right in (("FL", "FR"), ("RL", "RR")):
            wa, wb = meas.weights.get(left), meas.weights.get(right)
            if wa is not None and wb is not None:
                with np.errstate(divide="ignore", invalid="ignore"):
                    rel = np.abs(np.asarray(wa) - np.asarray(wb)) / np.abs(np.asarray(wa))
                if np.nanmedian(rel) <= SYMMETRIC_INPUT:
                    out.add(left[0].lower())
        meas.cache["symmetric_axles"] = out
    return meas.cache["symmetric_axles"]


def _in_air(e: TyreLiftoff, meas: SessionFrfs, static_n: float) -> np.ndarray | None:
    """Samples of a clipped contact load (the tyre in the air) at the element's corner, None when the
    session's load there is not clipped."""
    c = e.corner
    if meas.unloaded.get(c, 0.0) <= CLIPPED_FRACTION or f"load_{c}" not in meas.signals:
        return None
    load = np.asarray(meas.signals[f"load_{c}"], float)
    return load <= meas.load_floor_n.get(c, float(np.min(load))) + UNLOADED_BAND * static_n


def session_model(
    car: CarConfig,
    meas: SessionFrfs,
    sensors: Mapping[str, tuple[float, float]],
    *,
    full: Model | None = None,
) -> SessionModel:
    """The linear model of ``car`` for one session (module docstring): the session's kind, its aero
    ride-height elements at the session's static downforce on their axle (their exact linear form under a
    static load, rig.model.library.AeroRideHeight), each non-linear element on a corner with a damper pot
    as its linear part on the session's motion in the model and the rest as a feedback input (its law on
    the recorded travel and velocity, the pot's fitted corrections in ``sensors`` undone, less the linear
    part: :func:`law_input`; the model carries the linear part at every frequency, where the pot's
    low-passed velocity would not), a lifted-off tyre replaced by the recorded contact load; any other
    non-linear element in its linearisation. ``full``: ``car``'s model of the session's kind, when already
    built."""
    full = full or meas.model(car)
    if full.is_linear:
        return SessionModel(full, meas.weights, (), full)
    correction = sensors.get("damper", (1.0, 0.0))
    for e in full.nonlinear:
        if isinstance(e, AeroRideHeight):
            e.f_lin = sum(float(meas.aero_n.get(a, 0.0)) for a in axle_actuators(car, e.axle))
    fed = [e for e in full.nonlinear if _on_pot(e, full, meas)]
    lifts = [e for e in full.nonlinear if isinstance(e, TyreLiftoff)]
    static = full.static_corner_loads_n() if lifts else {}
    air = {e.corner: (e, a) for e in lifts if (a := _in_air(e, meas, static[e.corner])) is not None}
    others = [e for e in full.nonlinear if e not in fed and e not in lifts]
    lin_static = _linear_part(full, others, ())
    cols, outs, weights, mean_forces, slopes = [], [], [], [], []
    laws = {id(e): (*law_input(e, meas, correction), *pot_frfs(meas, e.corner, correction)) for e in fed}
    for e in fed:
        twin = next((o for o in fed if o is not e and _mirror(o, e, meas)), None)
        w, mean, (k, c), hx, hv = laws[id(e)]
        if twin is not None:
            tw, tmean, (tk, tc), thx, thv = laws[id(twin)]
            w, mean, k, c = 0.5 * (w + tw), 0.5 * (mean + tmean), 0.5 * (k + tk), 0.5 * (c + tc)
            hx, hv = 0.5 * (hx + thx), 0.5 * (hv + thv)
        slopes.append((e, k, c))
        w = w - k * hx - c * hv  # the law less its linear part, which the model holds exactly
        cols.append(-e.connection[0])
        outs.append(np.zeros(full.Ou.shape[0]))
        weights.append(w)
        mean_forces.append((-e.connection[0], float(mean)))
    lin = _linear_part(full, others, [e for e, _ in air.values()], slopes) if air or slopes else lin_static
    for c, (e, a) in air.items():
        load = np.asarray(meas.signals[f"load_{c}"], float)
        col = np.zeros(lin.n_dof)
        col[lin.dof_names.index(f"z_u_{corner_group(lin, c)}")] = 1.0
        out = np.zeros(lin.Ou.shape[0])
        out[lin.output_index(f"f_cp_{c}")] = 1.0
        cols.append(col)
        outs.append(out)
        weights.append(input_frf(meas, np.where(a, -e.preload, load - static[c])))
    names = tuple(f"f_feedback_{i}" for i in range(len(weights)))
    ext = dataclasses.replace(
        lin,
        input_names=(*lin.input_names, *names),
        B=np.hstack([lin.B, np.array(cols).T]) if cols else lin.B,
        Ou=np.hstack([lin.Ou, np.array(outs).T]) if outs else lin.Ou,
    )
    return SessionModel(
        ext, {**meas.weights, **dict(zip(names, weights, strict=True))}, tuple(mean_forces), lin_static
    )


def _linear_part(
    model: Model,
    linearised: Sequence[Any],
    in_air: Sequence[TyreLiftoff],
    slopes: Sequence[tuple[ConnectionElement, float, float]] = (),
) -> Model:
    """``model``'s linear elements, plus the linearisation of the non-linear elements ``linearised`` and
    the spring ``k`` and damper ``c`` of each ``slopes`` element along its connection (a pot-fed law's
    linear part, :func:`law_input`), less the linear tyre (rate and damping, and its share of ``f_cp``) of
    the corners ``in_air``: a linear model (the elements stamp into an :class:`rig.model.model.Assembly`
    holding ``model``'s matrices)."""
    asm = Assembly(model.car, model.kind, model.corners[0], model.dof_names[len(_base_dofs(model)) :])
    asm.K, asm.C, asm.B = model.K.copy(), model.C.copy(), model.B.copy()
    for e in linearised:
        e.linearise(asm)
    for e, k, c in slopes:
        d, ez, ev = e.connection
        asm.add_stiffness(d, ez, k)
        asm.add_damping(d, ev, c)
    for e in in_air:
        d, ez, ev = e.connection
        asm.add_stiffness(d, ez, -e.k)
        asm.add_damping(d, ev, -e.c)
        asm.add_output(f"f_cp_{e.corner}", oq=-e.k * d, ov=-e.c * d, ou=e.k * ez + e.c * ev)
    rows = [model.Oq.copy(), model.Ov.copy(), model.Oa.copy(), model.Ou.copy()]
    for name, parts in asm.outputs.items():
        i = model.output_index(name)
        for r, p in zip(rows, parts, strict=True):
            r[i] += p
    oq, ov, oa, ou = rows
    return dataclasses.replace(
        model,
        K=asm.K,
        C=asm.C,
        B=asm.B,
        Oq=oq,
        Ov=ov,
        Oa=oa,
        Ou=ou,
        nonlinear=(),
        _linearised=None,
        elements=tuple(e for e in model.elements if e.linear),
    )


def _base_dofs(model: Model) -> tuple[str, ...]:
    """The model's DoFs before those its elements add (body and wheels)."""
    extra = {d for e in model.elements for d in e.extra_dofs}
    return tuple(d for d in model.dof_names if d not in extra)


def dc_prediction(sm: SessionModel, meas: SessionFrfs) -> dict[str, float]:
    """Predicted mean damper travel per corner with a pot: the session's static aero load and the mean
    forces of the feedback laws applied quasi-statically to the linear model,
    ``K q = B u_aero - sum E[F] d`` (``d`` the law's connection), ``damper_x = Oq q``."""
    model = sm.static or sm.model
    corners = [c for c in meas.dc if f"damper_x_{c}" in model.output_names]
    aero = {a: f for a, f in meas.aero_n.items() if f"f_{a}" in model.input_names and f}
    if not sm.mean_forces and not aero:
        return dict.fromkeys(corners, 0.0)
    gen = model.B @ model.static_inputs(aero) + sum(
        (f * col for col, f in sm.mean_forces), np.zeros(model.n_dof)
    )
    q = np.linalg.solve(model.K, gen)
    return {c: float(model.Oq[model.output_index(f"damper_x_{c}")] @ q) for c in corners}


_CACHE_SIZE = 256


def _cached(meas: SessionFrfs, key: tuple, make: Callable[[], Any]) -> Any:
    if key not in meas.cache:
        if sum(1 for k in meas.cache if k[0] == "state") >= _CACHE_SIZE:
            del meas.cache[next(k for k in meas.cache if k[0] == "state")]
        meas.cache[key] = make()
    return meas.cache[key]


def _responses(state: State, meas: Sequence[SessionFrfs]) -> list[tuple[np.ndarray, dict[str, float]]]:
    """Per session: the model's own FRFs (:func:`rig.diagnose.measure.response`, no sensor corrections)
    and the predicted mean damper travels, cached per session and state."""
    car = state.car
    nonlinear = has_nonlinear(car)
    key = ("state", state.key, state.sensors.get("damper", (1.0, 0.0)) if nonlinear else None)
    groups: dict[tuple, list[SessionFrfs]] = {}
    for m in meas:
        if key not in m.cache:
            groups.setdefault((m.kind, m.corner), []).append(m)
    for group in groups.values():
        full = group[0].model(car)
        sms = [session_model(car, m, state.sensors, full=full) for m in group]
        first = sms[0].model
        shared = all(
            sm.model.B.shape == first.B.shape
            and np.array_equal(sm.model.K, first.K)
            and np.array_equal(sm.model.B, first.B)
            and np.array_equal(sm.model.Ou, first.Ou)
            for sm in sms
        )
        if shared:
            rs = responses(sms[0].model, group, [sm.weights for sm in sms])
        else:
            rs = [response(sm.model, m, weights=sm.weights) for sm, m in zip(sms, group, strict=True)]
        for m, r, sm in zip(group, rs, sms, strict=True):
            _cached(m, key, lambda r=r, m=m, sm=sm: (r, dc_prediction(sm, m)))
    return [m.cache[key] for m in meas]


def predictions(state: State, meas: Sequence[SessionFrfs]) -> list[np.ndarray]:
    """Model FRFs of every session as recorded (the sensor corrections applied)."""
    return [
        r * sensor_factors(m, state.sensors) for (r, _), m in zip(_responses(state, meas), meas, strict=True)
    ]


def dc_residual(state: State, meas: SessionFrfs) -> np.ndarray:
    """Normalised errors of the mean damper travels of one session (:func:`dc_prediction`, the pots'
    fitted gain applied) against the measured means (pots zeroed on the static car)."""
    ((_, pred),) = _responses(state, [meas])
    gain = state.sensors.get("damper", (1.0, 0.0))[0]
    return np.array([(gain * pred[c] - meas.dc[c][0]) / meas.dc[c][1] for c in pred])


def residuals(
    state: State,
    meas: Sequence[SessionFrfs],
    *,
    masks: Sequence[np.ndarray | None] | None = None,
    dc: Sequence[bool] | None = None,
) -> np.ndarray:
    """FRF residuals of every session (rig.diagnose.measure.residual, on the lines of ``masks`` when
    given) and the mean-damper-travel residuals (of the sessions flagged in ``dc``, default all)."""
    parts = []
    for i, ((r, _), m) in enumerate(zip(_responses(state, meas), meas, strict=True)):
        parts.append(residual(r * sensor_factors(m, state.sensors), m, None if masks is None else masks[i]))
        if dc is None or dc[i]:
            parts.append(dc_residual(state, m))
    return np.concatenate(parts)


# ----------------------------------------------------------------------------------------- the fits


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
    ``max(chi2 / (N - k), 1)`` (NaN for a parameter the residuals do not depend on). Shared by the FRF fit
    and the modal-only fit."""
    return _bounded_fit(base, free, fun, **least_squares)[:4]


def _bounded_fit(
    base: CarConfig,
    free: Sequence[tuple[str, Sequence[float]]],
    fun: Callable[[list[tuple[str, list[float]]]], np.ndarray],
    **least_squares: Any,
) -> tuple[list[list[float]], list[list[float]], float, int, np.ndarray]:
    """:func:`bounded_fit` and the correlation matrix of all fitted parameters."""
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
    seen = np.linalg.norm(res.jac, axis=0) > 0
    cov = np.full((k, k), np.nan)
    if seen.any():
        j = res.jac[:, seen]
        try:
            cov[np.ix_(seen, seen)] = np.linalg.inv(j.T @ j) * max(chi2 / max(n - k, 1), 1.0)
        except np.linalg.LinAlgError:
            cov[np.ix_(seen, seen)] = np.inf
    var = np.diag(cov)
    std_x = np.sqrt(np.where(np.isfinite(var), np.clip(var, 0.0, None), var))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.sqrt(np.outer(var, var))
    values = unpack(res.x)
    std, i = [], 0
    for s in specs:
        std.append([float(a) for a in (std_x[i : i + len(s)] * span[i : i + len(s)])])
        i += len(s)
    return [v for _, v in values], std, chi2, n, corr


def _axis(p: ParamSpec, n: int) -> np.ndarray:
    """Scan points of one parameter: ``n`` over its bounds (geometric when they span a decade above zero)
    and its start."""
    pts = np.geomspace(p.lo, p.hi, n) if p.lo > 0 and p.hi / p.lo >= 10 else np.linspace(p.lo, p.hi, n)
    return np.unique(np.append(pts, p.start))


def grid_scan(
    specs: Sequence[ParamSpec], chi2: Callable[[list[float]], float], *, n_single: int, n_multi: int
) -> tuple[list[float], float]:
    """Best point of a grid over the parameters' bounds (``n_single`` points for one parameter,
    ``n_multi`` per parameter for more, each axis plus its start) by ``chi2(point)``; shared by both
    fits."""
    axes = [_axis(p, n_single if len(specs) == 1 else n_multi) for p in specs]
    return best_point(([float(g) for g in point] for point in itertools.product(*axes)), chi2, specs)


def best_point(
    points: Any, chi2: Callable[[list[float]], float], specs: Sequence[ParamSpec]
) -> tuple[list[float], float]:
    """The point of ``points`` with the lowest ``chi2`` (the start values when none is finite)."""
    best: tuple[list[float], float] = ([p.start for p in specs], math.inf)
    for values in points:
        c = chi2(values)
        if c < best[1]:
            best = (values, c)
    return best


@dataclass(frozen=True)
class Fold:
    """Which data a fit uses: per session the FRF lines (``masks``, None: all) and whether its mean
    damper travels take part (``dc``)."""

    masks: tuple[np.ndarray | None, ...] | None = None
    dc: tuple[bool, ...] | None = None

    def residuals(self, state: State, meas: Sequence[SessionFrfs]) -> np.ndarray:
        return residuals(state, meas, masks=self.masks, dc=self.dc)


ALL = Fold()


def fit_effects(
    base: CarConfig,
    fixed: Sequence[tuple[str, Sequence[float]]],
    free: Sequence[tuple[str, Sequence[float]]],
    meas: Sequence[SessionFrfs],
    *,
    fold: Fold = ALL,
) -> tuple[list[list[float]], list[list[float]], float, int]:
    """Least-squares fit of the ``free`` effects' values (from their given starts) on top of ``base`` +
    ``fixed`` on the data of ``fold``; returns (values, std per effect, chi2, N)."""
    return _fit(base, fixed, free, meas, fold=fold)[:4]


def _fit(
    base: CarConfig,
    fixed: Sequence[tuple[str, Sequence[float]]],
    free: Sequence[tuple[str, Sequence[float]]],
    meas: Sequence[SessionFrfs],
    *,
    fold: Fold = ALL,
) -> tuple[list[list[float]], list[list[float]], float, int, np.ndarray]:
    return _bounded_fit(
        base,
        free,
        lambda added: fold.residuals(realise(base, [*fixed, *added]), meas),
        diff_step=1e-4,
        x_scale=0.1,
        max_nfev=40,
    )


def scan(state: State, base: CarConfig, name: str, meas: Sequence[SessionFrfs]) -> tuple[list[float], float]:
    """Hypothesis test by a scan over the bounds (the effect's own points, or :func:`grid_scan`)."""

    def chi2(values: list[float]) -> float:
        r = residuals(realise(base, [*state.added, (name, values)]), meas)
        return float(r @ r)

    eff = EFFECTS[name]
    specs = eff.params(base)
    if eff.scan is not None:
        return best_point(eff.scan(base), chi2, specs)
    best = grid_scan(specs, chi2, n_single=GRID, n_multi=GRID_2D)
    if len(specs) == 1:
        return best
    # refine around the coarse optimum: half the coarse spacing either side on every axis
    near = [_near(p, v, GRID_2D) for p, v in zip(specs, best[0], strict=True)]
    return min(
        best,
        best_point(([float(x) for x in pt] for pt in itertools.product(*near)), chi2, specs),
        key=lambda b: b[1],
    )


def _near(p: ParamSpec, v: float, n: int) -> list[float]:
    """``v`` and its neighbours half a step of :func:`_axis` (``n`` points) away, within the bounds."""
    if p.lo > 0 and p.hi / p.lo >= 10:
        r = (p.hi / p.lo) ** (0.5 / (n - 1))
        return [x for x in (v / r, v, v * r) if p.lo <= x <= p.hi]
    h = 0.5 * (p.hi - p.lo) / (n - 1)
    return [x for x in (v - h, v, v + h) if p.lo <= x <= p.hi]


@dataclass(frozen=True)
class StepResult:
    """One pass of the loop: candidates ranked, the winner, and the state after adding it."""

    candidates: tuple[Candidate, ...]
    winner: Candidate | None
    state: State
    gap_before: Gap
    gap_after: Gap
    evidence: tuple[str, ...] = ()
    """The effects whose scan beat their BIC price in this step (the next step scans the non-linear ones
    only if they are here)."""
    alternatives: tuple[str, ...] = ()
    """Candidates whose delta BIC is within ``TIE_BIC`` of the winner's: the sessions cannot tell them apart
    (e.g. a wheel rate is a heave spring plus a roll stiffness on the same axle, for every input)."""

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


TIE_BIC = 5.0
TIE_FRACTION = 1e-3
"""Two candidates of a step tie (the data cannot tell them apart) within ``max(TIE_BIC, TIE_FRACTION x the
winner's delta BIC)``: exact equivalences fit to the optimiser's tolerance, not exactly."""
JACOBIAN_STEP = 1e-3
"""Forward-difference step of the score test, in parameters normalised to their bounds."""


def jacobian(
    base: CarConfig,
    added: Sequence[tuple[str, Sequence[float]]],
    meas: Sequence[SessionFrfs],
    r0: np.ndarray,
    *,
    first: int = 0,
) -> np.ndarray:
    """``d r / d x`` (residuals x parameters) of the parameters of the ``added`` effects from index
    ``first`` on, each normalised to its bounds (``x = (v - lo) / (hi - lo)``), by forward differences of
    ``JACOBIAN_STEP`` (backward at the upper bound) from the residuals ``r0`` at ``added``."""
    cols = []
    for i, (name, values) in list(enumerate(added))[first:]:
        for j, p in enumerate(EFFECTS[name].params(base)):
            h = JACOBIAN_STEP if values[j] + JACOBIAN_STEP * (p.hi - p.lo) <= p.hi else -JACOBIAN_STEP
            v = list(values)
            v[j] += h * (p.hi - p.lo)
            trial = [*added[:i], (name, v), *added[i + 1 :]]
            cols.append((residuals(realise(base, trial), meas) - r0) / h)
    return np.array(cols).T.reshape(r0.size, len(cols))


def score_test(r0: np.ndarray, j_added: np.ndarray, j_new: np.ndarray) -> tuple[float, np.ndarray]:
    """The chi2 a new effect removes when the added effects re-fit with it, linearised (the score test of
    stepwise regression, Rao 1948): ``|P_[J_A J_c] r|^2 - |P_J_A r|^2`` (``P``: projection on the columns),
    and the new effect's normalised step. Where the added effects were fitted, ``P_J_A r`` is about 0: the
    gain is what the new effect's signature, with the others free to move, explains (a heave spring that
    took a wheel rate's heave share gives some back when the wheel rate's roll share is seen)."""

    def gain(x: np.ndarray) -> tuple[float, np.ndarray]:
        coef = np.linalg.lstsq(x, -r0, rcond=None)[0]
        fit = r0 + x @ coef
        return float(r0 @ r0 - fit @ fit), coef

    joint, coef = gain(np.hstack([j_added, j_new]))
    alone = gain(j_added)[0] if j_added.size else 0.0
    return joint - alone, coef[j_added.shape[1] :]


def step(
    base: CarConfig, state: State, meas: Sequence[SessionFrfs], *, effects: Sequence[str] | None = None
) -> StepResult:
    """Hypothesise, fit and rank every effect not yet added; add the winner and re-fit all added jointly.

    Hypothesis test of each candidate: the better of its scan with the added effects held
    (:func:`scan`) and the score test from its start (:func:`score_test`): with effects already added, they
    are free in it, so a second effect whose signature the first absorbed in part is seen; without, its
    Gauss-Newton step is evaluated, so a chi2 valley narrower than the scan's spacing (a sensor gain) is
    found. The best ``N_FIT`` are fitted
    jointly with the added effects (all free) and ranked by delta BIC."""
    r0 = residuals(state, meas)
    chi0, n = float(r0 @ r0), r0.size
    g0 = pooled_gap(predictions(state, meas), meas)
    done = {a for a, _ in state.added}
    j_added = jacobian(base, state.added, meas, r0) if state.added else np.zeros((n, 0))
    scans = {}
    for name in effects if effects is not None else list(EFFECTS):
        if name in done:
            continue
        specs = EFFECTS[name].params(base)
        start, c_scan = scan(state, base, name, meas)
        at = [p.start for p in specs]
        r_at = residuals(realise(base, [*state.added, (name, at)]), meas)
        trial = [*state.added, (name, at)]
        gain, step_x = score_test(r_at, j_added, jacobian(base, trial, meas, r_at, first=len(state.added)))
        moved = [
            float(np.clip(v + x * (p.hi - p.lo), p.lo, p.hi))
            for v, x, p in zip(at, step_x, specs, strict=True)
        ]
        if state.added:
            gain += chi0 - float(r_at @ r_at)
            if chi0 - gain < c_scan:
                start, c_scan = moved, chi0 - gain
        else:  # the Gauss-Newton step from the start: a valley narrower than the scan's spacing
            r = residuals(realise(base, [(name, moved)]), meas)
            if float(r @ r) < c_scan:
                start, c_scan = moved, float(r @ r)
        if chi0 - c_scan - len(specs) * math.log(n) > 0:
            scans[name] = (start, c_scan)
    cands = []
    for name in sorted(scans, key=lambda nm: scans[nm][1])[:N_FIT]:
        eff: Effect = EFFECTS[name]
        k = len(eff.params(base))
        start, c_scan = scans[name]
        free = [*state.added, (name, start)]
        values, std, chi2, _ = fit_effects(base, [], free, meas)
        trial = realise(base, [(nm, v) for (nm, _), v in zip(free, values, strict=True)])
        cands.append(
            Candidate(
                effect=name,
                title=eff.title,
                params=tuple(p.name for p in eff.params(base)),
                units=tuple(p.unit for p in eff.params(base)),
                values=tuple(values[-1]),
                std=tuple(std[-1]),
                chi2=chi2,
                delta_bic=chi0 - chi2 - k * math.log(n),
                signature_fit=(chi0 - c_scan) / max(chi0 - n, chi0 - c_scan, 1e-12),
                gap=pooled_gap(predictions(trial, meas), meas),
                signature=eff.signature,
            )
        )
        scans[name] = (start, c_scan, trial)
    cands.sort(key=lambda c: -c.delta_bic)
    winner = cands[0] if cands and cands[0].delta_bic > BIC_MIN else None
    if winner is None:
        return StepResult(tuple(cands), None, state, g0, g0, tuple(scans))
    new = scans[winner.effect][2]
    tie = max(TIE_BIC, TIE_FRACTION * winner.delta_bic)
    ties = tuple(c.effect for c in cands[1:] if winner.delta_bic - c.delta_bic <= tie)
    gap_after = pooled_gap(predictions(new, meas), meas)
    return StepResult(tuple(cands), winner, new, g0, gap_after, tuple(scans), ties)


def _chi2(state: State, meas: Sequence[SessionFrfs], fold: Fold = ALL) -> float:
    r = fold.residuals(state, meas)
    return float(r @ r)


def _k(base: CarConfig, added: Sequence[tuple[str, Sequence[float]]]) -> int:
    return sum(len(EFFECTS[n].params(base)) for n, _ in added)


def _bic(state: State, meas: Sequence[SessionFrfs]) -> float:
    r = residuals(state, meas)
    return float(r @ r) + _k(state.base or state.car, state.added) * math.log(r.size)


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


# ------------------------------------------------------------------------------- confirm and explain


@dataclass(frozen=True)
class Check(JsonFields):
    """How an added effect fared in :func:`confirm`: ``delta_bic`` of keeping it in the joint re-fit (chi2
    without it, the others re-fitted, minus chi2 with it, minus its BIC price), ``heldout_gain`` (chi2 it
    removes on the held-out bands, summed over both folds; None when the joint re-fit dropped it first)
    and whether it is ``named``."""

    effect: str
    delta_bic: float
    heldout_gain: float | None
    named: bool


def folds(meas: Sequence[SessionFrfs]) -> tuple[Fold, Fold]:
    """The two halves of the data for the held-out check: alternate ``FOLD_HZ`` bands of every FRF, and
    the mean damper travels of alternate sessions (of every session when only one has pots)."""
    masks = [[], []]
    for m in meas:
        odd = (np.floor((m.f_hz - m.f_hz[0]) / FOLD_HZ).astype(int) % 2).astype(bool)
        masks[0].append(m.mask & ~odd[None])
        masks[1].append(m.mask & odd[None])
    with_dc = [i for i, m in enumerate(meas) if m.dc]
    dc = [[True] * len(meas), [True] * len(meas)]
    if len(with_dc) > 1:
        for j, i in enumerate(with_dc):
            dc[j % 2][i] = False
    return Fold(tuple(masks[0]), tuple(dc[0])), Fold(tuple(masks[1]), tuple(dc[1]))


def _refit(
    base: CarConfig,
    added: Sequence[tuple[str, Sequence[float]]],
    meas: Sequence[SessionFrfs],
    fold: Fold = ALL,
) -> State:
    if not added:
        return realise(base, [])
    values, _, _, _ = fit_effects(base, [], added, meas, fold=fold)
    return realise(base, [(n, v) for (n, _), v in zip(added, values, strict=True)])


def confirm(base: CarConfig, state: State, meas: Sequence[SessionFrfs]) -> tuple[State, tuple[Check, ...]]:
    """Keep only the effects that survive the joint re-fit and the held-out check (module docstring):
    repeatedly drop the effect whose removal (the others re-fitted on all data) costs least, while that
    cost is below its BIC price plus ``BIC_MIN``; then, for each fold, fit the set and the set without each
    effect on one half and compare on the other, dropping the effect with the smallest held-out gain while
    it is below ``HELDOUT_MIN``; last, drop the effects the rig cannot see (:func:`visible`) at their
    jointly re-fitted values, the values the final fit reports."""
    added = list(state.added)
    n = residuals(realise(base, []), meas).size
    checks: dict[str, Check] = {}
    while added:
        chi_all = _chi2(realise(base, added), meas)
        costs = {}
        for i, (name, _) in enumerate(added):
            rest = [*added[:i], *added[i + 1 :]]
            costs[name] = _chi2(_refit(base, rest, meas), meas) - chi_all - _k(base, [added[i]]) * math.log(n)
        worst = min(costs, key=lambda nm: costs[nm])
        checks.update({nm: Check(nm, c, None, True) for nm, c in costs.items()})
        if costs[worst] >= BIC_MIN:
            break
        checks[worst] = Check(worst, costs[worst], None, False)
        added = [a for a in added if a[0] != worst]
        added = _refit(base, added, meas).added
    while added:
        gains = dict.fromkeys((nm for nm, _ in added), 0.0)
        for train, test in (folds(meas), folds(meas)[::-1]):
            full = _chi2(_refit(base, added, meas, train), meas, test)
            for i, (name, _) in enumerate(added):
                rest = [*added[:i], *added[i + 1 :]]
                gains[name] += _chi2(_refit(base, rest, meas, train), meas, test) - full
        for nm, g in gains.items():
            checks[nm] = dataclasses.replace(checks[nm], heldout_gain=g, named=g >= HELDOUT_MIN)
        worst = min(gains, key=lambda nm: gains[nm])
        if gains[worst] >= HELDOUT_MIN:
            break
        added = _refit(base, [a for a in added if a[0] != worst], meas).added
    added = _refit(base, added, meas).added  # visibility at the values the final joint re-fit reports
    while added:
        hidden = [nm for nm, _ in added if not visible(base, added, nm, meas)]
        if not hidden:
            break
        for nm in hidden:
            checks[nm] = dataclasses.replace(checks[nm], named=False)
        added = _refit(base, [a for a in added if a[0] not in hidden], meas).added
    return _refit(base, added, meas), tuple(checks.values())


def visible(
    base: CarConfig, added: Sequence[tuple[str, Sequence[float]]], name: str, meas: Sequence[SessionFrfs]
) -> bool:
    """Whether the added effect ``name`` (at its fitted values) changes what the rig measures by more than
    the measurement resolves somewhere: in some session, FRF and band (``BANDS_HZ``, or all its lines) the
    RMS change of the prediction when it is taken out (the others held) exceeds that band's noise floor
    (:class:`rig.diagnose.measure.Gap`: ``gap_db > floor_db``), or a predicted mean damper travel moves by
    more than its standard error. A significant but smaller effect (chi2 summed over thousands of lines
    sees a fraction of the noise) is the model's form, not a finding: a numerical damping of the data's
    integrator read as 1 N s/m of tyre damping."""
    without = realise(base, [a for a in added if a[0] != name])
    full = realise(base, added)
    for m, p_with, p_without in zip(meas, predictions(full, meas), predictions(without, meas), strict=True):
        ref = dataclasses.replace(m, h=p_with)
        for i in range(len(m.specs)):
            for band in (None, *BANDS_HZ):
                g = gap(p_without, ref, [i], band)
                if g.n >= 6 and g.gap_db > g.floor_db:
                    return True
        if m.dc and np.max(np.abs(dc_residual(full, m) - dc_residual(without, m))) > 1.0:
            return True
    return False


@dataclass(frozen=True)
class FinalEffect(JsonFields):
    """One effect of the final joint re-fit (what car_corrected.yaml holds): values and standard deviations
    per parameter (SI), and the parameters that ended on a limit of the library's range (``at_bound``)."""

    effect: str
    title: str
    params: tuple[str, ...]
    units: tuple[str, ...]
    values: tuple[float, ...]
    std: tuple[float, ...]
    at_bound: tuple[str, ...] = ()


def final_fit(
    base: CarConfig, state: State, meas: Sequence[SessionFrfs]
) -> tuple[State, tuple[FinalEffect, ...], np.ndarray]:
    """The joint re-fit of the confirmed effects on all data: the state, each effect with its values and
    standard deviations, and the correlation matrix of all parameters."""
    if not state.added:
        return state, (), np.zeros((0, 0))
    values, std, _, _, corr = _fit(base, [], state.added, meas)
    final = realise(base, [(n, v) for (n, _), v in zip(state.added, values, strict=True)])
    out = []
    for (name, _), v, s in zip(state.added, values, std, strict=True):
        specs = EFFECTS[name].params(base)
        tol = [1e-3 * (p.hi - p.lo) for p in specs]
        hit = tuple(
            p.name
            for p, x, t in zip(specs, v, tol, strict=True)
            if x >= p.hi - t or (p.lo_is_limit and x <= p.lo + t)
        )
        out.append(
            FinalEffect(
                effect=name,
                title=EFFECTS[name].title,
                params=tuple(p.name for p in specs),
                units=tuple(p.unit for p in specs),
                values=tuple(v),
                std=tuple(s),
                at_bound=hit,
            )
        )
    return final, tuple(out), corr


@dataclass(frozen=True)
class Unexplained(JsonFields):
    """A frequency band where the residual stays above the noise floor (:func:`unexplained`): the FRF
    families (verdict labels, largest excess first) and sessions it is in, its chi2 excess over the floor
    and the significance (standard deviations, the line correlation included)."""

    band_hz: tuple[float, float]
    frfs: tuple[str, ...]
    sessions: tuple[str, ...]
    excess_chi2: float
    sigmas: float

    @property
    def text(self) -> str:
        frfs = self.frfs[0] if len(self.frfs) == 1 else f"{', '.join(self.frfs[:-1])} and {self.frfs[-1]}"
        return f"unexplained residual at {self.band_hz[0]:g}-{self.band_hz[1]:g} Hz in the {frfs} FRFs"


def family_label(name: str) -> str:
    """The verdict's name of an FRF row's family (``damper_vel_fl/fl`` -> ``damper-velocity``)."""
    base = name.split("/")[0]
    key = next(
        (k for k in sorted(FAMILY_LABEL, key=len, reverse=True) if base == k or base.startswith(k + "_")),
        base,
    )
    return FAMILY_LABEL.get(key, key)


def unexplained(state: State, meas: Sequence[SessionFrfs]) -> tuple[Unexplained, ...]:
    """Bands of ``BIN_HZ`` where an FRF family's residual, pooled over its rows and sessions on the trusted
    lines (coherence at least ``TRUSTED_COHERENCE``, where the noise floor's normal approximation holds),
    exceeds the floor by ``LOCAL_SIGMAS`` standard deviations of chi2 (variance ``2 n LINE_CORRELATION``
    for ``n`` residuals) and by ``LOCAL_EXCESS`` of ``n``; adjacent bins merged into bands, largest excess
    first. Each normalised residual counts at most ``LOCAL_CAP`` standard deviations, so a band is
    unexplained by a consistent excess over its lines, not by one outlying line."""
    sums: dict[tuple[str, int], list[float]] = {}
    where: dict[tuple[str, int], set[str]] = {}
    for pred, m in zip(predictions(state, meas), meas, strict=True):
        trusted = m.mask & (m.coherence >= TRUSTED_COHERENCE)
        lr = log_ratio(pred, m.h)
        cap = LOCAL_CAP**2
        r2 = np.where(
            trusted,
            np.minimum((lr.real / m.sigma) ** 2, cap) + np.minimum((lr.imag / m.sigma) ** 2, cap),
            0.0,
        )
        bins = np.floor(m.f_hz / BIN_HZ).astype(int)
        for i, name in enumerate(m.names):
            fam = family_label(name)
            for b in np.unique(bins[trusted[i]]):
                sel = trusted[i] & (bins == b)
                acc = sums.setdefault((fam, int(b)), [0.0, 0.0])
                acc[0] += float(r2[i, sel].sum())
                acc[1] += 2.0 * float(sel.sum())
                where.setdefault((fam, int(b)), set()).add(m.name)
    hot = {}
    for key, (chi, n) in sums.items():
        z = (chi - n) / math.sqrt(2 * n * LINE_CORRELATION) if n else 0.0
        if z > LOCAL_SIGMAS and chi > (1 + LOCAL_EXCESS) * n:
            hot[key] = (chi - n, z)
    bands: list[dict[str, Any]] = []
    for b in sorted({b for _, b in hot}):
        keys = [k for k in hot if k[1] == b]
        if bands and bands[-1]["hi"] == b:
            band = bands[-1]
        else:
            band = {"lo": b, "keys": []}
            bands.append(band)
        band["hi"] = b + 1
        band["keys"] += keys
    out = []
    for band in bands:
        per_family: dict[str, float] = {}
        for k in band["keys"]:
            per_family[k[0]] = per_family.get(k[0], 0.0) + hot[k][0]
        out.append(
            Unexplained(
                band_hz=(band["lo"] * BIN_HZ, band["hi"] * BIN_HZ),
                frfs=tuple(sorted(per_family, key=lambda f: -per_family[f])),
                sessions=tuple(sorted({s for k in band["keys"] for s in where[k]})),
                excess_chi2=float(sum(per_family.values())),
                sigmas=float(max(hot[k][1] for k in band["keys"])),
            )
        )
    return tuple(sorted(out, key=lambda u: -u.excess_chi2))


def alternatives(final: Sequence[FinalEffect], steps: Sequence[StepResult]) -> tuple[str, ...]:
    """Notes on named effects that other candidates fitted as well in their step
    (``StepResult.alternatives``): not an approximation, another answer the sessions cannot rule out."""
    named = {e.effect for e in final}
    return tuple(
        f"{s.winner.effect} fits as well as {' or '.join(s.alternatives)}: "
        "these sessions cannot tell them apart"
        for s in steps
        if s.winner is not None and s.winner.effect in named and s.alternatives
    )


def caveats(
    final: Sequence[FinalEffect], corr: np.ndarray, residual_bands: Sequence[Unexplained]
) -> tuple[str, ...]:
    """Why the named effects are only an approximation (empty when they are not): the bands of residual
    they leave (the two largest), parameters on a limit of the library, effects whose fits correlate
    above ``CORRELATED`` (they explain the data only together)."""
    out = [u.text for u in residual_bands[:2]]
    out += [f"{e.effect} {p} at the limit of the library" for e in final for p in e.at_bound]
    owner = [e.effect for e in final for _ in e.params]
    pairs = {
        tuple(sorted((owner[i], owner[j])))
        for i in range(len(owner))
        for j in range(i + 1, len(owner))
        if owner[i] != owner[j] and np.isfinite(corr[i, j]) and abs(corr[i, j]) > CORRELATED
    }
    out += [f"{a} and {b} only together (fits correlated)" for a, b in sorted(pairs)]
    return tuple(out)


def verdict(named: Sequence[str], *, caveats: Sequence[str] = (), notes: Sequence[str] = ()) -> str:
    """The one-line verdict of a diagnosis (FRF or modal-only) that named the effects ``named``, with the
    ``caveats`` that make them an approximation (or, with nothing named, that say where the residual is)
    and other ``notes`` (equally good alternatives)."""
    both = "; ".join([*caveats, *notes])
    if named and caveats:
        return f"best approximation: {', '.join(named)} ({both})"
    if named:
        return "missing effect(s): " + ", ".join(named) + (f" ({both})" if both else "")
    if caveats:
        return f"no effect of the library explains the residual: {'; '.join(caveats)}"
    return "no significant missing effect"


# ------------------------------------------------------------------------------------------ reporting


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
    ``final`` (the final joint re-fit, what car_corrected.yaml holds, per effect in ``final_effects``),
    the steps that added an effect (or the first, when none did), the confirmation of each added effect
    (``checks``), the localisation of the nominal gap, the modal comparison, the per-FRF and pooled gaps
    before/after, the amplitude checks, ``excess_reduction`` (:func:`excess_reduction`), the time-domain
    re-simulation (None unless run), the measurements, the effects not tested, the bands the corrected
    model leaves unexplained and the verdict's ``caveats``. JSON (diagnosis.json): :meth:`to_json`."""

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
    """Effects left out because no session shows the data their signature needs, or because they do not
    exist in the sessions' model kind (effect -> why)."""
    final_effects: tuple[FinalEffect, ...] = ()
    checks: tuple[Check, ...] = ()
    unexplained: tuple[Unexplained, ...] = ()
    caveats: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    """Named effects that other candidates fitted as well (:func:`alternatives`)."""
    model_kinds: tuple[str, ...] = ()
    """The model kind of each session (rig.diagnose.measure.model_kind)."""

    @property
    def named(self) -> list[str]:
        return [n for n, _ in self.final.added]

    @property
    def approximate(self) -> bool:
        """The named effects (or none) leave residual, sit on a limit or only explain the data together."""
        return bool(self.caveats)

    @property
    def verdict(self) -> str:
        return verdict(self.named, caveats=self.caveats, notes=self.notes)

    @property
    def sensor_corrections(self) -> dict[str, dict[str, float]]:
        """Per sensor family the fitted ``gain`` and ``latency_s`` (not part of the ride model)."""
        return sensor_table(self.final.sensors)

    def to_json(self) -> dict[str, Any]:
        """``verdict``, ``named``, ``approximate``, ``caveats``, ``notes``, ``unexplained`` (bands left above
        the noise floor), ``model_kinds``, ``gap_before``/``gap_after`` (:class:`Gap`), ``excess_reduction``,
        ``steps``, ``checks``, ``final_effects`` (the final joint re-fit: :class:`FinalEffect`),
        ``sensor_corrections``, ``localisation`` (the significant rows), ``modal``, ``frf_table``,
        ``amplitude_dependence``, ``time_domain_resimulation`` ({} unless run), ``not_tested``."""
        return jsonable(
            {
                "verdict": self.verdict,
                "named": self.named,
                "approximate": self.approximate,
                "caveats": self.caveats,
                "notes": self.notes,
                "unexplained": self.unexplained,
                "model_kinds": self.model_kinds,
                "gap_before": self.gap_before,
                "gap_after": self.gap_after,
                "excess_reduction": self.excess_reduction,
                "steps": self.steps,
                "checks": self.checks,
                "final_effects": self.final_effects,
                "sensor_corrections": self.sensor_corrections,
                "localisation": [r for r in self.localisation if r.significant],
                "modal": self.modal,
                "frf_table": self.frf_table,
                "amplitude_dependence": self.amplitude,
                "time_domain_resimulation": self.resimulated or {},
                "not_tested": self.not_tested,
            }
        )


def session_floors(final: State, meas: Sequence[SessionFrfs]) -> list[float]:
    """Per session, the chi2 noise alone gives: ``n``, or the corrected model's chi2 where that is lower
    (the coherence's noise floor is an upper bound where the estimator's variance is below it, e.g. a
    multi-input session, rig.diagnose.measure; the corrected model shows the floor is at most there)."""
    return [min(float(g.n), g.chi2) for g in session_gaps(final, meas)]


def excess_reduction(base: CarConfig, final: State, meas: Sequence[SessionFrfs]) -> float:
    """Fraction of the excess over the noise floor removed by the corrections: per session
    ``max(chi2 - floor, 0)`` (the squared excess gap times the information; ``floor``:
    :func:`session_floors`), summed over sessions so that a gap confined to one test is not diluted by the
    others."""
    floors = session_floors(final, meas)
    before = sum(
        max(g.chi2 - f, 0.0) for g, f in zip(session_gaps(realise(base, []), meas), floors, strict=True)
    )
    after = sum(max(g.chi2 - f, 0.0) for g, f in zip(session_gaps(final, meas), floors, strict=True))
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
                lr = log_ratio(pred[i, sel], m.h[i, sel]) / m.sigma[i, sel]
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
    the floor of both, on their common lines (a linear car gives the same FRF at every amplitude)."""
    out = []
    for i, a in enumerate(meas):
        for b in meas[i + 1 :]:
            if a.reference != b.reference or a.names != b.names:
                continue
            _, ia, ib = np.intersect1d(np.round(a.f_hz, 6), np.round(b.f_hz, 6), return_indices=True)
            same = all(
                np.allclose(
                    np.median(a.weights[k][..., ia].real), np.median(b.weights[k][..., ib].real), atol=0.1
                )
                for k in a.weights
                if k in b.weights
            ) and all(abs(a.aero_n.get(k, 0.0) - b.aero_n.get(k, 0.0)) <= 1.0 for k in {*a.aero_n, *b.aero_n})
            if not same or not ia.size:
                continue
            m = a.mask[:, ia] & b.mask[:, ib]
            ha, hb = a.h[:, ia][m], b.h[:, ib][m]
            lr = log_ratio(ha, hb) / np.hypot(a.sigma[:, ia][m], b.sigma[:, ib][m])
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


def _all_corner_weights(meas: SessionFrfs) -> dict[str, np.ndarray]:
    """The session's wheelpan weights with the corners a tied model kind leaves unrecorded filled from
    their group partner (for the relative motion of rig.analysis.pipeline.modal_form)."""
    w = dict(meas.weights)
    partner = (
        {"FR": "FL", "RR": "RL", "FL": "FR", "RL": "RR"}
        if meas.kind == "bounce_pitch"
        else {"RL": "FL", "RR": "FR", "FL": "RL", "FR": "RR"}
        if meas.kind == "roll4"
        else {}
    )
    for k, p in partner.items():
        if k not in w and p in w:
            w[k] = w[p]
    return w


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
        h, oo, io = modal_form(best.specs[i], frf, best.f_hz, _all_corner_weights(best), "displacement")
        out[body] = circle_fit(
            best.f_hz, h, output_order=oo, input_order=io, band_hz=(0.5, 20.0), valid=best.coherence[i] >= 0.8
        )
    return out


def modal_comparison(nominal: State, corrected: State, meas: Sequence[SessionFrfs]) -> ModalComparison:
    """Seed 000's table (rig.analysis.pipeline.modal_table) against the nominal and the corrected state,
    plus ``fn_model_fit_hz``/``zeta_model_fit``: the same circle fit applied to the model's own predicted
    FRFs (like for like: a circle fit of a heavily damped, coupled mode is not the pole frequency). The
    poles are of the first session's model kind."""
    from rig.analysis.pipeline import modal_table

    circles = measured_modes(meas)

    def rows(st: State) -> tuple[ModeComparison, ...]:
        model_fits = measured_modes(meas, predictions(st, meas))
        out = []
        for row in modal_table(modes(meas[0].model(st.car)), circles, {}):
            fits = model_fits.get(row.mode, [])
            lo, hi = (0.6 * row.fn_theory_hz, 1.6 * row.fn_theory_hz) if row.fn_theory_hz else (0, np.inf)
            sel = [c for c in fits if lo <= c.fn_hz <= hi] if row.mode in model_fits else []
            out.append(ModeComparison(row, tuple(c.fn_hz for c in sel), tuple(c.zeta for c in sel)))
        return tuple(out)

    return ModalComparison(nominal=rows(nominal), corrected=rows(corrected))


def resimulate(
    car: CarConfig, meas: SessionFrfs, *, physics_dt_s: float = RESIMULATION_DT_S
) -> np.ndarray | None:
    """Time-domain check of a (possibly non-linear) car: re-simulate the session's recorded wheelpan motion
    (interpolated to the physics step; velocity by ``np.gradient``; a tied group's input the mean of its
    recorded wheelpans) through rig.model's stepper in the session's model kind and estimate the FRFs
    exactly as from the measurement; returns them on the measured FRFs' lines (n_frf, freq), or None when
    the simulation does not stay finite (an unstable car). A session's static aero load is applied too,
    ramped in during an unrecorded lead-in (as recorded, rig.diagnose.synthetic.truth_signals)."""
    from rig.analysis.synth import simulate_roles
    from rig.diagnose.measure import frfs_from_signals
    from rig.diagnose.synthetic import aero_ramp, role_model

    model = role_model(meas.model(car))
    sig = meas.signals
    n = next(iter(sig.values())).size
    t = np.arange(n) / meas.fs_hz
    tf = np.arange(0.0, t[-1], physics_dt_s)
    u = np.zeros((len(model.input_names), tf.size))
    for i, name in enumerate(model.input_names):
        if not name.startswith("zr_"):
            continue
        group = name[3:]
        roles = [
            f"wheelpan_{c}" for c in CORNERS if corner_group(model, c) == group and f"wheelpan_{c}" in sig
        ]
        if roles:
            u[i] = np.interp(tf, t, np.mean([sig[r] for r in roles], axis=0))
            u[model.input_names.index(f"vr_{group}")] = np.gradient(u[i], physics_dt_s)
    aero = {a: f for a, f in meas.aero_n.items() if f"f_{a}" in model.input_names and f}
    lead, ramp = aero_ramp(tf.size, physics_dt_s) if aero else (0, None)
    if lead:
        u = np.hstack([np.repeat(u[:, :1], lead, axis=1), u])
        u[[i for i, nm in enumerate(model.input_names) if nm.startswith("vr_")], :lead] = 0.0
        for a, f in aero.items():
            u[model.input_index(f"f_{a}")] = f * ramp
    with np.errstate(all="ignore"):
        roles = simulate_roles(model, u, physics_dt_s, static_loads_n=model.static_corner_loads_n())
    roles = {r: v[lead:] for r, v in roles.items()}
    step_n = round(1.0 / (meas.fs_hz * physics_dt_s))
    sampled = {r: v[::step_n][:n] for r, v in roles.items() if r in sig}
    if not all(np.all(np.isfinite(v)) for v in sampled.values()):
        return None
    sim = frfs_from_signals(meas.name, sampled, meas.fs_hz, car)
    lines = np.searchsorted(sim.f_hz, meas.f_hz - 1e-9)
    ok = (lines < sim.f_hz.size) & np.isclose(sim.f_hz[np.minimum(lines, sim.f_hz.size - 1)], meas.f_hz)
    out = np.full(meas.h.shape, np.nan, complex)
    for i, nm in enumerate(meas.names):
        if nm in sim.names:
            out[i, ok] = sim.h[sim.names.index(nm), lines[ok]]
    return out


def resimulated_gaps(car: CarConfig, meas: Sequence[SessionFrfs]) -> tuple[SessionGap, ...]:
    """Per session: the gap of the time-domain re-simulation of ``car`` (:func:`resimulate`; no gap, NaN,
    when the re-simulation diverges)."""
    out = []
    for m in meas:
        h = resimulate(car, m)
        if h is None:
            out.append(SessionGap(m.name, Gap(float("nan"), float("nan"))))
            continue
        h = np.where(np.isfinite(h), h, m.h)
        out.append(SessionGap(m.name, gap(h, m)))
    return tuple(out)


def resimulation(base: CarConfig, state: State, meas: Sequence[SessionFrfs]) -> Resimulation:
    """The time-domain check of the nominal and the corrected car (once when they are one car)."""
    nominal = resimulated_gaps(base, meas)
    same = repr(state.car) == repr(base)
    return Resimulation(nominal, nominal if same else resimulated_gaps(state.car, meas))


def signature_flags(
    base: CarConfig, meas: Sequence[SessionFrfs], amp: Sequence[AmplitudeCheck]
) -> dict[str, bool]:
    """Which signatures (``SIGNATURE_TEXT``) the sessions show against the nominal car."""
    nominal = realise(base, [])
    return {
        "amplitude": any(a.amplitude_dependent for a in amp),
        "jacking": any(np.any(np.abs(dc_residual(nominal, m)) > DC_SIGMAS) for m in meas if m.dc),
        "clipping": any(f > CLIPPED_FRACTION for m in meas for f in m.unloaded.values()),
        "aero": any(abs(f) > 0 for m in meas for f in m.aero_n.values()),
    }


def candidates(
    base: CarConfig, meas: Sequence[SessionFrfs], flags: Mapping[str, bool]
) -> tuple[list[str], dict[str, str]]:
    """The effects to try and, for the others, why not: not in any session's model kind, or a signature
    the sessions do not show."""
    tried, why = [], {}
    kinds = {(m.kind, m.corner): m for m in meas}
    for name, e in EFFECTS.items():
        reasons = [e.applies(base, kind, m.model(base).corners) for (kind, _), m in kinds.items()]
        if all(reasons):
            why[name] = reasons[0]
        elif e.signatures is not None and not any(flags[s] for s in e.signatures):
            why[name] = "not identifiable from these sessions: needs " + " or ".join(
                SIGNATURE_TEXT[s] for s in e.signatures
            )
        else:
            tried.append(name)
    return tried, why


def diagnose(
    base: CarConfig,
    meas: Sequence[SessionFrfs],
    *,
    max_effects: int = 3,
    effects: Sequence[str] | None = None,
    resimulate_check: bool = False,
) -> Diagnosis:
    """Run the loop (module docstring) on measured sessions against the nominal car ``base``.

    When the corrected car holds a non-linear element (or ``resimulate_check``), the nominal and corrected
    cars are also re-simulated in the time domain on the recorded inputs (:func:`resimulated_gaps`): the
    corrected car's non-linear elements themselves must close the gap."""
    nominal = realise(base, [])
    state = nominal
    steps = []
    loc = localise(state, meas)
    amp = amplitude_dependence(meas)
    tried, not_tested = candidates(base, meas, signature_flags(base, meas, amp))
    if effects is not None:
        tried = [e for e in effects if e not in not_tested]
    for _ in range(max_effects):
        res = step(base, state, meas, effects=tried)
        steps.append(res)
        if res.winner is None:
            break
        state = res.state
        # a non-linear effect (the costly scans) whose scan showed no evidence is not scanned again
        tried = [n for n in tried if EFFECTS[n].kind != "nonlinear" or n in res.evidence]
    if len(state.added) > 1:
        state = revisit(base, state, [s for s in steps if s.winner is not None], meas)
    state, checks = confirm(base, state, meas)
    state, final_effects, corr = final_fit(base, state, meas)
    left = unexplained(state, meas)
    floor = sum(session_floors(state, meas))
    g0 = dataclasses.replace(pooled_gap(predictions(nominal, meas), meas), floor_chi2=floor)
    g1 = dataclasses.replace(pooled_gap(predictions(state, meas), meas), floor_chi2=floor)
    return Diagnosis(
        base=base,
        final=state,
        steps=tuple(s for s in steps if s.winner is not None) or tuple(steps[:1]),
        localisation=tuple(loc),
        modal=modal_comparison(nominal, state, meas),
        frf_table=tuple(frf_table(nominal, state, meas)),
        gap_before=g0,
        gap_after=g1,
        amplitude=tuple(amp),
        excess_reduction=excess_reduction(base, state, meas),
        resimulated=resimulation(base, state, meas) if resimulate_check or has_nonlinear(state.car) else None,
        meas=tuple(meas),
        not_tested=not_tested,
        final_effects=final_effects,
        checks=checks,
        unexplained=left,
        caveats=caveats(final_effects, corr, left) if final_effects else tuple(u.text for u in left[:2]),
        notes=alternatives(final_effects, steps),
        model_kinds=tuple(m.kind for m in meas),
    )
