"""The nominal car's analytic FRFs on a session's axes, and the one gap metric per FRF.

Model FRF for a measured excitation: a session's H1 of output y against the reference input r
is, for a linear system driven by several inputs u_c, ``H1_y = sum_c H_{y,c} G_{r c} / G_{r r}``
(the FRF of each input relative to the reference weights the model's single-input FRFs). For a
heave test all weights are 1 and this is the model's ``heave`` FRF (seed 002 eqs 17-18); for a
pitch, roll, single-corner or aero test it is the matching combination, with no assumption about
the test plan. Wheelpan inputs carry their velocity (``FL`` .. ``RR`` inputs of rig.model.frf).

Gap metric (reused by the discrepancy workflow): the coherence-weighted RMS error of the
log magnitude over the analysis band, in dB,

    gap_db = sqrt( sum_k w_k (20 log10|H_meas(f_k)| - 20 log10|H_model(f_k)|)^2 / sum_k w_k ),

with ``w_k = coherence(f_k)`` on lines with ``f_min <= f_k <= f_max`` and ``coherence >=
coherence_min`` (else 0). 0 dB is a perfect match; 1 dB is about 12 % magnitude error. NaN when
no line qualifies.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from rig.analysis.frf import FrfSpec, convert_order
from rig.model.frf import NAMED_INPUTS
from rig.model.frf import frf as model_frf
from rig.model.model import Model

CORNER_INPUTS = {"fl": "FL", "fr": "FR", "rl": "RL", "rr": "RR"}


def gap_db(
    f_hz: np.ndarray,
    h_meas: np.ndarray,
    h_model: np.ndarray,
    coherence: np.ndarray,
    *,
    band_hz: tuple[float, float],
    coherence_min: float,
) -> float:
    """Coherence-weighted RMS log-magnitude error over the band (module docstring), dB."""
    f_hz = np.asarray(f_hz, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        err = 20 * np.log10(np.abs(h_meas)) - 20 * np.log10(np.abs(h_model))
    w = np.where(
        (f_hz >= band_hz[0]) & (f_hz <= band_hz[1]) & (coherence >= coherence_min) & np.isfinite(err),
        coherence,
        0.0,
    )
    if w.sum() <= 0:
        return float("nan")
    return float(np.sqrt(np.sum(w * np.where(w > 0, err, 0.0) ** 2) / w.sum()))


def model_frfs(
    model: Model,
    f_hz: np.ndarray,
    specs: Sequence[FrfSpec],
    weights: Mapping[str, np.ndarray],
    *,
    input_order: int = 0,
) -> dict[str, np.ndarray]:
    """Model FRFs ``name -> (freq,)`` in each spec's shown kind, for the measured excitation.

    ``weights``: model input (``FL`` .. ``RR`` wheelpans, ``f_<actuator>``, or a named combination
    ``heave``/``pitch``/``roll`` of rig.model.frf) -> ``G_rc / G_rr`` on ``f_hz`` (complex,
    ``(freq,)``; 1 for a multi-input partial or equivalent-input FRF); ``input_order``: order of
    the reference input (0 for a wheelpan position or a force).
    """
    inputs = [name for name in weights if name in NAMED_INPUTS or name in model.input_names]
    outputs = [s.model_output for s in specs if s.model_output in model.output_names]
    if not inputs or not outputs:
        return {}
    h = model_frf(model, np.asarray(f_hz, dtype=float), inputs=inputs, outputs=outputs)  # (out, in, freq)
    w = np.stack([np.asarray(weights[name]) for name in inputs])  # (in, freq)
    eff = np.einsum("oif,if->of", h, w)
    out = {}
    for spec in specs:
        if spec.model_output not in outputs:
            continue
        row = eff[outputs.index(spec.model_output)]
        out[spec.name] = convert_order(
            row,
            f_hz,
            output_shift=spec.shown_output_order - spec.model_order,
            input_shift=spec.shown_input_order - input_order,
        )
    return out
