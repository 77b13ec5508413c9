"""Typed results of the session analysis and their JSON (``summary.json`` of ``rig process``).

Every result is a frozen dataclass with ``to_json()``: a JSON-safe mapping (rig.core.results: NaN and inf
-> null, numpy scalars -> Python numbers, complex -> ``[re, im]``, tuples -> lists) holding exactly the keys
and nesting ``summary.json`` has always had; most are :class:`rig.core.results.JsonFields`.

Layout of :class:`AnalysisSummary` (summary.json)::

    session        ReadSummary      what was read of the MCAP (rig.analysis.reader.Session.summary)
    car, reference_input, input_quantity, fs_hz
    frf            FrfSettings      Welch blocks, averages, band, coherence threshold
    estimator                       "h1" | "mimo_h1" (FRF path only)
    frfs           name -> FrfSummary
    mimo           MimoSummary      multi-input estimate and its partial FRFs (when taken)
    modal_table    [ModalRow]       seed 000 table (FRF path or output-only path)
    circle_fits, half_power, decay_fits   name -> [CircleFit | PeakPick | DecayFit] (rig.analysis.modal_id)
    output_only    OutputOnlyResult blows, ERA poles, road events (rig.analysis.output_only)
    theory_modes   [TheoryMode]
    notes          [str]
    files          OutputFiles      what rig process wrote (rig.analysis.report.write_outputs)

This module imports numpy only, so the other analysis modules (and rig.session) can build on it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rig.core.results import JsonFields, jsonable

if TYPE_CHECKING:
    from rig.analysis.modal_id import CircleFit, DecayFit, PeakPick
    from rig.analysis.output_only import OutputOnlyResult
    from rig.analysis.reader import MessageReport
    from rig.model.modal import Mode


@dataclass(frozen=True, kw_only=True)
class ReadSummary(JsonFields):
    """What was read of one session file and what is missing (rig.analysis.reader.Session.summary).

    ``messages``: per decoded message, its frames, losses and time span; ``frames``/``lost``: their
    sums; ``logger_lost``: frames the logger itself counted lost over the same messages (None without
    its statistics record); ``duration_s``: from the earliest message start to the latest end;
    ``damage``: one line per damaged chunk or data section (CRC mismatch), its data left out."""

    path: str
    file_bytes: int
    bytes_read: int
    truncated: bool
    read_error: str
    roles: tuple[str, ...]
    messages: Mapping[str, MessageReport]
    frames: int
    lost: int
    logger_lost: int | None
    duration_s: float
    metadata: Mapping[str, str]
    attachments: tuple[str, ...]
    damage: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        """The fields, each message as its report's fields."""
        out = super().to_json()
        out["messages"] = {n: jsonable(dataclasses.asdict(m)) for n, m in self.messages.items()}
        return out


@dataclass(frozen=True, kw_only=True)
class FrfSettings(JsonFields):
    """How the FRFs were estimated: Welch block length ``nperseg`` (samples), ``n_averages`` blocks,
    line spacing ``df_hz``, block ``overlap`` fraction, ``window`` name, analysis ``band_hz`` and the
    ``coherence_min`` a line needs to be trusted, the ``driven_band_hz`` the input drove and its
    ``driven_band_source`` (``plan``, ``input_psd`` or ``analysis_band``: rig.analysis.band). An
    output-only analysis has no FRF: ``nperseg`` and ``n_averages`` 0, ``df_hz`` NaN, ``overlap`` and
    ``window`` None, and no ``coherence_min`` or driven band (None, left out of the JSON)."""

    OPTIONAL = ("coherence_min", "driven_band_hz", "driven_band_source")

    nperseg: int
    n_averages: int
    df_hz: float
    overlap: float | None
    window: str | None
    band_hz: tuple[float, float]
    coherence_min: float | None = None
    driven_band_hz: tuple[float, float] | None = None
    driven_band_source: str | None = None


@dataclass(frozen=True, kw_only=True)
class FrfSummary(JsonFields):
    """One shown FRF: the largest interior peak ``peak_f_hz`` (Hz) and ``peak_magnitude`` (in ``unit``)
    on the trusted lines of the driven band (FrfSettings.driven_band_hz), NaN when it has none or when
    the FRF is not ``coherent`` (fewer than rig.analysis.band.COHERENT_FRACTION of its
    ``lines_driven`` trusted: ``lines_trusted_driven``); the gap to the nominal model ``gap_db``
    (rig.analysis.compare, NaN without a model), the mean coherence in the analysis band and the number
    of trusted lines there (coherence >= ``coherence_min``, finite). ``label`` is None for a partial FRF
    of a multi-input estimate (its JSON then has no ``label``)."""

    OPTIONAL = ("label",)

    label: str | None
    unit: str
    peak_f_hz: float
    peak_magnitude: float
    gap_db: float
    coherence_mean_in_band: float
    lines_trusted: int
    lines_driven: int
    lines_trusted_driven: int
    coherent: bool


@dataclass(frozen=True, kw_only=True)
class MimoSummary(JsonFields):
    """The multi-input H1 estimate (rig.analysis.pipeline, Bendat & Piersol): the selected ``inputs``
    (roles), the ``dependent_inputs`` expressed through them (role -> median multiple coherence in
    band), the ``equivalent_inputs`` (heave/pitch/roll -> weight per selected input), the lowest pair
    median ordinary coherence of the wheelpans, the condition-number limit ``cond_max``, band lines
    and those excluded by it, the median condition number in band, and ``partial_frfs`` (FRF name ->
    input role -> :class:`FrfSummary` of the FRF against that input with the others held still)."""

    estimator: str = "mimo_h1"
    inputs: tuple[str, ...]
    dependent_inputs: Mapping[str, float]
    equivalent_inputs: Mapping[str, tuple[float, ...]]
    input_pair_coherence_median_min: float
    cond_max: float
    lines_in_band: int
    lines_excluded: int
    condition_median_in_band: float
    partial_frfs: Mapping[str, Mapping[str, FrfSummary]] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True, kw_only=True)
class ModalRow:
    """One row of seed 000's modal table: a mode, its theoretical natural frequency (the model pole
    ``|lambda| / 2 pi``, Hz), the undamped ``K phi = w^2 M phi`` frequency and the model's damping ratio
    (None without a model mode), how and from what it was measured, the measured frequencies and damping
    ratios (one entry per fit; 1-sigma ``zeta_std``) and whether the measurement is to be trusted.

    The FRF path (rig.analysis.pipeline.modal_table) adds ``match_band_hz`` (the band a fit must lie in
    to be the mode's measurement; None without a model pole) and ``extra_peaks_hz`` (the FRF's other
    fits). The output-only path (rig.analysis.output_only) adds ``fn_std_hz`` (1-sigma of each measured
    fn) and ``note`` (what the numbers are). A row is an output-only row when it has a ``note``; its
    JSON holds the keys of its own path only. ``overdamped``: the model mode has two real poles (its
    ``zeta_theory`` >= 1 is a pseudo damping ratio; no resonance, nothing measured)."""

    mode: str
    fn_theory_hz: float | None
    fn_undamped_hz: float | None
    zeta_theory: float | None
    method: str
    source: str
    fn_measured_hz: tuple[float, ...]
    zeta: tuple[float, ...]
    zeta_std: tuple[float, ...]
    reliable: bool
    unreliable_reasons: tuple[str, ...]
    match_band_hz: tuple[float, float] | None = None
    extra_peaks_hz: tuple[float, ...] = ()
    fn_std_hz: tuple[float, ...] = ()
    note: str | None = None
    overdamped: bool = False

    @classmethod
    def of(
        cls,
        mode: str,
        theory: Mode | None,
        fits: Sequence[Any],
        *,
        method: str,
        source: str,
        reasons: Sequence[str],
        **path_fields: Any,
    ) -> ModalRow:
        """The row of ``mode`` measured by ``fits`` (circle, decay or ERA fits: ``fn_hz``, ``zeta``,
        ``zeta_std``) against the model mode ``theory`` (None: no model); reliable when there is a fit
        and no reason against it. ``path_fields``: the fields of the row's path (class docstring)."""
        return cls(
            mode=mode,
            fn_theory_hz=theory.wn_hz if theory else None,
            fn_undamped_hz=theory.fn_hz if theory else None,
            zeta_theory=theory.zeta if theory else None,
            method=method,
            source=source,
            fn_measured_hz=tuple(x.fn_hz for x in fits),
            zeta=tuple(x.zeta for x in fits),
            zeta_std=tuple(x.zeta_std for x in fits),
            reliable=bool(fits) and not reasons,
            unreliable_reasons=tuple(reasons),
            overdamped=bool(theory and theory.overdamped),
            **path_fields,
        )

    def to_json(self) -> dict[str, Any]:
        """The row as summary.json lists it (class docstring: the keys of its path)."""
        head = {
            "mode": self.mode,
            "fn_theory_hz": self.fn_theory_hz,
            "fn_undamped_hz": self.fn_undamped_hz,
            "zeta_theory": self.zeta_theory,
            "overdamped": self.overdamped,
            "method": self.method,
            "source": self.source,
        }
        if self.note is None:
            body = {
                "match_band_hz": self.match_band_hz,
                "fn_measured_hz": self.fn_measured_hz,
                "zeta": self.zeta,
                "zeta_std": self.zeta_std,
                "extra_peaks_hz": self.extra_peaks_hz,
            }
        else:
            body = {
                "fn_measured_hz": self.fn_measured_hz,
                "fn_std_hz": self.fn_std_hz,
                "zeta": self.zeta,
                "zeta_std": self.zeta_std,
                "note": self.note,
            }
        tail = {"reliable": self.reliable, "unreliable_reasons": self.unreliable_reasons}
        return jsonable({**head, **body, **tail})


@dataclass(frozen=True, kw_only=True)
class TheoryMode(JsonFields):
    """A nominal-model mode as summary.json lists it, under ``rig modes --json``'s names: ``fn_hz`` the
    pole's ``|lambda| / 2 pi``, ``fn_undamped_hz`` the undamped natural frequency, ``fd_hz`` the damped
    one, ``zeta`` the damping ratio, ``overdamped`` two real poles (``zeta`` >= 1, no resonance)."""

    name: str
    fn_hz: float
    fn_undamped_hz: float
    fd_hz: float
    zeta: float
    overdamped: bool

    @classmethod
    def of(cls, mode: Mode) -> TheoryMode:
        """From a rig.model.modal mode (its ``wn_hz`` is the pole's natural frequency)."""
        return cls(
            name=mode.name,
            fn_hz=mode.wn_hz,
            fn_undamped_hz=mode.fn_hz,
            fd_hz=mode.fd_hz,
            zeta=mode.zeta,
            overdamped=mode.overdamped,
        )


@dataclass(frozen=True, kw_only=True)
class OutputFiles(JsonFields):
    """What ``rig process`` wrote into its output directory (names relative to it): the summary and
    the report (Markdown, and HTML with the plots embedded), the FRF exports (None when not written: left
    out of the JSON) and the plots."""

    OPTIONAL = ("csv", "uff58")

    summary: str = "summary.json"
    report: str = "report.md"
    report_html: str = "report.html"
    csv: str | None = None
    uff58: str | None = None
    plots: tuple[str, ...] = ()


@dataclass(frozen=True, kw_only=True)
class AnalysisSummary(JsonFields):
    """Everything summary.json holds of one session analysis (module docstring), fields in the file's
    order.

    FRF path: ``estimator`` ``h1`` or ``mimo_h1`` (then ``mimo``). Output-only path (a car log without
    inputs): ``reference_input``, ``fs_hz`` and ``estimator`` None, ``output_only`` set. ``files`` is set
    once the outputs are written. ``estimator``, ``mimo``, ``output_only`` and ``files`` are left out of
    the JSON when None."""

    OPTIONAL = ("estimator", "mimo", "output_only", "files")

    session: ReadSummary
    car: str | None
    reference_input: str | None
    input_quantity: str
    fs_hz: float | None
    frf: FrfSettings
    estimator: str | None
    frfs: Mapping[str, FrfSummary]
    mimo: MimoSummary | None = None
    modal_table: tuple[ModalRow, ...]
    circle_fits: Mapping[str, tuple[CircleFit, ...]]
    half_power: Mapping[str, tuple[PeakPick, ...]]
    decay_fits: Mapping[str, tuple[DecayFit, ...]]
    output_only: OutputOnlyResult | None = None
    theory_modes: tuple[TheoryMode, ...]
    notes: tuple[str, ...]
    files: OutputFiles | None = None
