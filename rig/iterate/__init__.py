"""Drive-file iteration (``rig iterate``): make the rig reproduce what the car saw on track.

* :mod:`rig.iterate.target`: the target responses, read by role from a session or an imported log;
* :mod:`rig.iterate.runner`: one drive through the normal session path (or the same physics in
  process), responses aligned to the drive's time grid;
* :mod:`rig.iterate.twr`: time-waveform replication (MIMO FRF, Tikhonov inverse, update);
* :mod:`rig.iterate.psd`: third-octave PSD matching (seed 002's input choice, automated);
* :mod:`rig.iterate.report`: options, metrics, convergence table, plots, summary;
* :mod:`rig.iterate.core`: the loop (:func:`run_iterate`).
"""

from rig.iterate.core import run_iterate
from rig.iterate.report import IterateOptions, IterateResult, IterationRecord
from rig.iterate.runner import Drive, InProcessRunner, Response, SessionRunner, write_drive
from rig.iterate.target import Target, load_target, parse_channels

__all__ = [
    "Drive",
    "InProcessRunner",
    "IterateOptions",
    "IterateResult",
    "IterationRecord",
    "Response",
    "SessionRunner",
    "Target",
    "load_target",
    "parse_channels",
    "run_iterate",
    "write_drive",
]
