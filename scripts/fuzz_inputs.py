"""Bounded fuzz of what users hand to rig: car YAML, candump and ASC logs, MCAP session files.

Each target draws inputs with hypothesis from a good file (written by that format's own writer: PyYAML,
python-can's loggers, the session writer) and checks two properties:

* no traceback: only a :class:`rig.errors.RigError` may escape, and its message is one line;
* no silent wrong success: a car either gets exit 2 with one ``rig: error:`` line or JSON without NaN;
  every line of a log that was left as written yields its frame; a mutated session file either reads
  the same data as the original or says it is truncated or damaged, and ``rig recover`` of it writes a
  file mcap's reader opens with a summary.

``tests/test_fuzz_inputs.py`` runs each target for a few examples; this script runs them for a time::

    python scripts/fuzz_inputs.py --seconds 30 [--target car_yaml candump asc mcap]

and prints one JSON object: per target the examples run, the outcomes counted and the failures (each
with the input that failed, at most five).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import io
import json
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
import yaml
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from rig.analysis.reader import Session, read_session
from rig.analysis.synth import SynthOptions, write_session
from rig.cli import main
from rig.core.protocol import ROLES
from rig.daq.recover import recover
from rig.errors import RigError
from rig.io.frames import Warnings, iter_frames

ROOT = Path(__file__).resolve().parents[1]
CARS = (
    ROOT / "configs" / "cars" / "champcar_street.yaml",
    ROOT / "configs" / "cars" / "examples" / "fsae_hidden_heave_spring.yaml",  # with extra elements
)
RIDE = ("mass", "geometry", "corners", "arb", "actuators", "sensors", "elements", "truth")
N_FRAMES = 120


class FuzzFailure(AssertionError):
    """A property did not hold for one input."""


def _one_line(err: RigError) -> str:
    text = str(err)
    if "\n" in text or not text:
        raise FuzzFailure(f"RigError not one line: {text!r}")
    return "refused"


# ---- car YAML ------------------------------------------------------------------------------------


def _leaves(obj: object, path: tuple = ()) -> list[tuple]:
    if isinstance(obj, dict):
        return [p for k, v in obj.items() for p in _leaves(v, (*path, k))]
    if isinstance(obj, list):
        return [p for i, v in enumerate(obj) for p in _leaves(v, (*path, i))]
    if isinstance(obj, int | float) and not isinstance(obj, bool):
        return [path]
    return []


_BASE_CARS = [yaml.safe_load(car.read_text()) for car in CARS]
@dataclass(frozen=True)
class Scale:
    """An edit that multiplies the value at its key by ``10 ** decades`` (stays in type, explores the
    magnitudes the bounds let through)."""

    decades: float


_VALUES = st.one_of(
    st.builds(Scale, st.floats(min_value=-12, max_value=12)),
    st.builds(Scale, st.floats(min_value=-2, max_value=2)),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e300, -1e300, 1e-300, -1e-300, 0.0, -1.0, 1e-9, 1e9, 1e12]),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.text(max_size=5),
    st.none(),
    st.lists(st.floats(), max_size=2),
)
CAR_EDITS = st.sampled_from(range(len(CARS))).flatmap(
    lambda i: st.tuples(
        st.just(i),
        st.lists(
            st.tuples(st.sampled_from([p for p in _leaves(_BASE_CARS[i]) if p[0] in RIDE]), _VALUES),
            min_size=1,
            max_size=4,
        ),
    )
)
"""(index into :data:`CARS`, [(key path, new value)])."""


def check_car_yaml(drawn: tuple[int, list[tuple[tuple, object]]], work: Path) -> str:
    """``rig modes --json`` and ``rig frf --json`` of car ``drawn[0]`` with the edits ``drawn[1]``: exit 0
    with JSON without NaN whose frequencies are finite and positive, or exit 2 with one ``rig: error:``
    line."""
    index, edits = drawn
    car = copy.deepcopy(_BASE_CARS[index])
    for path, value in edits:
        node = car
        for k in path[:-1]:
            node = node[k]
        if isinstance(value, Scale):
            with contextlib.suppress(TypeError, ValueError, OverflowError):  # an earlier edit's non-number
                node[path[-1]] = float(node[path[-1]]) * 10**value.decades
        else:
            node[path[-1]] = value
    bad = work / "car.yaml"
    bad.write_text(yaml.safe_dump(car))
    outcome = ""
    for argv in (["modes", str(bad), "--json"],
                 ["frf", str(bad), "--input", "heave", "--output", "z_s", "--json", "--n", "8"]):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(argv)
            except SystemExit as exit_:
                rc = exit_.code
            except Exception as exc:
                raise FuzzFailure(f"{argv[0]}: traceback {type(exc).__name__}: {exc}") from exc
        if rc == 2:
            lines = err.getvalue().strip().splitlines()
            if len(lines) != 1 or not lines[0].startswith("rig: error: "):
                raise FuzzFailure(f"{argv[0]}: exit 2 without one error line: {err.getvalue()!r}")
            return "refused"
        if rc != 0:
            raise FuzzFailure(f"{argv[0]}: exit {rc}: {err.getvalue()!r}")

        data = json.loads(out.getvalue(), parse_constant=_refuse_constant)
        if argv[0] == "modes":
            fn = [m.get("fn_hz") for m in data["modes"]]
            if not fn or not all(isinstance(f, float) and np.isfinite(f) and f > 0 for f in fn):
                raise FuzzFailure(f"modes: natural frequencies (fn_hz, the poles' |lambda|/2pi) {fn}")
        outcome = "ok"
    return outcome


def _refuse_constant(name: str) -> None:
    raise FuzzFailure(f"{name} in JSON output")


# ---- candump and ASC --------------------------------------------------------------------------------


def _good_frames() -> list[can.Message]:
    return [
        can.Message(
            timestamp=1_700_000_000.0 + 0.001 * i,
            arbitration_id=0x100 + i % 5,
            is_extended_id=i % 7 == 0,
            data=bytes((3 * i + k) % 256 for k in range(i % 9)),
        )
        for i in range(N_FRAMES)
    ]


def _written(suffix: str) -> tuple[str, Counter]:
    """The text of the good log (python-can's writer) and its frames as python-can's reader reads them."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"good{suffix}"
        with can.Logger(str(path)) as log:
            for f in _good_frames():
                log.on_message_received(f)
        frames = Counter(_frame_key(m) for m in can.LogReader(path))
        if sum(frames.values()) != N_FRAMES:
            raise RuntimeError(f"python-can read {sum(frames.values())} of {N_FRAMES} frames back")
        return path.read_text(), frames


@dataclass(frozen=True)
class LineEdit:
    """One change to a text log: ``kind`` flip (xor a bit of one character), cut (end the file at a
    character), insert (a line of text before line ``where``), dup (repeat line ``where``), drop."""

    kind: str
    where: int
    value: int = 0
    text: str = ""


LINE_EDITS = st.lists(
    st.builds(
        LineEdit,
        kind=st.sampled_from(["flip", "cut", "insert", "dup", "drop"]),
        where=st.integers(min_value=0, max_value=10**6),
        value=st.integers(min_value=0, max_value=6),
        text=st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=60),
    ),
    min_size=1,
    max_size=3,
)


def _edit_text(text: str, edits: list[LineEdit]) -> str:
    for e in edits:
        if e.kind in ("flip", "cut"):
            i = e.where % max(1, len(text))
            if e.kind == "cut":
                text = text[:i]
            elif text:
                text = text[:i] + chr((ord(text[i]) ^ (1 << e.value)) & 0x7F) + text[i + 1 :]
            continue
        lines = text.split("\n")
        i = e.where % max(1, len(lines))
        if e.kind == "insert":
            lines.insert(i, e.text)
        elif e.kind == "dup":
            lines.insert(i, lines[i])
        elif e.kind == "drop":
            del lines[i]
        text = "\n".join(lines)
    return text


def _frame_key(m: can.Message) -> tuple:
    return (round(m.timestamp, 4), m.arbitration_id, m.is_extended_id, bytes(m.data))


def check_log(suffix: str, good: tuple[str, Counter], edits: list[LineEdit], work: Path) -> str:
    """Read the edited log with :func:`rig.io.frames.iter_frames`: a one-line RigError, or every frame
    line left as written (and followed by a newline) yields its original frame."""
    good_text, original_frames = good
    text = _edit_text(good_text, edits)
    path = work / f"log{suffix}"
    path.write_text(text)
    originals = set(good_text.split("\n"))
    warnings = Warnings()
    try:
        frames = [m for _w, m in iter_frames(path, warnings)]
    except RigError as err:
        return _one_line(err)
    except Exception as exc:
        raise FuzzFailure(f"{suffix}: traceback {type(exc).__name__}: {exc}") from exc
    got = Counter(_frame_key(m) for m in frames)
    kept = {line for line in text.split("\n")[:-1] if line in originals and _frame_line(suffix, line)}
    matched = sum((got & original_frames).values())
    if matched < len(kept) - _header_shift(suffix, good_text, text):
        raise FuzzFailure(f"{suffix}: {len(kept)} frame lines kept as written, only {matched} frames read")
    return "warned" if warnings.counts else "ok"


def _frame_line(suffix: str, line: str) -> bool:
    if suffix == ".log":
        return line.startswith("(")
    words = line.split()
    return len(words) > 4 and words[1].isdigit() and ("Rx" in words or "Tx" in words)


def _header_shift(suffix: str, good: str, text: str) -> int:
    """Frame lines an edited ASC header may hide: python-can's header reader takes the first line that
    is not a header line with it (the edited header line's place)."""
    if suffix != ".asc":
        return 0
    head = good.split("\n")[:4]
    return 0 if text.split("\n")[:4] == head else 1


# ---- MCAP ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ByteEdit:
    """One change to a binary file: ``flip`` bit ``bit`` of byte ``where`` (modulo the size), or
    ``cut`` the file at ``where``."""

    kind: str
    where: int
    bit: int = 0


BYTE_EDITS = st.lists(
    st.builds(ByteEdit, kind=st.sampled_from(["flip", "flip", "flip", "cut"]),
              where=st.integers(min_value=0, max_value=10**9), bit=st.integers(min_value=0, max_value=7)),
    min_size=1,
    max_size=3,
)


def good_session(path: Path) -> Path:
    """A small session file (200 Hz, 1.5 s, raw frames, 8 KiB chunks) by the one session writer."""
    n, dt = 300, 0.005
    t = np.arange(n) * dt
    roles = sorted(set(ROLES.values()))
    signals = {role: 0.01 * np.sin(2 * np.pi * (1 + i % 7) * t) for i, role in enumerate(roles)}
    write_session(path, signals, attachments={"car.yaml": b"name: x\n"},
                  options=SynthOptions(raw=True, chunk_size=8192))
    return path


def _same(a: Session, b: Session) -> bool:
    return (
        a.messages == b.messages
        and a.metadata == b.metadata
        and a.attachments == b.attachments
        and a.channels.keys() == b.channels.keys()
        and all(np.array_equal(a.channels[r].values, b.channels[r].values) for r in a.channels)
    )


def check_mcap(
    good: Path, reference: Session, raw_frames: set[tuple], edits: list[ByteEdit], work: Path
) -> str:
    """The edited session either reads the same data as ``good`` or is reported truncated or damaged (or
    refused with one line); its ``/can/raw`` frames (what ``rig replay`` sends) are frames of ``good``;
    ``rig recover`` of it gives a one-line RigError or a complete file."""
    data = bytearray(good.read_bytes())
    for e in edits:
        if not data:
            break
        i = e.where % len(data)
        if e.kind == "cut":
            del data[i:]
        else:
            data[i] ^= 1 << e.bit
    path = work / "edited.mcap"
    path.write_bytes(bytes(data))
    try:
        session = read_session(path, allow_truncated=True)
    except RigError as err:
        outcome = _one_line(err)
    except Exception as exc:
        raise FuzzFailure(f"read_session: traceback {type(exc).__name__}: {exc}") from exc
    else:
        if session.truncated or session.damage:
            outcome = "damaged" if session.damage else "truncated"
        elif _same(session, reference):
            outcome = "same"
        else:
            raise FuzzFailure("read_session: different data without a word of truncation or damage")
    try:
        frames = [m for _w, m in iter_frames(path, Warnings())]
    except RigError as err:
        _one_line(err)
    except Exception as exc:
        raise FuzzFailure(f"iter_frames: traceback {type(exc).__name__}: {exc}") from exc
    else:
        foreign = [m for m in frames if _frame_key(m) not in raw_frames]
        if foreign:
            raise FuzzFailure(f"iter_frames: {len(foreign)} frames the session never held: {foreign[0]}")
    out = work / "recovered.mcap"
    try:
        recover(path, out)
    except RigError as err:
        _one_line(err)
    except Exception as exc:
        raise FuzzFailure(f"recover: traceback {type(exc).__name__}: {exc}") from exc
    else:
        from mcap.reader import make_reader

        with out.open("rb") as f:
            if make_reader(f).get_summary() is None:
                raise FuzzFailure("recover: output has no summary")
    return outcome


# ---- running -----------------------------------------------------------------------------------------


def targets(work: Path) -> dict[str, tuple[st.SearchStrategy, Callable[[object], str]]]:
    """Target name -> (strategy, check of one drawn input returning its outcome)."""
    good = good_session(work / "good.mcap")
    reference = read_session(good)
    raw_frames = {_frame_key(m) for _w, m in iter_frames(good, Warnings())}
    candump, asc = _written(".log"), _written(".asc")
    return {
        "car_yaml": (CAR_EDITS, lambda edits: check_car_yaml(edits, work)),
        "candump": (LINE_EDITS, lambda edits: check_log(".log", candump, edits, work)),
        "asc": (LINE_EDITS, lambda edits: check_log(".asc", asc, edits, work)),
        "mcap": (BYTE_EDITS, lambda edits: check_mcap(good, reference, raw_frames, edits, work)),
    }


def run(name: str, strategy: st.SearchStrategy, check: Callable[[object], str], seconds: float) -> dict:
    """Draw inputs for ``seconds`` (batches of 25 examples, a new seed each), counting outcomes."""
    outcomes: Counter[str] = Counter()
    failures: list[str] = []
    end = time.monotonic() + seconds
    batch = 0
    while time.monotonic() < end:
        batch += 1

        @seed(batch)
        @settings(max_examples=25, deadline=None, database=None, derandomize=False,
                  suppress_health_check=list(HealthCheck))
        @given(strategy)
        def one(value: object) -> None:
            if time.monotonic() >= end:
                return
            try:
                outcomes[check(value)] += 1
            except FuzzFailure as err:
                outcomes["failure"] += 1
                if len(failures) < 5:
                    failures.append(f"{err} <- {value!r}"[:500])

        one()
    return {
        "examples": sum(outcomes.values()),
        "outcomes": dict(sorted(outcomes.items())),
        "failures": failures,
    }


def main_(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="time per target (default 10 s)")
    parser.add_argument("--target", nargs="+", default=None, help="car_yaml candump asc mcap (default all)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        table = targets(Path(tmp))
        names = args.target or list(table)
        unknown = [n for n in names if n not in table]
        if unknown:
            parser.error(f"unknown targets {unknown}; valid: {', '.join(table)}")
        report = {n: run(n, *table[n], args.seconds) for n in names}
    print(json.dumps({"seconds_per_target": args.seconds, "targets": report}, indent=1))
    return 1 if any(r["failures"] for r in report.values()) else 0


if __name__ == "__main__":
    sys.exit(main_())
