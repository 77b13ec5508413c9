"""The shipped DBCs follow the frame conventions of rig.can and TEAM.md, and roles cover every signal."""

from __future__ import annotations

import pytest

from rig.can import DEFAULT_DBC, FD_DBC, load_database
from rig.core.protocol import (
    COMMAND_MESSAGES,
    HEADER_SIGNALS,
    ROLES,
    SENSOR_MESSAGES,
    SIGNAL_ROLES,
    signals_by_role,
)

SI_UNITS = {"", "m", "m/s", "m/s^2", "rad/s", "N", "s"}
TEAM_NAMES = ("RigAeroCmd", "RigControl", "RigHeartbeat", "CarHeartbeat", "LoggerHeartbeat", "CarStatus")
ROLE_SET = (
    {f"acc_sprung_{p}" for p in ("fl", "fr", "rl", "rr", "front", "rear")}
    | {"gyro_pitch", "gyro_roll", "gyro_yaw"}
    | {f"{k}_{c}" for k in ("acc_unsprung", "load", "damper", "wheelpan", "cmd_wheelpan")
       for c in ("fl", "fr", "rl", "rr")}
    | {"cmd_aero_aero_front", "cmd_aero_aero_rear_left", "cmd_aero_aero_rear_right"}
)


@pytest.fixture(scope="module", params=[DEFAULT_DBC, FD_DBC], ids=["classic", "fd"])
def db(request):
    return load_database(request.param)


def test_team_message_names_and_nodes(db):
    names = {m.name for m in db.messages}
    assert set(TEAM_NAMES) <= names
    assert {f"RigWheelpanCmd{c}" for c in ("FL", "FR", "RL", "RR")} <= names
    assert {n.name for n in db.nodes} == {"RigController", "Car", "Logger"}
    assert all(len(m.name) <= 32 and all(len(s.name) <= 32 for s in m.signals) for m in db.messages)


def test_every_periodic_frame_has_counter_checksum_and_cycle_time(db):
    for m in db.messages:
        sigs = {s.name: s for s in m.signals}
        assert m.cycle_time, m.name
        assert sigs["Checksum"].start == 0 and sigs["Checksum"].length == 8, m.name
        assert sigs["Counter"].length == 4, m.name
        assert m.comment and all(s.comment for s in m.signals), m.name
        assert all(s.unit in SI_UNITS or s.unit is None for s in m.signals), m.name


def test_sensor_frames_share_one_cycle_and_carry_sample_index(db):
    sensors = [m for m in db.messages if m.name in SENSOR_MESSAGES]
    assert sensors
    assert len({m.cycle_time for m in sensors}) == 1
    for m in sensors:
        assert m.get_signal_by_name("SampleIdx").length == 16
        assert m.senders == ["Car"]


def test_roles_cover_every_data_signal_exactly(db):
    data = {(m.name, s.name) for m in db.messages if m.name in SENSOR_MESSAGES or m.name in COMMAND_MESSAGES
            for s in m.signals if s.name not in HEADER_SIGNALS}
    with_role = {k for k in data if k in ROLES}
    # every data signal has a role except the velocity feed-forward (a model input, not a role)
    assert data - with_role == {(f"RigWheelpanCmd{c}", "Velocity") for c in ("FL", "FR", "RL", "RR")}
    assert set(signals_by_role([m.name for m in db.messages])) == ROLE_SET


def test_signal_names_are_unique_across_sensor_messages(db):
    seen = [s.name for m in db.messages if m.name in SENSOR_MESSAGES for s in m.signals
            if s.name not in HEADER_SIGNALS]
    assert len(seen) == len(set(seen)) == len(SIGNAL_ROLES)


def test_fd_variant_keeps_command_layouts():
    classic, fd = load_database(DEFAULT_DBC), load_database(FD_DBC)
    for name in (*COMMAND_MESSAGES, "RigControl", "CarStatus", "RigHeartbeat"):
        a, b = classic.get_message_by_name(name), fd.get_message_by_name(name)
        assert a.frame_id == b.frame_id and a.length == b.length
        assert [(s.name, s.start, s.length, s.scale, s.offset) for s in a.signals] == \
               [(s.name, s.start, s.length, s.scale, s.offset) for s in b.signals]
        assert b.is_fd and not a.is_fd


def test_ranges_fit_the_physics():
    """Ranges quoted in the DBC comments: sweep accelerations, load cells, wheelpan stroke."""
    db = load_database()
    sig = {(m.name, s.name): s for m in db.messages for s in m.signals}
    sweep_acc = 2 * 3.141592653589793 * 20 * 0.1  # 100 mm/s at 20 Hz
    assert sig["CarAccSprungF", "AccSprungFL"].maximum > 2 * sweep_acc
    assert sig["CarAccUnsprungF", "AccUnsprungFL"].maximum >= 100
    assert sig["CarLoadF", "LoadFL"].minimum < 0 < 20000 < sig["CarLoadF", "LoadFL"].maximum
    assert sig["RigWheelpanCmdFL", "Position"].maximum > 0.1 / (2 * 3.141592653589793 * 0.5)
    assert sig["RigAeroCmd", "ForceFront"].maximum >= 10000
