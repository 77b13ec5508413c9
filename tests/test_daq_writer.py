"""The one session writer (rig.daq.writer.SessionWriter): the rig/daq/format.py layout record by record,
the raw-frame JSON, the one-line error for a file that cannot be created, and the flush-every-interval
crash safety."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader

from rig.analysis.reader import read_session
from rig.daq import format as fmt
from rig.daq.writer import DecodedChannel, SessionWriter, raw_frame_json, session_metadata, values_json
from rig.errors import SessionReadError

LOAD = DecodedChannel("CarLoadF", {"LoadFL": "N", "SampleIdx": ""}, frame_id=0x207, cycle_time_ms=5.0)
IMPORTED = DecodedChannel(
    "CarDamperF", {"DamperFL": "m", "SampleIdx": ""}, cycle_time_ms=2.5, source="rig import"
)
T0_NS = 1_800_000_000 * 10**9


def _write(path: Path, **kw) -> Path:
    meta = session_metadata(
        car_name="x", plan_name="p", dbc_name="rig.dbc", physics_dt_s=0.001, start_ns=T0_NS
    )
    with SessionWriter(
        path,
        channels=[LOAD, IMPORTED],
        metadata=meta,
        attachments={"car.yaml": b"name: x\n", "rig.dbc": b"VERSION \"\"\n"},
        attach_time_ns=T0_NS,
        **kw,
    ) as writer:
        for i in range(400):
            t = T0_NS + i * 5_000_000
            load = json.dumps({"LoadFL": 2000.0 + i, "SampleIdx": i}).encode()
            damper = json.dumps({"DamperFL": 1e-3, "SampleIdx": i}).encode()
            writer.write(t, raw=raw_frame_json(0x207, bytes([i % 256]) * 8), message="CarLoadF", values=load)
            writer.write(t, message="CarDamperF", values=damper)
        writer.close({"messages": {"CarLoadF": {"frames": 400, "lost": 0, "corrupt": 0}}, "unknown": {}})
    return path


def test_layout_record_by_record(tmp_path: Path) -> None:
    path = _write(tmp_path / "s.mcap")
    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {ch.topic: ch for ch in summary.channels.values()}
        schemas = {s.id: s for s in summary.schemas.values()}
        assert set(topics) == {fmt.TOPIC_RAW, "/can/CarLoadF", "/can/CarDamperF"}
        assert topics["/can/CarLoadF"].metadata == {"frame_id": "0x207", "cycle_time_ms": "5.0"}
        assert topics["/can/CarDamperF"].metadata == {
            "frame_id": "", "cycle_time_ms": "2.5", "source": "rig import"
        }
        raw_schema = schemas[topics[fmt.TOPIC_RAW].schema_id]
        assert (raw_schema.name, raw_schema.encoding) == ("rig.CanFrame", "jsonschema")
        assert json.loads(raw_schema.data) == fmt.RAW_FRAME_SCHEMA
        load_schema = json.loads(schemas[topics["/can/CarLoadF"].schema_id].data)
        # the unit a field of its own (and a description for readers that show only those)
        assert load_schema["properties"]["LoadFL"] == {"type": "number", "unit": "N", "description": "N"}
        by_topic: dict[str, list] = {}
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic.setdefault(channel.topic, []).append(message)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a for a in reader.iter_attachments()}
    raw, load = by_topic[fmt.TOPIC_RAW], by_topic["/can/CarLoadF"]
    assert len(raw) == len(load) == len(by_topic["/can/CarDamperF"]) == 400
    # one frame, one sequence number, on its raw and decoded records; publish time = log time
    assert [m.sequence for m in raw] == [m.sequence for m in load] == list(range(1, 800, 2))
    assert all(r.log_time == d.log_time == d.publish_time for r, d in zip(raw, load, strict=True))
    data = base64.b64encode(bytes([3]) * 8).decode()
    assert json.loads(raw[3].data) == {"id": 0x207, "extended": False, "fd": False, "dlc": 8, "data": data}
    assert meta[fmt.META_SESSION]["start_time_utc"] == "2027-01-15T08:00:00.000+00:00"
    assert meta[fmt.META_SESSION]["physics_dt_s"] == "0.001"
    assert set(meta[fmt.META_SESSION]) == set(fmt.SESSION_KEYS)
    assert json.loads(meta[fmt.META_STATS]["stats"])["messages"]["CarLoadF"]["frames"] == 400
    assert attachments["car.yaml"].media_type == "application/yaml"
    assert attachments["rig.dbc"].media_type == "text/plain"
    assert attachments["car.yaml"].log_time == T0_NS and attachments["car.yaml"].data == b"name: x\n"
    session = read_session(path)
    assert session.channels["load_fl"].values[:3].tolist() == [2000.0, 2001.0, 2002.0]
    assert session.channels["damper_fl"].t0_s == 0.0 and session.channels["damper_fl"].dt_s == 0.0025


@pytest.mark.parametrize(("extended", "fd"), [(False, False), (True, False), (False, True), (True, True)])
def test_raw_frame_json_is_what_json_dumps_writes(extended: bool, fd: bool) -> None:
    data = bytes(range(12))
    text = base64.b64encode(data).decode()
    record = {"id": 0x1ABCDE, "extended": extended, "fd": fd, "dlc": 12, "data": text}
    assert raw_frame_json(0x1ABCDE, data, extended=extended, fd=fd) == json.dumps(record).encode()


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(
    st.text(min_size=1, max_size=12),
    st.one_of(st.integers(-(1 << 40), 1 << 40), st.floats()),
    max_size=10,
))
def test_values_json_is_what_json_dumps_writes(values: dict) -> None:
    """Names with quotes, backslashes, ``%`` and non-ASCII; ints and floats of every size, NaN and
    infinities (an IEEE float signal's decode) included."""
    assert values_json(values) == json.dumps(values).encode()


def test_a_file_that_cannot_be_created_is_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "missing" / "s.mcap"
    with pytest.raises(SessionReadError, match=r"^\S+/missing/s\.mcap: cannot create session file: No such"):
        SessionWriter(path, channels=[LOAD], metadata={})


def _messages_of_a_cut_copy(path: Path) -> int:
    """Decoded messages a streaming reader recovers from the file as it is now on disk (a SIGKILL)."""
    n = 0
    with path.open("rb") as fh:
        try:
            for _schema, channel, _message in NonSeekingReader(fh).iter_messages(log_time_order=False):
                n += channel.topic == "/can/CarLoadF"
        except EndOfFile:  # the file ends inside a record: no footer yet
            pass
    return n


def test_flush_interval_bounds_what_a_crash_loses(tmp_path: Path) -> None:
    """A 1 MB chunk would hold all 298 frames in memory; with a 4.5 s flush interval (fake clock, 1 s a
    frame: flushes after frames 5, 10, .. 295) a copy cut before close holds 295 frames; without, none."""
    for interval, expected in ((4.5, 295), (None, 0)):
        clock = iter(range(299))
        path = tmp_path / f"cut_{interval}.mcap"
        writer = SessionWriter(
            path,
            channels=[LOAD],
            metadata={},
            raw=False,
            chunk_size=1 << 20,
            flush_interval_s=interval,
            clock=lambda it=clock: float(next(it)),
        )
        for i in range(298):
            writer.write(T0_NS + i, message="CarLoadF", values=b'{"LoadFL": 1.0, "SampleIdx": %d}' % i)
        assert _messages_of_a_cut_copy(path) == expected
        writer.close()
        assert _messages_of_a_cut_copy(path) == 298
        writer.close()  # a second close does nothing


def test_write_records_is_the_batch_form_of_write(tmp_path: Path) -> None:
    """One batch of records: the same channels, times, payloads and one sequence number each, in order."""
    path = tmp_path / "batch.mcap"
    raw = raw_frame_json(0x207, bytes(8))
    rows = [json.dumps({"LoadFL": float(i), "SampleIdx": i}).encode() for i in range(3)]
    times = [T0_NS, *(T0_NS + i * 5_000_000 for i in range(3))]
    with SessionWriter(path, channels=[LOAD], metadata={"car_name": "x"}, attach_time_ns=T0_NS) as writer:
        assert writer.write_records(times, [None, "CarLoadF", "CarLoadF", "CarLoadF"], [raw, *rows]) == 4
        with pytest.raises(ValueError, match=r"no channel for 'Nope'"):
            writer.write_records([T0_NS], ["Nope"], [b"{}"])
        with pytest.raises(ValueError, match=r"1 times, 2 messages, 2 payloads"):
            writer.write_records([T0_NS], ["CarLoadF"] * 2, [b"{}"] * 2)
    with path.open("rb") as fh:
        got = [
            (c.topic, m.log_time, m.publish_time, m.sequence, m.data)
            for _s, c, m in make_reader(fh).iter_messages(log_time_order=False)
        ]
    assert got == [
        (fmt.TOPIC_RAW, T0_NS, T0_NS, 1, raw),
        *(
            (fmt.decoded_topic("CarLoadF"), T0_NS + i * 5_000_000, T0_NS + i * 5_000_000, i + 2, r)
            for i, r in enumerate(rows)
        ),
    ]


@pytest.mark.parametrize("chunk_size", [64, 1000, 256 * 1024])
def test_batch_messages_are_byte_for_byte_what_add_message_writes(chunk_size: int) -> None:
    """``_BatchWriter.add_messages`` against mcap's own ``add_message`` one at a time: three channels
    interleaved, times out of order, payloads of varied length, chunk boundaries inside and across
    batches; the two files are identical and the batch one validates with mcap's reader."""
    import io

    import numpy as np
    from mcap.writer import CompressionType

    from rig.daq.writer import _BatchWriter

    rng = np.random.default_rng(7)
    n = 3000
    channels = rng.integers(1, 4, n).astype(np.uint16)
    times = (T0_NS + np.cumsum(rng.integers(0, 3_000_000, n)) - rng.integers(0, 2, n) * 1_000_000).astype(
        np.uint64
    )
    payloads = [bytes(rng.integers(0, 256, int(k), dtype=np.uint8)) for k in rng.integers(0, 90, n)]
    sequences = np.arange(1, n + 1, dtype=np.uint32)
    publish = (times + rng.integers(0, 5_000_000, n)).astype(np.uint64)

    def writer(stream: io.BytesIO) -> _BatchWriter:
        w = _BatchWriter(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        w.start(profile="", library="test")
        schema = w.register_schema("s", "jsonschema", b"{}")
        for topic in ("a", "b", "c"):
            w.register_channel(topic, "json", schema)
        return w

    one, many = io.BytesIO(), io.BytesIO()
    w1 = writer(one)
    rows = zip(channels.tolist(), times.tolist(), payloads, publish.tolist(), sequences.tolist(), strict=True)
    for c, t, p, pub, s in rows:
        w1.add_message(c, t, p, pub, s)
    w1.finish()
    w2 = writer(many)
    for lo, hi in ((0, 1), (1, 1), (1, 1700), (1700, n)):
        w2.add_messages(channels[lo:hi], times[lo:hi], payloads[lo:hi], sequences[lo:hi], publish[lo:hi])
    w2.finish()
    assert many.getvalue() == one.getvalue()
    many.seek(0)
    reader = make_reader(many)
    got = [(c.id, m.log_time, m.publish_time, m.sequence, m.data)
           for _s, c, m in reader.iter_messages(log_time_order=False)]
    assert got == list(zip(channels.tolist(), times.tolist(), publish.tolist(), sequences.tolist(), payloads,
                           strict=True))
    assert reader.get_summary().statistics.message_count == n


def test_the_rig_dbcs_channels_name_the_role_of_each_signal_in_their_schema() -> None:
    from rig.can import load_database
    from rig.daq.writer import dbc_channels

    channels = {ch.message: ch for ch in dbc_channels(load_database().messages)}
    props = json.loads(channels["CarLoadF"].schema())["properties"]
    assert props["LoadFL"] == {"type": "number", "unit": "N", "description": "N", "role": "load_fl"}
    assert "role" not in props["SampleIdx"]


@pytest.mark.parametrize("chunk_size", [300, 256 * 1024])
def test_collected_writes_make_the_file_one_add_message_each_makes(tmp_path: Path, monkeypatch,
                                                                   chunk_size: int) -> None:
    """``SessionWriter.write`` collects records and adds them in batches; the reference file is written
    with mcap's own ``add_message`` for each record (publish times apart from the log times, chunk
    boundaries inside the batches): the two files are identical."""
    from rig.daq.writer import _BatchWriter

    def frames(path: Path) -> bytes:
        with SessionWriter(path, channels=[LOAD], metadata={}, attach_time_ns=T0_NS, chunk_size=chunk_size,
                           flush_interval_s=None) as writer:
            for i in range(1500):
                writer.write(T0_NS + i * 1000, raw=raw_frame_json(0x207, bytes([i % 256]) * 8),
                             message="CarLoadF" if i % 3 else None,
                             values=b'{"LoadFL": %d.0, "SampleIdx": %d}' % (i, i), publish_time_ns=T0_NS + i)
        return path.read_bytes()

    batched = frames(tmp_path / "batched.mcap")

    def one_each(self, channel_ids, log_times_ns, payloads, sequences, publish_times_ns=None):
        publish = log_times_ns if publish_times_ns is None else publish_times_ns
        for c, t, p, pub, s in zip(channel_ids.tolist(), log_times_ns.tolist(), payloads, publish.tolist(),
                                   sequences.tolist(), strict=True):
            self.add_message(c, t, p, pub, s)

    monkeypatch.setattr(_BatchWriter, "add_messages", one_each)
    assert frames(tmp_path / "reference.mcap") == batched
    # both files share the collecting code: the batched one read back by mcap's own reader holds each
    # write() as given (channel, log and publish time, payload; a frame's two records one sequence)
    with (tmp_path / "batched.mcap").open("rb") as fh:
        got = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
               for _, ch, m in make_reader(fh).iter_messages(log_time_order=False)]
    want, seq = [], {}
    for i in range(1500):
        raw = raw_frame_json(0x207, bytes([i % 256]) * 8)
        want.append((fmt.TOPIC_RAW, T0_NS + i * 1000, T0_NS + i, raw))
        if i % 3:
            values = b'{"LoadFL": %d.0, "SampleIdx": %d}' % (i, i)
            want.append(("/can/CarLoadF", T0_NS + i * 1000, T0_NS + i, values))
    assert [(t, lt, pt, d) for t, lt, pt, _, d in got] == want
    for _, log_time, _, sequence, _ in got:
        seq.setdefault(log_time, set()).add(sequence)
    assert all(len(s) == 1 for s in seq.values())
    in_order = [min(seq[T0_NS + i * 1000]) for i in range(1500)]
    assert in_order == sorted(set(in_order))
