"""Benchmark: process a synthetic 10-minute session at the default rates (rig.dbc: 200 Hz sensor and
command frames, raw frames logged too) -- read, all FRFs, model comparison and modal fits, no plots.

Prints one JSON object: times, peak memory (resource.getrusage, analysis process only: the session is
generated in a child process), MB/s read, and the ratio against a baseline in the same process (the
mcap library's own StreamReader over the first 400k records of the same file, scaled to the file's
message count from its summary). Targets: <= 10 s, <= 1 GB.

Memory against session length (``--lengths 1 10 60``): each session processed as ``rig process`` does
(read, analyse, plots and exports written) in its own child process, which reports its peak RSS
(resource.getrusage) and wall time; prints per length the peak MB and seconds, and the ratio of the
longest to the shortest session's peak. Targets: 60 min within 500 MB, 10 min within 10 s with plots.

    /work/venv/bin/python scripts/bench_analysis.py [--minutes 10] [--session PATH] [--no-baseline]
    /work/venv/bin/python scripts/bench_analysis.py --lengths 1 10 60 [--session-dir /tmp]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT / "configs" / "cars" / "champcar_street.yaml"


def generate(path: Path, minutes: float) -> None:
    from rig.analysis.synth import SynthOptions, simulated_session

    options = SynthOptions(raw=True, chunk_size=1 << 20, batch=True)
    simulated_session(path, CAR, duration_s=60.0 * minutes, kind="heave", options=options)


def baseline_pass(path: Path, limit: int) -> tuple[float, int]:
    """mcap's StreamReader over the first ``limit`` records: (seconds, records)."""
    from mcap.stream_reader import StreamReader

    t0 = time.perf_counter()
    n = 0
    with path.open("rb") as fh:
        for _ in StreamReader(fh).records:
            n += 1
            if n >= limit:
                break
    return time.perf_counter() - t0, n


def session_records(path: Path) -> int:
    """Record count of the file from its summary (mcap make_reader; only the footer is read)."""
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        stats = make_reader(fh).get_summary().statistics
    return int(stats.message_count + stats.channel_count + stats.schema_count + stats.chunk_count)


def session_path(directory: Path, minutes: float) -> Path:
    """The cached synthetic session of ``minutes`` in ``directory`` (generated in a child when missing)."""
    path = directory / f"rig_bench_session_{minutes:g}min.mcap"
    if not path.exists():
        tmp = path.with_suffix(".part")
        subprocess.run(
            [sys.executable, __file__, "--generate", str(tmp), "--minutes", str(minutes)], check=True
        )
        tmp.rename(path)
    return path


def measure_process(path: Path) -> dict[str, float]:
    """Process one session as ``rig process`` does (plots and exports into a temporary directory), in
    this process: seconds per stage and this process's peak RSS (MB)."""
    import tempfile

    from rig.analysis.pipeline import ProcessOptions, analyse_session
    from rig.analysis.reader import read_session
    from rig.analysis.report import write_outputs

    opts = ProcessOptions()
    t0 = time.perf_counter()
    session = read_session(path, allow_truncated=opts.allow_truncated, allow_damaged=opts.allow_damaged)
    t_read = time.perf_counter()
    analysis = analyse_session(session, opts)
    t_analyse = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        write_outputs(analysis, out, opts)
    t_end = time.perf_counter()
    return {
        "read_s": round(t_read - t0, 3),
        "analyse_s": round(t_analyse - t_read, 3),
        "outputs_s": round(t_end - t_analyse, 3),
        "total_s": round(t_end - t0, 3),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "file_mb": round(path.stat().st_size / 1e6, 1),
    }


def memory_by_length(lengths: list[float], directory: Path) -> dict[str, object]:
    """:func:`measure_process` in a fresh child process per session length (minutes)."""
    runs = {}
    for minutes in lengths:
        path = session_path(directory, minutes)
        child = subprocess.run(
            [sys.executable, __file__, "--measure", str(path)], check=True, capture_output=True, text=True
        )
        runs[f"{minutes:g}"] = json.loads(child.stdout)
    first, last = runs[f"{lengths[0]:g}"], runs[f"{lengths[-1]:g}"]
    ten = runs.get("10")
    return {
        "bench": "analysis_memory",
        "stages": "read + analyse + plots and exports (rig process), one child process per length",
        "lengths_min": lengths,
        "runs": runs,
        "peak_mb": {k: v["peak_rss_mb"] for k, v in runs.items()},
        "seconds": {k: v["total_s"] for k, v in runs.items()},
        f"peak_ratio_{lengths[-1]:g}_over_{lengths[0]:g}_min": round(
            last["peak_rss_mb"] / first["peak_rss_mb"], 2
        ),
        "peak_ratio_60_over_10_min": (
            round(runs["60"]["peak_rss_mb"] / ten["peak_rss_mb"], 2) if ten and "60" in runs else None
        ),
        "target_60min_peak_mb": 500.0,
        "meets_60min_memory": runs["60"]["peak_rss_mb"] <= 500.0 if "60" in runs else None,
        "target_10min_s": 10.0,
        "meets_10min_time": ten["total_s"] <= 10.0 if ten else None,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--session", type=Path, default=None, help="session file (generated when missing)")
    parser.add_argument("--generate", type=Path, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--no-baseline", action="store_true")
    parser.add_argument("--baseline-records", type=int, default=400_000)
    parser.add_argument(
        "--lengths", type=float, nargs="+", default=None, help="memory against session length"
    )
    parser.add_argument("--session-dir", type=Path, default=Path("/tmp"))
    parser.add_argument("--measure", type=Path, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.generate is not None:
        generate(args.generate, args.minutes)
        return 0
    if args.measure is not None:
        print(json.dumps(measure_process(args.measure)))
        return 0
    if args.lengths:
        print(json.dumps(memory_by_length(args.lengths, args.session_dir)))
        return 0
    path = args.session or Path(f"/tmp/rig_bench_session_{args.minutes:g}min.mcap")
    generated_s = None
    if not path.exists():
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, __file__, "--generate", str(path), "--minutes", str(args.minutes)], check=True
        )
        generated_s = time.perf_counter() - t0

    from rig.analysis.pipeline import ProcessOptions, analyse_session
    from rig.analysis.reader import read_session

    t0 = time.perf_counter()
    session = read_session(path)
    t_read = time.perf_counter() - t0
    analysis = analyse_session(session, ProcessOptions(plots=False, exports=False))
    t_total = time.perf_counter() - t0
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    size_mb = path.stat().st_size / 1e6
    result = {
        "bench": "analysis",
        "session": str(path),
        "session_minutes": args.minutes,
        "session_generated_s": generated_s,
        "file_mb": round(size_mb, 2),
        "frames_decoded": session.summary().frames,
        "messages": len(session.messages),
        "read_s": round(t_read, 3),
        "analyse_s": round(t_total - t_read, 3),
        "total_s": round(t_total, 3),
        "read_mb_per_s": round(size_mb / t_read, 1),
        "peak_rss_mb": round(peak_mb, 1),
        "frfs": len(analysis.specs),
        "circle_fits": sum(len(v) for v in analysis.summary.circle_fits.values()),
        "decay_fits": sum(len(v) for v in analysis.summary.decay_fits.values()),
        "target_total_s": 10.0,
        "target_peak_mb": 1024.0,
        "meets_time": t_total <= 10.0,
        "meets_memory": peak_mb <= 1024.0,
    }
    if not args.no_baseline:
        t_base, n_base = baseline_pass(path, args.baseline_records)
        records = session_records(path)
        est = t_base / n_base * records
        result.update(
            baseline=f"mcap StreamReader, first {n_base} records, scaled to all {records}",
            baseline_s_estimated=round(est, 2),
            read_speedup_vs_baseline=round(est / t_read, 2),
        )
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
