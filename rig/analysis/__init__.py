"""Offline analysis of rig sessions: FRFs (seed 002), model comparison, modal identification (seed 000).

Modules: :mod:`~rig.analysis.reader` (MCAP session -> role-keyed uniform signals), :mod:`~rig.analysis.frf`
(H1/H2/coherence, seed 002 transforms), :mod:`~rig.analysis.modal_id` (circle fit, half-power, decay fit),
:mod:`~rig.analysis.compare` (model FRFs on the session's axes, gap metric), :mod:`~rig.analysis.pipeline`
(:func:`~rig.analysis.pipeline.analyse_session`), :mod:`~rig.analysis.results` (the typed results and their
JSON), :mod:`~rig.analysis.report` (plots, report, summary.json,
:func:`~rig.analysis.report.process_session`), :mod:`~rig.analysis.export` (CSV, UFF58) and
:mod:`~rig.analysis.synth` (synthetic sessions for tests and benchmarks). Import the submodules directly;
nothing heavy is imported here.
"""
