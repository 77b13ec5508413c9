"""Measured FRFs of the sessions a diagnosis runs on, with their noise floor, and the model's twins.

Per session: the model kind that the car file and the recorded wheelpans allow (:func:`model_kind`:
quarter car, bounce-pitch half car, roll plane or 7-DoF), then the H1 FRFs of the derived channels
(rig.analysis.frf: body heave/pitch/roll, the gyros' pitch and roll, unsprung accelerations,
contact-patch loads, damper velocities; a quarter car's body accelerometer) against the most driven
wheelpan, each paired with the output of that model kind that predicts it, the input weights
``G_rc / G_rr`` of the other wheelpans (so the model prediction is ``sum_c H_yc w_c``,
rig.analysis.compare), and the noise floor from the coherence: the H1 estimate's relative standard
deviation in magnitude (and its phase standard deviation in radians) is (Bendat & Piersol)

    sigma = sqrt((1 - gamma^2) / (2 n_d gamma^2)),

with ``n_d`` the number of independent averages: Welch blocks overlapping by 75 % with a Hann window are
not independent; their variance is that of ``n_d ~= 0.53 n_avg`` blocks (Welch 1967; checked on the null
sessions of tests/test_diagnose_workflow.py, where the normalised residual of the true model has unit
variance). What the estimator cannot resolve adds in quadrature: a relative floor ``SIGMA_MIN``
(quantisation, the differentiators) and the Welch estimate's resolution bias, which grows as the line
spacing over the frequency squared (Bendat & Piersol 8.5: a smoothed spectrum is biased by about
``B_e^2 G'' / (24 G)``, ``B_e`` = 1.5 line spacings for a Hann window; for a spectrum ``G ~ f^-k`` that
is ``0.09 k (k + 1) (df / f)^2``, and H1 sees the difference of its output's and input's bias:
``LEAKAGE (df / f)^2``; ``SIGMA_MIN`` and ``LEAKAGE`` calibrated on the null sessions of
tests/test_diagnose_workflow.py, where the true model's chi2 per residual is then 0.75-1.1 in every 2 Hz
band from 0.75 to 22 Hz):

    sigma_total = sqrt(sigma^2 + SIGMA_MIN^2 + (LEAKAGE (df / f)^2)^2).
The band is where the reference wheelpan is driven: from ``f_min_hz`` up to the last line whose input
velocity PSD is within ``EXCITED_INPUT`` of its peak (at most ``f_max_hz`` and 0.4 of the sample rate),
less the two lines the Hann window's main lobe carries across a sharp band edge, so the wheel-hop modes
take part whenever the rig drives them.

Road sessions: when the moving wheelpans are not fully coherent with each other (independent left and
right tracks, rig.analysis.frf.inputs_fully_coherent), a single-input H1 against one of them blames the
others' share on noise and the model comparison loses what the diagnosis looks for. Then the FRFs are the
multi-input H1 (rig.analysis.frf.estimate_mimo_frf) over a well-conditioned subset of the wheelpans
(rig.analysis.frf.independent_inputs, as in the session analysis: a road whose rear axle replays the
front keeps FL and FR), one row per (FRF, selected input) named ``<frf>/<corner>``: the response per unit
of that input, the other selected inputs held still and the dependent ones moving through their measured
transfer ``T`` (``x_dep = T x_sel``), so the model twin is the model driven the same way,
``H_model [I; T]`` (the row's input weights). Noise floor: with the residual (uncorrelated) output
spectrum ``G_nn = (1 - gamma^2_y:x) G_yy`` from the multiple coherence, the partial FRF ``H_j`` has the
complex variance ``G_nn [G_xx^-1]_jj / n_d`` (Bendat & Piersol ch. 7, ``n_d - q + 1`` degrees of
freedom for ``q`` inputs), so

    sigma_j = sqrt(G_nn [G_xx^-1]_jj / (2 (n_d - q + 1) |H_j|^2)),

which is the single-input formula for ``q = 1``. Each row's ``coherence`` is the equivalent single-input
coherence ``1 / (1 + 2 (n_d - q + 1) sigma_j^2)`` (masks and weights as for a single input: a weak cross
term, e.g. a right wheel's response to the left input, falls out). This sigma is an upper bound: on the
null road sessions of tests/test_diagnose_road.py the true model's chi2 per residual is 0.2-0.6 (0.4-0.5
with only the front wheelpans driven, full rank; a single-input heave session at the road's 0.11 m/s RMS
gives 0.56-0.79), the unexplained ``1 - gamma^2`` holding more than the sensor noise at these input
levels; rig.diagnose.fit therefore does not read chi2 / N below 1 of such a session as the noise floor.

Model kinds with tied wheels (bounce-pitch: left and right of an axle; roll plane: front and rear of a
side) have one road input per group: a group's input is the mean of its recorded wheelpans (a half-car
rig records one per axle, a four-post rig driving a half-car model records both, equal).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import signal

from rig.analysis import compare
from rig.analysis.frf import (
    SAVGOL_WINDOW,
    FrfOptions,
    FrfSpec,
    convert_order,
    derived_signals,
    differentiate,
    differentiator_response,
    estimate_frf,
    estimate_mimo_frf,
    frf_specs,
    shown_frf,
)
from rig.analysis.pipeline import body_geometry, road_inputs, wheelpan_inputs
from rig.analysis.reader import Session
from rig.core.corners import CORNERS
from rig.core.results import jsonable
from rig.errors import ConfigError
from rig.model import CarConfig, Model, build_model
from rig.model.frf import NAMED_INPUTS
from rig.model.frf import frf as model_frf

FIT_FRFS = ("heave", "pitch", "roll", "unsprung_", "cp_load_", "damper_vel_")
"""The FRFs a diagnosis fits (by name prefix), besides the gyro rows; a quarter car's body is its corner's
sprung accelerometer (``sprung_<c>``)."""
GYRO_SPECS = (
    FrfSpec("pitch_rate", "gyro_pitch", 1, 0, 0, "rad/m", "pitch (gyro) / input", "theta_p", 0, "pitch"),
    FrfSpec("roll_rate", "gyro_roll", 1, 0, 0, "rad/m", "roll (gyro) / input", "theta_r", 0, "roll"),
)
"""The pitch and roll gyros as FRFs (rad/s measured, shown as rad per m of input like the
accelerometer-derived pitch and roll)."""
OVERLAP_EFFICIENCY = 0.53
SIGMA_MIN = 0.005
LEAKAGE = 0.5
EXCITED_COHERENCE = 0.7
"""An FRF takes part only if its median coherence in band reaches this (a roll test's heave FRF does not)."""
EXCITED_INPUT = 0.01
"""The band ends where the reference input's velocity PSD falls below this fraction of its peak."""
DIAGNOSE_FRF = FrfOptions(block_s=4.0, f_min_hz=0.75, f_max_hz=45.0, coherence_min=0.8)
FAMILY_OF_CHANNEL = (
    (("heave_acc", "pitch_acc", "roll_acc", "acc_sprung_"), "acc_sprung"),
    (("acc_unsprung_",), "acc_unsprung"),
    (("cp_load_",), "load"),
    (("damper_",), "damper"),
    (("gyro_",), "gyro"),
)
"""Derived channel (by prefix) -> the role family of the sensors it comes from (rig.core.sensors)."""
KIND_PREFERENCE = {
    1: ("quarter",),
    "side": ("bounce_pitch", "full7"),
    "axle": ("roll4", "full7"),
    4: ("full7", "bounce_pitch", "roll4"),
}
"""Model kinds by the recorded wheelpans, most fitting first: one wheelpan (a quarter-car rig), a front
and a rear one (a half-car rig: left and right tied), a left and a right one (a roll-plane rig), or more."""


def channel_family(channel: str) -> str:
    """The role family (``acc_sprung``, ``acc_unsprung``, ``load``, ``damper``, ``gyro``) of a derived
    channel, whose sensor corrections (gain, latency) apply to it."""
    for prefixes, family in FAMILY_OF_CHANNEL:
        if channel.startswith(prefixes):
            return family
    raise ConfigError(f"channel {channel!r}: no sensor family")


def model_kind(car: CarConfig, roles: Sequence[str], *, source: str = "") -> tuple[str, str]:
    """(model kind, corner) a session of these ``roles`` is diagnosed with: the first kind of
    :data:`KIND_PREFERENCE` for its recorded wheelpans that the car file supports; ``corner`` is a quarter
    car's (the recorded wheelpan's, else ``fl``). ConfigError (one line) when the car supports none."""
    corners = sorted({r.rsplit("_", 1)[-1] for r in wheelpan_inputs(roles)}, key=CORNERS.index)
    if not corners:
        raise ConfigError(
            f"{source or car.path}: no wheelpan input channels (wheelpan_<c> or cmd_wheelpan_<c>)"
        )
    if car.quarter_only:
        return "quarter", corners[0]
    if len(corners) == 1:
        prefer = KIND_PREFERENCE[1]
    elif len(corners) == 2 and corners[0][1] == corners[1][1]:
        prefer = KIND_PREFERENCE["side"]
    elif len(corners) == 2 and corners[0][0] == corners[1][0]:
        prefer = KIND_PREFERENCE["axle"]
    else:
        prefer = KIND_PREFERENCE[4]
    kind = next((k for k in prefer if k in car.kinds), None)
    if kind is None:
        raise ConfigError(
            f"{car.path}: kind: this car supports {', '.join(car.kinds)}; sessions with wheelpans at "
            f"{', '.join(corners)} need {' or '.join(prefer)}"
        )
    return kind, corners[0]


@dataclass
class SessionFrfs:
    """One session's measured FRFs (``h``, ``coherence``, ``sigma``: (n_frf, freq)) and input weights
    (model input -> ``(freq,)``, or ``(n_frf, freq)`` per row for a multi-input estimate), with the model
    kind (and a quarter car's corner) it is compared with."""

    name: str
    f_hz: np.ndarray
    specs: list[FrfSpec]
    h: np.ndarray
    coherence: np.ndarray
    sigma: np.ndarray
    mask: np.ndarray
    weights: dict[str, np.ndarray]
    reference: str
    n_averages: int
    input_rms_m_per_s: float
    dc: dict[str, tuple[float, float]] = field(default_factory=dict)
    """Per corner with a damper pot: its mean travel about static and the standard error
    (:func:`damper_mean`)."""
    signals: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    fs_hz: float = 0.0
    aero_n: dict[str, float] = field(default_factory=dict)
    """Mean commanded aero force per actuator (N, ``cmd_aero_<actuator>``): the plan's static aero load."""
    cache: dict = field(repr=False, compare=False, default_factory=dict)
    """Per-session work of the fit (:func:`input_frf`, the model's predictions)."""
    unloaded: dict[str, float] = field(default_factory=dict)
    """Per corner with a load cell: fraction of samples piled up at the load's floor, the tyre in the air
    (:func:`load_floor`)."""
    load_floor_n: dict[str, float] = field(default_factory=dict)
    """Per corner with a load cell: the level of that floor (N, :func:`load_floor`)."""
    inputs: tuple[str, ...] = ()
    """Multi-input estimate (module docstring): the selected wheelpan roles, the FRFs' columns; () for a
    single-input estimate against ``reference``."""
    row_input: tuple[int, ...] = ()
    """Multi-input estimate: per FRF row, its column (index into ``inputs``)."""
    dependent: tuple[str, ...] = ()
    """Multi-input estimate: the wheelpan roles that follow the selected ones (``T``)."""
    kind: str = "full7"
    """The model kind of this session (:func:`model_kind`)."""
    corner: str = "fl"
    """A quarter car's corner."""

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.specs]

    @property
    def families(self) -> list[str]:
        """Per FRF row, the sensor family of its output channel (:func:`channel_family`)."""
        return [channel_family(s.channel) for s in self.specs]

    def model(self, car: CarConfig) -> Model:
        """``car``'s model of this session's kind, with the roll its accelerometers sense
        (:func:`sensed_roll`)."""
        return sensed_roll(build_model(car, self.kind, corner=self.corner))


SENSED_ROLL = "roll_sensed"
"""The model output the measured roll FRF is compared with (:func:`sensed_roll`)."""


def sensed_roll(model: Model) -> Model:
    """``model`` with the output ``roll_sensed``: the body roll as rig.analysis.frf.derived_signals takes it
    from the corner accelerometers, the mean over axles of ``(z_l - z_r) / track`` of their points (a
    displacement). For a rigid body with the accelerometers at half track it is ``theta_r``; with chassis
    torsion it is the axles' mean roll ``theta_r + (1/2 - s) theta_t`` (rig.model.library.ChassisTorsion),
    which ``theta_r`` alone misses. Unchanged for a kind without roll or without both accelerometers of an
    axle."""
    car = model.car
    rows = [
        (model.Oa[model.output_index(f"acc_{lft}")] - model.Oa[model.output_index(f"acc_{rgt}")]) / track
        for lft, rgt, track in (("fl", "fr", car.track_front_m), ("rl", "rr", car.track_rear_m))
        if {f"acc_{lft}", f"acc_{rgt}"} <= set(model.output_names) and track
    ]
    if "theta_r" not in model.output_names or not rows or SENSED_ROLL in model.output_names:
        return model
    zero = np.zeros((1, model.Oq.shape[1]))
    return dataclasses.replace(
        model,
        output_names=(*model.output_names, SENSED_ROLL),
        Oq=np.vstack([model.Oq, np.mean(rows, axis=0)[None]]),
        Ov=np.vstack([model.Ov, zero]),
        Oa=np.vstack([model.Oa, zero]),
        Ou=np.vstack([model.Ou, np.zeros((1, model.Ou.shape[1]))]),
    )


def corner_group(model: Model, corner: str) -> str | None:
    """The wheelpan input group that carries ``corner`` in ``model``'s kind (the corner itself, its axle
    in a bounce-pitch model, its side in a roll-plane model; None: not in the model)."""
    axle = "front" if corner[0] == "f" else "rear"
    return next((g for g in (corner, axle, _side(corner)) if f"zr_{g}" in model.input_names), None)


def _model_spec(spec: FrfSpec, model: Model) -> FrfSpec | None:
    """``spec`` with its model twin renamed to the output of ``model``'s kind that predicts it (a tied
    wheel's acceleration is its group's; a quarter car's body accelerometer is ``z_s``''s), or None when
    the kind has no such output (pitch in a roll-plane model)."""
    out = spec.model_output
    if spec.channel == "roll_acc" and SENSED_ROLL in model.output_names:
        return replace(spec, model_output=SENSED_ROLL)
    if out in model.output_names:
        return spec
    if model.kind == "quarter" and out.startswith("acc_") and not out.startswith("acc_u_"):
        return replace(spec, model_output="z_s_dd")
    if out.startswith("acc_u_"):
        group = corner_group(model, out[len("acc_u_") :])
        return (
            replace(spec, model_output=f"acc_u_{group}") if f"acc_u_{group}" in model.output_names else None
        )
    return None


def _side(corner: str) -> str:
    return "left" if corner[1] == "l" else "right"


def excited_band(
    reference: np.ndarray, fs_hz: float, options: FrfOptions = DIAGNOSE_FRF
) -> tuple[float, float]:
    """(f_min, f_top) Hz: where the reference wheelpan is driven (module docstring), from the Welch PSD
    of its velocity (``np.gradient``) with the FRF's blocks."""
    kw = options.welch_kwargs(fs_hz, reference.size)
    f, p = signal.welch(np.gradient(np.asarray(reference, float), 1.0 / fs_hz), **kw)
    cap = min(options.f_max_hz, 0.4 * fs_hz)
    sel = (f >= options.f_min_hz) & (f <= cap)
    if not sel.any() or p[sel].max() <= 0:
        return options.f_min_hz, cap
    driven = f[sel][p[sel] >= EXCITED_INPUT * p[sel].max()]
    return options.f_min_hz, float(driven.max()) - 2 * float(f[1] - f[0])


def frfs_from_signals(
    name: str,
    signals: Mapping[str, np.ndarray],
    fs_hz: float,
    car: CarConfig,
    *,
    options: FrfOptions = DIAGNOSE_FRF,
    coherence_fit_min: float = 0.5,
    multi_input: bool = True,
) -> SessionFrfs:
    """Measured FRFs of one session from role-keyed signals on one time grid (module docstring).

    ``multi_input=False``: the single-input estimate against the most driven wheelpan even when the
    wheelpans are not coherent (what a road session gave before the multi-input path)."""
    kind, corner = model_kind(car, list(signals), source=name)
    inputs = wheelpan_inputs(signals)
    spread = {r: float(np.std(signals[r])) for r in inputs}
    reference = max(spread, key=lambda r: spread[r])
    if spread[reference] <= 0:
        raise ConfigError(f"{name}: no wheelpan moves (std 0)")
    band_hz = excited_band(np.asarray(signals[reference], float), fs_hz, options)
    options = dataclasses.replace(options, f_max_hz=band_hz[1])
    model = sensed_roll(build_model(car, kind, corner=corner))
    outputs = {
        r: v for r, v in signals.items() if r.startswith(("acc_sprung_", "acc_unsprung_", "load_", "damper_"))
    }
    derived = derived_signals(outputs, body_geometry(car) if kind != "quarter" else None)
    derived.update(
        {s.channel: np.asarray(signals[s.channel], float) for s in GYRO_SPECS if s.channel in signals}
    )
    derived = {c: v for c, v in derived.items() if np.all(np.isfinite(v))}
    wanted = (*FIT_FRFS, "sprung_") if kind == "quarter" else FIT_FRFS
    candidates = [*(s for s in frf_specs(list(derived)) if s.name.startswith(wanted)), *GYRO_SPECS]
    specs = [m for s in candidates if s.channel in derived and (m := _model_spec(s, model)) is not None]
    channels = sorted({s.channel for s in specs})
    y = np.stack([derived[c] for c in channels])
    orders = [
        2 if c.endswith("_acc") or c.startswith("acc_") else 1 if c.startswith("gyro_") else 0
        for c in channels
    ]
    excited = [r for r in inputs if spread[r] > 1e-3 * spread[reference]]
    model_input_of = {r: inputs[r] for r in excited}
    selected, dependent, _ = (
        road_inputs(signals, excited, fs_hz, options=options) if multi_input else ([], [], 0.0)
    )
    row_input: list[int] = []
    if selected:
        side = _Outputs(signals, fs_hz, options, y, channels, orders, specs, model_input_of)
        f, specs, h, coh, sigma, weights, n_avg, row_input = _mimo_rows(side, selected, dependent)
    else:
        frfs = estimate_frf(
            signals[reference][None],
            y,
            fs_hz,
            options=options,
            input_names=[reference],
            output_names=channels,
            input_orders=[0],
            output_orders=orders,
        )
        weights = wheelpan_weights(signals, reference, model_input_of, fs_hz, options=options)
        f = frfs.f_hz
        h = np.stack([shown_frf(frfs, s, reference) for s in specs])
        coh = np.stack([frfs.coherence[frfs.index(s.channel, reference)] for s in specs])
        n_avg = frfs.n_averages
        n_d = max(OVERLAP_EFFICIENCY * n_avg, 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            sigma = np.sqrt((1 - coh) / (2 * n_d * np.maximum(coh, 1e-12)))
        sigma = resolution_floor(sigma, f)
    band = (f >= band_hz[0]) & (f <= band_hz[1])
    f, h, coh, sigma = f[band], h[:, band], coh[:, band], sigma[:, band]
    weights = {k: v[..., band] for k, v in weights.items()}
    excited_frf = np.median(coh, axis=-1) >= EXCITED_COHERENCE
    mask = excited_frf[:, None] & (coh >= coherence_fit_min) & np.isfinite(h) & (np.abs(h) > 0)
    vel = np.gradient(signals[reference], 1.0 / fs_hz)
    pots = [c for c in CORNERS if f"damper_{c}" in signals and f"damper_x_{c}" in model.output_names]
    floors = {c: load_floor(signals[f"load_{c}"]) for c in CORNERS if f"load_{c}" in signals}
    return SessionFrfs(
        name=name,
        f_hz=f,
        specs=specs,
        h=h,
        coherence=coh,
        sigma=sigma,
        mask=mask,
        weights=weights,
        reference=selected[0] if selected else reference,
        n_averages=n_avg,
        input_rms_m_per_s=float(np.std(vel)),
        dc={c: damper_mean(signals[f"damper_{c}"], fs_hz) for c in pots},
        signals=dict(signals),
        fs_hz=fs_hz,
        aero_n={
            r[len("cmd_aero_") :]: float(np.mean(v)) for r, v in signals.items() if r.startswith("cmd_aero_")
        },
        unloaded={c: floors[c][0] for c in floors},
        load_floor_n={c: floors[c][1] for c in floors},
        inputs=tuple(selected),
        row_input=tuple(row_input),
        dependent=tuple(dependent),
        kind=kind,
        corner=corner,
    )


def wheelpan_weights(
    signals: Mapping[str, np.ndarray],
    reference: str,
    model_input_of: Mapping[str, str],
    fs_hz: float,
    *,
    options: FrfOptions,
) -> dict[str, np.ndarray]:
    """Single-input weights ``G_rc / G_rr`` of each moving wheelpan role against ``reference``, keyed by
    model input (as rig.analysis.pipeline.input_weights), with each wheelpan differentiated like the
    reference (``options.differentiate_input``, rig.analysis.frf.estimate_frf) and the differentiator's
    exact response divided out: the Welch estimate then sees two spectra of one shape, so a wheelpan that
    copies the reference gets a weight of 1 on every line (estimated against the differentiated
    reference alone, the steep displacement spectrum's leakage leaves errors of several per cent at
    2-4 Hz, where the FRFs of accelerations are unbiased)."""
    roles = list(model_input_of)
    q = options.differentiate_input
    y = np.stack([np.asarray(signals[r], float) for r in roles])
    diff = bool(q) and y.shape[-1] > SAVGOL_WINDOW
    est = estimate_frf(
        np.asarray(signals[reference], float)[None],
        differentiate(y, fs_hz, q) if diff else y,
        fs_hz,
        options=options,
    )
    resp = differentiator_response(est.f_hz, fs_hz, q) if diff else np.ones(est.f_hz.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        return {model_input_of[r]: est.h1[i, 0] / resp for i, r in enumerate(roles)}


@dataclass(frozen=True)
class _Outputs:
    """A session's output side, shared by its single- and multi-input estimates: the role ``signals`` on
    one grid (``fs_hz``), the derived output channels ``y`` (channels, time) with their names and
    differentiation ``orders``, the FRF ``specs`` and each excited wheelpan role's model input."""

    signals: Mapping[str, np.ndarray]
    fs_hz: float
    options: FrfOptions
    y: np.ndarray
    channels: list[str]
    orders: list[int]
    specs: list[FrfSpec]
    corner_of: Mapping[str, str]


def _mimo_rows(side: _Outputs, selected: list[str], dependent: list[str]) -> tuple:
    """Multi-input rows (module docstring) of the ``selected`` wheelpan roles, the ``dependent`` ones
    following them: frequencies, row specs, FRFs, equivalent coherence, sigma, per-row model input
    weights ``[I; T]``, number of averages, each row's column."""
    x = np.stack([np.asarray(side.signals[r], float) for r in selected])
    q = len(selected)
    est = estimate_mimo_frf(
        x,
        side.y,
        side.fs_hz,
        options=side.options,
        input_names=selected,
        output_names=side.channels,
        input_orders=[0] * q,
        output_orders=side.orders,
    )
    frfs = est.frfs
    f = frfs.f_hz
    n_avg = frfs.n_averages
    dof = max(OVERLAP_EFFICIENCY * n_avg - q + 1, 1.0)
    q_diff = side.options.differentiate_input
    diff = q_diff and x.shape[-1] > SAVGOL_WINDOW
    resp = differentiator_response(f, side.fs_hz, q_diff) if diff else np.ones(f.size)
    ginv = np.full((q, f.size), np.nan)
    gm = np.moveaxis(est.g_xx_matrix[:, :, est.valid], -1, 0)
    ginv[:, est.valid] = np.real(np.einsum("fii->if", np.linalg.inv(gm)))
    g_nn = (1.0 - est.multiple_coherence) * frfs.g_yy  # (out, freq)
    transfer = np.zeros((len(dependent), q, f.size), complex)
    if dependent:
        xd = np.stack([np.asarray(side.signals[r], float) for r in dependent])
        xd = differentiate(xd, side.fs_hz, q_diff) if diff else xd  # like the inputs (wheelpan_weights)
        transfer = estimate_mimo_frf(x, xd, side.fs_hz, options=side.options).frfs.h1[:, :q] / resp
    with np.errstate(divide="ignore", invalid="ignore"):
        # |H_j| in the differentiated input's units, like G_xx
        var = g_nn[:, None, :] * ginv[None] * np.abs(resp) ** 2 / np.abs(frfs.h1[:, :q]) ** 2
        sig_raw = np.sqrt(var / (2 * dof))
        coh_eq = np.nan_to_num(1.0 / (1.0 + 2 * dof * sig_raw**2), nan=0.0)
    rows, h, coh, sigma, row_input = [], [], [], [], []
    weights: dict[str, list[np.ndarray]] = {side.corner_of[r]: [] for r in (*selected, *dependent)}
    for j, ref in enumerate(selected):
        for s in side.specs:
            o = side.channels.index(s.channel)
            rows.append(
                replace(s, name=f"{s.name}/{ref.rsplit('_', 1)[-1]}", label=f"{s.label} (multi-input)")
            )
            h.append(shown_frf(frfs, s, ref))
            coh.append(coh_eq[o, j])
            sigma.append(resolution_floor(sig_raw[o, j], f))
            row_input.append(j)
            for k, r in enumerate(selected):
                weights[side.corner_of[r]].append(np.full(f.size, 1.0 if k == j else 0.0, complex))
            for d, r in enumerate(dependent):
                weights[side.corner_of[r]].append(transfer[d, j])
    w = {k: np.stack(v) for k, v in weights.items()}
    return f, rows, np.stack(h), np.stack(coh), np.stack(sigma), w, n_avg, row_input


def resolution_floor(sigma: np.ndarray, f_hz: np.ndarray) -> np.ndarray:
    """``sigma`` with what the estimator cannot resolve added in quadrature (module docstring):
    ``sqrt(sigma^2 + SIGMA_MIN^2 + (LEAKAGE (df / f)^2)^2)`` on the lines ``f_hz`` (spacing ``df``)."""
    f = np.asarray(f_hz, float)
    df = float(f[1] - f[0]) if f.size > 1 else 0.0
    with np.errstate(divide="ignore"):
        leak = np.where(f > 0, LEAKAGE * (df / np.where(f > 0, f, 1.0)) ** 2, np.inf)
    return np.sqrt(np.asarray(sigma) ** 2 + SIGMA_MIN**2 + leak**2)


UNLOADED_LEVEL = 0.03
"""Band (fraction of the corner's mean load) above a load record's minimum that counts as its floor (the
load cell's noise is a few N against hundreds of N static)."""


def load_floor(load_n: np.ndarray) -> tuple[float, float]:
    """The fraction of a wheelpan load-cell record (total load, N) piled up at a floor, and the floor's level
    (N): the most populated band ``[e, e + L]`` (``L = UNLOADED_LEVEL`` x the mean load), less the next band
    ``(e + L, e + 2 L]``, over starts ``e`` in quarter-band steps from the record's minimum to half way to
    its mean. A smooth load distribution is about as sparse in a band as next to it; a tyre in the air sits
    on a floor (zero total load or whatever its contact preload leaves), which a logger's anti-alias filter
    rings below at each lift-off and landing, so the floor need not be the minimum. (0, minimum) for a tared
    cell or no pile."""
    x = np.asarray(load_n, float)
    band = UNLOADED_LEVEL * float(np.mean(x))
    lo = float(np.min(x))
    if band <= 0:
        return 0.0, lo
    xs = np.sort(x)
    starts = np.arange(lo, lo + 0.5 * (float(np.mean(x)) - lo) + 0.25 * band, 0.25 * band)

    def within(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # samples in [a, b]
        return np.searchsorted(xs, b, side="right") - np.searchsorted(xs, a, side="left")

    piled = (within(starts, starts + band) - within(starts + band, starts + 2 * band)) / x.size
    k = int(np.argmax(piled))
    return (float(piled[k]), float(starts[k])) if piled[k] > 0 else (0.0, lo)


def input_frf(meas: SessionFrfs, values: np.ndarray, *, options: FrfOptions = DIAGNOSE_FRF) -> np.ndarray:
    """H1 of a signal on the session's samples (e.g. a non-linear element's force computed from the recorded
    travels) against the session's reference wheelpan, on the session's lines (like its input weights);
    for a multi-input session the partial FRF against each row's column, ``(n_frf, freq)``.

    The same estimate as rig.analysis.frf.estimate_frf / estimate_mimo_frf (Welch segments, window,
    constant detrend, the differentiated input and its exact response), with the inputs' segment spectra
    computed once per session: ``H1 = sum_k conj(X_k) Y_k / sum_k |X_k|^2`` on each line, or
    ``H^T = G_xx^-1 G_xy`` for several inputs (a fit evaluates it many times).
    """
    key = ("input_frf", options)
    if key not in meas.cache:
        roles = list(meas.inputs) or [meas.reference]
        x = np.stack([np.asarray(meas.signals[r], float) for r in roles])
        kw = options.welch_kwargs(meas.fs_hz, x.shape[-1])
        nperseg, noverlap = kw["nperseg"], kw["noverlap"]
        q = options.differentiate_input
        diff = bool(q) and x.shape[-1] > SAVGOL_WINDOW
        xq = differentiate(x, meas.fs_hz, q) if diff else x
        idx = np.arange(0, x.shape[-1] - nperseg + 1, nperseg - noverlap)[:, None] + np.arange(nperseg)
        win = signal.get_window(options.window, nperseg)
        f = np.fft.rfftfreq(nperseg, 1.0 / meas.fs_hz)
        lines = np.searchsorted(f, meas.f_hz - 1e-9)
        resp = differentiator_response(f[lines], meas.fs_hz, q) if diff else np.ones(lines.size)

        def spectra(v: np.ndarray) -> np.ndarray:
            seg = v[..., idx]
            if options.detrend == "constant":
                seg = seg - seg.mean(axis=-1, keepdims=True)
            return np.fft.rfft(seg * win, axis=-1)[..., lines]

        xc = np.conj(spectra(xq))  # (inputs, segments, lines)
        g = np.einsum("isf,ksf->fik", xc, np.conj(xc))  # G_xx[i, k] = sum conj(X_i) X_k
        ginv = np.linalg.pinv(g) * resp[:, None, None]
        pick = np.asarray(meas.row_input, int) if meas.inputs else None
        meas.cache[key] = (spectra, xc, ginv, pick)
    spectra, xc, ginv, pick = meas.cache[key]
    g_xy = np.einsum("isf,sf->fi", xc, spectra(np.asarray(values, float)))
    h = np.einsum("fji,fi->jf", ginv, g_xy)  # (inputs, lines)
    return h[0] if pick is None else h[pick]


def damper_mean(x: np.ndarray, fs_hz: float) -> tuple[float, float]:
    """Mean damper travel about static (m; the pots are zeroed on the static car) and its standard error,
    ``sqrt(G(f -> 0) / (2 T))`` with ``G`` the one-sided Welch PSD (largest value below 1 Hz)."""
    x = np.asarray(x, float)
    f, p = signal.welch(x, fs=fs_hz, nperseg=min(1024, len(x)), detrend="constant")
    g0 = float(np.max(p[(f > 0) & (f < 1.0)], initial=float(p[1]) if p.size > 1 else 0.0))
    return float(np.mean(x)), float(np.hypot(np.sqrt(g0 * fs_hz / (2 * len(x))), 1e-6))


def frfs_from_session(session: Session, car: CarConfig, **kw: object) -> SessionFrfs:
    """:func:`frfs_from_signals` on a read MCAP session (all roles on the first role's grid)."""
    roles = sorted(session.channels)
    t, values = session.aligned(roles)
    return frfs_from_signals(
        session.path, dict(zip(roles, values, strict=True)), 1.0 / float(t[1] - t[0]), car, **kw
    )


def predict(
    model: Model,
    meas: SessionFrfs,
    sensors: Mapping[str, tuple[float, float]] | None = None,
    *,
    weights: Mapping[str, np.ndarray] | None = None,
    h: np.ndarray | None = None,
) -> np.ndarray:
    """The model's FRFs for the session's excitation, (n_frf, freq), in the measured FRFs' kinds, as the
    session's sensors record them: :func:`response` times :func:`sensor_factors`."""
    return response(model, meas, weights=weights, h=h) * sensor_factors(meas, sensors or {})


def response(
    model: Model,
    meas: SessionFrfs,
    *,
    weights: Mapping[str, np.ndarray] | None = None,
    h: tuple[list[str], np.ndarray] | None = None,
) -> np.ndarray:
    """The model's FRFs for the session's excitation, (n_frf, freq), in the measured FRFs' kinds:
    ``sum_c H_yc w_c`` over the model inputs ``c`` of the (per-row) input ``weights`` (default the
    session's; e.g. with a non-linear element's feedback force as one more input), the wheelpans of a
    tied group as their mean (module docstring).

    ``h``: (inputs, the model's FRFs of :func:`model_outputs` x those inputs x the session's lines), when
    already computed for another session on the same lines (:func:`responses`).
    """
    weights = grouped_weights(model, meas.weights if weights is None else weights)
    outputs = model_outputs(meas)
    inputs = [k for k in weights if k in NAMED_INPUTS or k in model.input_names]
    if h is None or not set(inputs) <= set(h[0]):
        h = (inputs, model_frf(model, meas.f_hz, inputs=inputs, outputs=outputs))
    names, hh = h
    n, nf = len(meas.specs), meas.f_hz.size
    w = np.stack([np.broadcast_to(np.asarray(weights[k]), (n, nf)) for k in inputs])
    rows = [outputs.index(s.model_output) for s in meas.specs]
    eff = np.einsum("rif,irf->rf", hh[rows][:, [names.index(k) for k in inputs]], w)
    out = np.empty_like(meas.h)
    for i, s in enumerate(meas.specs):
        out[i] = convert_order(
            eff[i],
            meas.f_hz,
            output_shift=s.shown_output_order - s.model_order,
            input_shift=s.shown_input_order,
        )
    return out


def grouped_weights(model: Model, weights: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The input weights with each tied group's recorded wheelpans (``FL`` .. ``RR``) replaced by their
    mean on the group's first recorded corner (a model input ``FL`` of a bounce-pitch model moves the
    whole front axle, rig.model.frf); unchanged for a 7-DoF or quarter model."""
    groups: dict[str | None, list[str]] = {}
    for k in weights:
        if k in CORNER_INPUTS:
            groups.setdefault(corner_group(model, k.lower()), []).append(k)
    if all(len(v) == 1 for v in groups.values()):
        return dict(weights)
    out = {k: v for k, v in weights.items() if k not in CORNER_INPUTS}
    for keys in groups.values():
        out[keys[0]] = sum(np.asarray(weights[k]) for k in keys) / len(keys)
    return out


def sensor_factors(meas: SessionFrfs, sensors: Mapping[str, tuple[float, float]]) -> np.ndarray | float:
    """Per FRF row, the gain x ``exp(-j w tau)`` of the sensor corrections (role family -> (gain,
    latency_s)) of its output channel's family, (n_frf, freq); 1.0 without corrections."""
    if not sensors:
        return 1.0
    out = np.ones(meas.h.shape, complex)
    for i, fam in enumerate(meas.families):
        if fam in sensors:
            gain, tau = sensors[fam]
            out[i] = gain * np.exp(-2j * np.pi * meas.f_hz * tau)
    return out


CORNER_INPUTS = tuple(compare.CORNER_INPUTS.values())


def model_outputs(meas: SessionFrfs) -> list[str]:
    """The model outputs of the session's FRFs, each once, in row order."""
    return list(dict.fromkeys(s.model_output for s in meas.specs))


def predict_all(
    model: Model, meas: Sequence[SessionFrfs], sensors: Mapping[str, tuple[float, float]] | None = None
) -> list[np.ndarray]:
    """:func:`predict` for several sessions of one model, computing the model FRFs once per frequency grid
    and output list."""
    return [r * sensor_factors(m, sensors or {}) for r, m in zip(responses(model, meas), meas, strict=True)]


def responses(
    model: Model, meas: Sequence[SessionFrfs], weights: Sequence[Mapping[str, np.ndarray]] | None = None
) -> list[np.ndarray]:
    """:func:`response` of one model for several sessions (of its kind) with their ``weights`` (default
    each session's), the model FRFs computed once per frequency grid and output list for the wheelpans
    and every other input any session weights."""
    weights = weights or [m.weights for m in meas]
    extra = sorted({k for w in weights for k in w if k not in CORNER_INPUTS and k in model.input_names})
    inputs = [*(k for k in CORNER_INPUTS if corner_group(model, k.lower())), *extra]
    cache: dict[tuple, tuple[list[str], np.ndarray]] = {}
    out = []
    for m, w in zip(meas, weights, strict=True):
        outputs = model_outputs(m)
        key = (m.f_hz.size, float(m.f_hz[0]), float(m.f_hz[-1]), tuple(outputs))
        if key not in cache:
            cache[key] = (inputs, model_frf(model, m.f_hz, inputs=inputs, outputs=outputs))
        out.append(response(model, m, weights=w, h=cache[key]))
    return out


LOG_RATIO_MAX = math.log(1e6)
"""The log-magnitude error saturates here: a model that predicts no response where one is measured (a
symmetric model under a warp input of an asymmetric car) is far off, not infinitely."""


def log_ratio(pred: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``ln(pred / h)`` (complex: log-magnitude and phase error), the magnitude part within
    +-``LOG_RATIO_MAX``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.asarray(pred) / np.asarray(h)
        mag = np.clip(np.log(np.abs(ratio)), -LOG_RATIO_MAX, LOG_RATIO_MAX)
    return np.where(np.isfinite(mag), mag, 0.0) + 1j * np.angle(ratio)


def residual(pred: np.ndarray, meas: SessionFrfs, mask: np.ndarray | None = None) -> np.ndarray:
    """Normalised log-magnitude and phase errors on the usable lines (or those of ``mask``, a subset):
    ``[ln|Hm/H| ; arg(Hm/H)] / sigma`` (:func:`log_ratio`)."""
    m = meas.mask if mask is None else mask
    lr = log_ratio(pred[m], meas.h[m])
    s = meas.sigma[m]
    return np.concatenate([lr.real / s, lr.imag / s])


@dataclass(frozen=True)
class Gap:
    """Model-measurement gap over a set of lines.

    ``gap_db``: the coherence-weighted RMS complex error, magnitude and phase, in dB:
    ``(20 / ln 10) sqrt(sum w |ln(H_model / H_meas)|^2 / sum w)`` (``|ln ratio|^2 = ln^2|ratio| + arg^2``:
    for small errors the relative complex error ``|dH / H|``, so a pure delay shows as a gap);
    ``floor_db``: the same average of what noise alone gives, ``|ln ratio|^2 = 2 sigma^2``. ``excess_db``:
    the part of the gap noise cannot explain, from the inverse-variance-weighted residual
    (``chi2`` over ``n`` normalised log-magnitude and phase residuals, ``info = sum 1/sigma^2``):
    ``excess_db = (20 / ln 10) sqrt(max(chi2 - floor_chi2, 0) / info)``, 0 for a model at the noise floor;
    ``floor_chi2`` is what noise alone gives, ``n`` unless the diagnosis knows better (a corrected model
    that reaches below ``n``, rig.diagnose.fit.excess_reduction).
    """

    gap_db: float
    floor_db: float
    chi2: float = 0.0
    n: int = 0
    info: float = 1.0
    floor_chi2: float | None = None

    @property
    def excess_db(self) -> float:
        floor = self.n if self.floor_chi2 is None else self.floor_chi2
        return float(20 / np.log(10) * np.sqrt(max(self.chi2 - floor, 0.0) / self.info)) if self.n else 0.0

    def to_json(self) -> dict[str, float | None]:
        """``gap_db``, ``floor_db``, ``excess_db`` and ``chi2_per_residual`` (null without residuals)."""
        return jsonable(
            {
                "gap_db": self.gap_db,
                "floor_db": self.floor_db,
                "excess_db": self.excess_db,
                "chi2_per_residual": self.chi2 / self.n if self.n else float("nan"),
            }
        )


def _gap_terms(
    pred: np.ndarray, meas: SessionFrfs, m: np.ndarray
) -> tuple[float, float, float, float, float, int]:
    w = np.where(m, meas.coherence, 0.0)
    lr = log_ratio(np.where(m, pred, 1.0), np.where(m, meas.h, 1.0))
    s = np.where(m, meas.sigma, 1.0)
    err_db = 20 / np.log(10) * np.abs(lr)
    floor_db = 20 / np.log(10) * np.sqrt(2) * s
    chi2 = float(np.sum(np.where(m, (lr.real**2 + lr.imag**2) / s**2, 0.0)))
    info = float(np.sum(np.where(m, 2 / s**2, 0.0)))
    return (
        float(np.sum(w * err_db**2)),
        float(np.sum(w * floor_db**2)),
        float(w.sum()),
        chi2,
        info,
        int(2 * m.sum()),
    )


def _combine(terms: Sequence[tuple[float, float, float, float, float, int]]) -> Gap:
    e, f, w, chi2, info, n = (sum(t[i] for t in terms) for i in range(6))
    if w <= 0:
        return Gap(float("nan"), float("nan"))
    return Gap(float(np.sqrt(e / w)), float(np.sqrt(f / w)), chi2, int(n), info)


def gap(
    pred: np.ndarray,
    meas: SessionFrfs,
    rows: Sequence[int] | None = None,
    band: tuple[float, float] | None = None,
) -> Gap:
    """:class:`Gap` over the usable lines of the FRF ``rows`` (all by default) within ``band``."""
    m = meas.mask.copy()
    if rows is not None:
        keep = np.zeros(len(meas.specs), bool)
        keep[list(rows)] = True
        m &= keep[:, None]
    if band is not None:
        m &= ((meas.f_hz >= band[0]) & (meas.f_hz <= band[1]))[None]
    return _combine([_gap_terms(pred, meas, m)])


def pooled_gap(preds: Sequence[np.ndarray], meas: Sequence[SessionFrfs]) -> Gap:
    """:class:`Gap` pooled over every FRF of every session."""
    return _combine([_gap_terms(p, m, m.mask) for p, m in zip(preds, meas, strict=True)])
