"""The codec's fast packers against cantools, for every message of the rig's DBCs: byte-identical frames
from random in-range SI values (the range edges included) and identical decoded values (same types, same
order) from random frame bytes; and a codec on the packers sends and reads exactly what a codec on
cantools does, counters, checksums and session keys included."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.can import DEFAULT_DBC, FD_DBC, Codec, load_database
from rig.can.codec import _signal_limits, packer

DATABASES = {path.name: load_database(path) for path in (DEFAULT_DBC, FD_DBC)}
MESSAGES = [(db_name, m.name) for db_name, db in DATABASES.items() for m in db.messages]


def _message(db_name: str, name: str):
    return DATABASES[db_name].get_message_by_name(name)


def _values(message) -> st.SearchStrategy[dict[str, float]]:
    """Every signal: an SI float in its range (edges included) or an exact raw step of it."""
    fields = {}
    for signal in message.signals:
        lo, hi = _signal_limits(signal)
        top = round((hi - lo) / signal.scale)
        steps = st.integers(0, top).map(lambda k, lo=lo, s=signal: lo + k * s.scale)
        edges = st.sampled_from([lo, hi])
        fields[signal.name] = st.one_of(edges, steps, st.floats(lo, hi, allow_nan=False))
    return st.fixed_dictionaries(fields)


def test_every_rig_message_has_a_packer():
    assert MESSAGES and all(packer(_message(*key)) is not None for key in MESSAGES)


@pytest.mark.parametrize(("db_name", "name"), MESSAGES)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_packer_matches_cantools(db_name, name, data):
    message = _message(db_name, name)
    fast = packer(message)
    values = data.draw(_values(message))
    encoded = fast.pack(values)
    assert encoded == message.encode(values, scaling=True, padding=False, strict=False)
    raw = data.draw(st.binary(min_size=message.length, max_size=message.length))
    for frame in (bytes(encoded), raw):
        got = fast.unpack(frame)
        want = message.decode_simple(frame, decode_choices=False, scaling=True)
        assert list(got.items()) == list(want.items())
        assert [type(v) for v in got.values()] == [type(v) for v in want.values()]


def _on_cantools(codec: Codec) -> Codec:
    codec._by_name = {n: dataclasses.replace(s, packer=None) for n, s in codec._by_name.items()}
    codec._by_id = {(s.frame_id, s.extended): s for s in codec._by_name.values()}
    return codec


@pytest.mark.parametrize("db_name", list(DATABASES))
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_codec_on_packers_sends_and_reads_what_codec_on_cantools_does(db_name, data):
    db = DATABASES[db_name]
    key = data.draw(st.integers(1, 0xFFFF))
    fast, slow = Codec(db, key=key), _on_cantools(Codec(db, key=key))
    rx_fast, rx_slow = Codec(db, key=key), _on_cantools(Codec(db, key=key))
    for message in data.draw(st.lists(st.sampled_from(db.messages), min_size=1, max_size=12)):
        values = data.draw(_values(message))
        send = {k: v for k, v in values.items() if k in fast._by_name[message.name].required}
        a = fast.encode(message.name, send, timestamp=1.0)
        b = slow.encode(message.name, send, timestamp=1.0)
        assert bytes(a.data) == bytes(b.data)
        assert (a.arbitration_id, a.is_fd, a.bitrate_switch) == (b.arbitration_id, b.is_fd, b.bitrate_switch)
        assert rx_fast.decode(a) == rx_slow.decode(b)
