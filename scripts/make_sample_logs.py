"""Regenerate the sample car logs in tests/data deterministically (seeded), from the 7-DoF model.

Two tests of the representative FSAE car (configs/cars/fsae.yaml) as seed 000 ran them on a real car:

* ``hammer``: a hammer blow on each wheel (FL, FR, RL, RR, 2.5 s apart), car at rest. The model has no
  force input on the unsprung masses, so a blow is its exact equivalent for an ideal (short) impulse
  ``J``: an initial velocity ``delta qdot = M^-1 e_c J`` of the struck wheel's DoF (``J`` = 4 N s,
  about 0.36 m/s at an 11 kg wheel), simulated as a free response from that state and superposed
  (the model is linear).
* ``bump``: a run at 12 m/s over four arranged bumps (a 20 mm heave bump, a 25 mm left-only bump, a
  25 mm right-only bump, a 15 mm dip; half-cosine, 0.5 m long) on a lightly rough road (random,
  0.5 mm RMS, 0.5-25 Hz), rear wheels following the fronts after wheelbase / speed.

Physics at 1 kHz (rig.model.simulate), sampled by the DAQ of dbc/fsae_daq.dbc at its rates (unsprung
accelerometers 500 Hz, chassis accelerometers, IMU and damper pots 250 Hz, wheel speeds 50 Hz) in its
sensor conventions (gravity in the accelerometers, front upright sensors mounted upside down, ISO IMU
axes, reversed rear damper pots; see the DBC comments), with sensor noise (0.02 g unsprung, 0.01 g
chassis, 0.05 deg/s gyros, 0.02 mm pots, 0.05 km/h wheel speeds), each frame a fixed 0.1-0.7 ms after
its sample instant plus 0-20 us jitter. Written as candump ``-L`` logs (``<test>.log``) and as MoTeC i2
CSV exports at 250 Hz (``<test>_motec.csv``). The MAP files are configs/maps/fsae_daq.yaml (candump)
and configs/maps/fsae_motec.yaml (MoTeC).

Usage: ``python scripts/make_sample_logs.py [--out tests/data]``; prints one JSON object (files, sizes).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import cantools
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT / "configs" / "cars" / "fsae.yaml"
DBC = ROOT / "dbc" / "fsae_daq.dbc"
PHYS_DT_S = 0.001
T_START_S = 1_778_925_600.0  # 2026-05-16 10:00:00 UTC, the logs' clock at the first sample
G0 = 9.80665
CORNERS = ("fl", "fr", "rl", "rr")
SPEED_M_S = 12.0
MOTEC_RATE_HZ = 250.0
HAMMER_J_N_S = 4.0

# message -> (period in physics steps, frame delay after the sample instant, s)
SCHEDULE = {
    "Unsprung_Accel": (2, 0.0001),
    "Chassis_Accel.0": (4, 0.00025),
    "Chassis_Accel.1": (4, 0.00035),
    "IMU_Accel": (4, 0.0005),
    "IMU_Rates": (4, 0.0006),
    "Damper_Pots": (4, 0.0007),
    "Wheel_Speeds": (20, 0.0004),
    "DAQ_Status": (100, 0.0008),
}


@dataclass
class SampleLog:
    """One generated test: sensor channels in DBC units on their own sample grids."""

    name: str
    duration_s: float
    channels: dict[str, tuple[np.ndarray, np.ndarray]]  # "Message.Signal" -> (t_s from start, values)


def _model():
    from rig.model import build_model, load_car

    car = load_car(CAR)
    return car, build_model(car, "full7")


def hammer_outputs(model, n: int, *, blow_s: tuple[float, ...] = (0.5, 3.0, 5.5, 8.0)) -> np.ndarray:
    """Outputs (outputs x n) of four blows, one per wheel, as free responses superposed (module docstring)."""
    from rig.model.simulate import simulate

    y = np.zeros((len(model.output_names), n))
    n_dof = len(model.dof_names)
    for corner, t_b in zip(CORNERS, blow_s, strict=True):
        e = np.zeros(n_dof)
        e[model.dof_names.index(f"z_u_{corner}")] = HAMMER_J_N_S
        x0 = np.concatenate([np.zeros(n_dof), np.linalg.solve(model.M, e)])
        k0 = round(t_b / PHYS_DT_S)
        y[:, k0:] += simulate(model, np.zeros((len(model.input_names), n - k0)), PHYS_DT_S, x0=x0)
    return y


def half_cosine(x: np.ndarray, x0: float, length: float, height: float) -> np.ndarray:
    inside = (x >= x0) & (x <= x0 + length)
    return np.where(inside, 0.5 * height * (1 - np.cos(2 * np.pi * (x - x0) / length)), 0.0)


def bump_inputs(model, car, n: int, rng: np.random.Generator) -> np.ndarray:
    """Wheelpan inputs (inputs x n) of the bump run: road under each wheel and its rate (module docstring)."""
    t = np.arange(n) * PHYS_DT_S
    x = SPEED_M_S * t
    sides = {}
    for side, own in (("l", 45.0), ("r", 65.0)):
        z = (
            half_cosine(x, 15.0, 0.5, 0.020)
            + half_cosine(x, 95.0, 0.5, -0.015)
            + half_cosine(x, own, 0.5, 0.025)
        )
        f = np.fft.rfftfreq(n, PHYS_DT_S)
        spec = np.fft.rfft(rng.standard_normal(n))
        spec[(f < 0.5) | (f > 25.0)] = 0.0
        rough = np.fft.irfft(spec, n)
        sides[side] = z + 0.0005 * rough / np.std(rough)
    delay = round(car.wheelbase_m / SPEED_M_S / PHYS_DT_S)
    u = np.zeros((len(model.input_names), n))
    for c in CORNERS:
        z = sides[c[1]]
        if c[0] == "r":
            z = np.concatenate([np.zeros(delay), z[:-delay]])
        u[model.input_names.index(f"zr_{c}")] = z
        u[model.input_names.index(f"vr_{c}")] = np.gradient(z, PHYS_DT_S)
    return u


def sensor_channels(
    model, y: np.ndarray, rng: np.random.Generator, *, speed_kmh: float
) -> dict[str, np.ndarray]:
    """DAQ readings at the physics rate in DBC units and conventions (module docstring), before quantising."""
    out = {name: y[i] for i, name in enumerate(model.output_names)}
    n = y.shape[-1]

    def noise(sd: float) -> np.ndarray:
        return sd * rng.standard_normal(n)

    ch = {}
    for c in CORNERS:
        mount = -1.0 if c[0] == "f" else 1.0
        ch[f"Unsprung_Accel.UnsprungAcc{c.upper()}"] = mount * (1.0 + out[f"acc_u_{c}"] / G0) + noise(0.02)
        ch[f"Chassis_Accel.ChassisAcc{c.upper()}"] = 1.0 + out[f"acc_{c}"] / G0 + noise(0.01)
        stroke_mm = 1000.0 * out[f"damper_x_{c}"]
        ch[f"Damper_Pots.DamperPot{c.upper()}"] = (
            30.0 + stroke_mm if c[0] == "f" else 70.0 - stroke_mm
        ) + noise(0.02)
        ch[f"Wheel_Speeds.WheelSpeed{c.upper()}"] = np.clip(speed_kmh + noise(0.05), 0.0, None)
    ch["IMU_Accel.AccelX"] = noise(0.01)
    ch["IMU_Accel.AccelY"] = noise(0.01)
    ch["IMU_Accel.AccelZ"] = 1.0 + out["z_s_dd"] / G0 + noise(0.01)
    ch["IMU_Rates.RollRate"] = np.degrees(out["theta_r_d"]) + noise(0.05)
    ch["IMU_Rates.PitchRate"] = -np.degrees(out["theta_p_d"]) + noise(0.05)
    ch["IMU_Rates.YawRate"] = noise(0.05)
    return ch


def _quantise(db, key: str, v: np.ndarray) -> np.ndarray:
    msg, sig = key.split(".")
    s = db.get_message_by_name(msg).get_signal_by_name(sig)
    return np.round(v / s.scale) * s.scale


def make_test(name: str, *, seed: int) -> SampleLog:
    """Simulate one test and sample it (module docstring)."""
    car, model = _model()
    rng = np.random.default_rng(seed)
    duration = 10.0
    n = round(duration / PHYS_DT_S)
    if name == "hammer":
        y = hammer_outputs(model, n)
        speed = 0.0
    elif name == "bump":
        from rig.model.simulate import simulate

        y = simulate(model, bump_inputs(model, car, n, rng), PHYS_DT_S)
        speed = SPEED_M_S * 3.6
    else:
        raise ValueError(f"unknown test {name!r}")
    db = cantools.database.load_file(str(DBC))
    raw = sensor_channels(model, y, rng, speed_kmh=speed)
    channels = {}
    for key, v in raw.items():
        msg = key.split(".")[0]
        period = SCHEDULE["Chassis_Accel.0" if msg == "Chassis_Accel" else msg][0]
        idx = np.arange(0, n, period)
        channels[key] = (idx * PHYS_DT_S, _quantise(db, key, v[idx]))
    return SampleLog(name=name, duration_s=duration, channels=channels)


def candump_lines(log: SampleLog, *, seed: int) -> list[str]:
    """The log as candump -L lines (frames in time order), encoded with dbc/fsae_daq.dbc."""
    db = cantools.database.load_file(str(DBC))
    rng = np.random.default_rng(seed + 1000)
    events = []
    n = round(log.duration_s / PHYS_DT_S)
    by_msg: dict[str, dict[str, np.ndarray]] = {}
    for key, (_t, v) in log.channels.items():
        msg, sig = key.split(".")
        by_msg.setdefault(msg, {})[sig] = v
    for slot, (period, delay) in SCHEDULE.items():
        msg_name, _, page = slot.partition(".")
        message = db.get_message_by_name(msg_name)
        for j, k in enumerate(range(0, n, period)):
            if msg_name == "DAQ_Status":
                values = {"LoggerState": 2, "BatteryVoltage": 13.2, "StatusCounter": j % 256}
            elif msg_name == "Chassis_Accel":
                pair = ("FL", "FR") if page == "0" else ("RL", "RR")
                values = {
                    "ChassisMux": int(page),
                    **{f"ChassisAcc{p}": float(by_msg[msg_name][f"ChassisAcc{p}"][j]) for p in pair},
                }
            else:
                values = {
                    s.name: float(by_msg[msg_name][s.name][j])
                    for s in message.signals
                    if s.name in by_msg[msg_name]
                }
                for s in message.signals:
                    if s.name.endswith(("Counter", "Status")) and s.name not in values:
                        values[s.name] = j % 256 if s.name.endswith("Counter") else 0
            data = message.encode(values, strict=True)
            t = T_START_S + k * PHYS_DT_S + delay + 20e-6 * rng.random()
            events.append((t, message.frame_id, message.is_extended_frame, data))
    events.sort(key=lambda e: e[0])
    lines = []
    for t, fid, ext, data in events:
        ident = f"{fid:08X}" if ext else f"{fid:03X}"
        lines.append(f"({t:.6f}) can0 {ident}#{data.hex().upper()}")
    return lines


MOTEC_CHANNELS = (
    # (MoTeC name, unit, source channel, format)
    *((f"Acc Unsprung {c.upper()}", "G", f"Unsprung_Accel.UnsprungAcc{c.upper()}", "%.4f") for c in CORNERS),
    *((f"Acc Chassis {c.upper()}", "G", f"Chassis_Accel.ChassisAcc{c.upper()}", "%.4f") for c in CORNERS),
    ("G Force Long", "G", "IMU_Accel.AccelX", "%.4f"),
    ("G Force Lat", "G", "IMU_Accel.AccelY", "%.4f"),
    ("G Force Vert", "G", "IMU_Accel.AccelZ", "%.4f"),
    ("Roll Rate", "deg/s", "IMU_Rates.RollRate", "%.3f"),
    ("Pitch Rate", "deg/s", "IMU_Rates.PitchRate", "%.3f"),
    ("Yaw Rate", "deg/s", "IMU_Rates.YawRate", "%.3f"),
    *((f"Damper Pos {c.upper()}", "mm", f"Damper_Pots.DamperPot{c.upper()}", "%.3f") for c in CORNERS),
    *((f"Wheel Speed {c.upper()}", "km/h", f"Wheel_Speeds.WheelSpeed{c.upper()}", "%.2f") for c in CORNERS),
)


def motec_table(log: SampleLog) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The MoTeC export's time column and channels at MOTEC_RATE_HZ: each channel's latest sample at or
    before every export instant (the export grid is a sub-grid of every faster channel's, so those values
    are the channel's own samples; slower channels are held)."""
    n = round(log.duration_s * MOTEC_RATE_HZ)
    t = np.arange(n) / MOTEC_RATE_HZ
    cols = {}
    for name, _unit, src, _f in MOTEC_CHANNELS:
        ts, v = log.channels[src]
        idx = np.clip(np.searchsorted(ts, t + 1e-9, side="right") - 1, 0, ts.size - 1)
        cols[name] = v[idx]
    return t, cols


def motec_text(log: SampleLog, *, venue: str, worksheet: str) -> str:
    """The MoTeC i2 CSV export layout (header block, names, units, data), every cell quoted like i2."""
    t, cols = motec_table(log)

    def row(*cells: str) -> str:
        return ",".join(f'"{c}"' for c in cells)

    header = [
        row("Format", "MoTeC CSV File", "", "", "Workbook", "FSAE ride"),
        row("Venue", venue, "", "", "Worksheet", worksheet),
        row("Vehicle", "fsae", "", "", "Vehicle Desc", "Representative FSAE car (configs/cars/fsae.yaml)"),
        row("Driver", "", "", "", "Engine ID", ""),
        row("Device", "ACL", "", "", "Device ID", "rig-sample"),
        row("Comment", "Synthetic, scripts/make_sample_logs.py", "", "", "Session", "1"),
        row("Log Date", "16/05/2026", "", "", "Origin Time", "0.000", "s"),
        row("Log Time", "10:00:00", "", "", "Start Time", "0.000", "s"),
        row("Sample Rate", f"{MOTEC_RATE_HZ:.3f}", "Hz", "", "End Time", f"{t[-1]:.3f}", "s"),
        row("Duration", f"{log.duration_s:.3f}", "s", "", "Start Distance", "0", "m"),
        row("Range", "entire outing", "", "", "End Distance", "0", "m"),
        row("Beacon Markers", ""),
        "",
        row("Time", *(c[0] for c in MOTEC_CHANNELS)),
        row("s", *(c[1] for c in MOTEC_CHANNELS)),
        "",
    ]
    fmts = ["%.3f", *(c[3] for c in MOTEC_CHANNELS)]
    data = np.vstack([t, *(cols[c[0]] for c in MOTEC_CHANNELS)])
    lines = [row(*(f % v for f, v in zip(fmts, data[:, k], strict=True))) for k in range(t.size)]
    return "\n".join(header + lines) + "\n"


def write_all(out: Path) -> dict[str, int]:
    """Write every sample file into ``out``; returns file name -> bytes."""
    out.mkdir(parents=True, exist_ok=True)
    sizes = {}
    for seed, (name, venue) in enumerate((("hammer", "Workshop"), ("bump", "Bump track"))):
        log = make_test(name, seed=seed)
        files = {
            f"fsae_{name}.log": "\n".join(candump_lines(log, seed=seed)) + "\n",
            f"fsae_{name}_motec.csv": motec_text(log, venue=venue, worksheet=name),
        }
        for fname, text in files.items():
            (out / fname).write_text(text)
            sizes[fname] = len(text.encode())
    return sizes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(ROOT / "tests" / "data"), help="output directory")
    args = parser.parse_args()
    print(json.dumps({"out": args.out, "bytes": write_all(Path(args.out))}))


if __name__ == "__main__":
    main()
