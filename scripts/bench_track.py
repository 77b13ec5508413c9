"""Benchmark the coupled track model (issue 9 "Speed"); prints one JSON object.

A ~90 s lap (configs/manoeuvres/fsae_lap.yaml, fsae car with Magic Formula tyres and an LSD) on the
double-track model coupled to the 7-DoF at 1 kHz: seconds of simulation per second of wall time
(target >= 20). Where the time goes, each timed alone in the same process on the same number of steps:

- ``stepper``: the 7-DoF :class:`rig.model.simulate.Stepper` ``step`` alone (the baseline: the same
  stepper the car daemon runs), and ``advance`` + the six output rows the coupling reads;
- ``tyres``: four tabulated Magic Formula evaluations per step (and one direct ``PacejkaTire.forces``
  call, for scale);
- ``differential``: one ``Differential.split_floats`` per step (what the loop calls);
- ``driver``: the path-following steer/speed command per step;
- the rest (planar dynamics, wheel spin, loads, recording) is the difference.

Times are the best of ``--repeat`` runs, wall clock; ``cpu_*`` use this process's CPU time instead
(less disturbed by other processes on a shared machine; ``load_average_1min`` says how shared it was).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from rig.track.manoeuvre import load_manoeuvre, run_manoeuvre
from rig.track.vehicle import CoupledVehicle, load_vehicle

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT / "configs" / "cars" / "fsae.yaml"
LAP = ROOT / "configs" / "manoeuvres" / "fsae_lap.yaml"


_CPU: dict[int, float] = {}


def _best(fn, repeat: int) -> tuple[float, object]:
    """Best wall time of ``repeat`` runs (and, in ``_CPU[id(fn)]``, the best process CPU time)."""
    best, best_cpu, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    _CPU[id(fn)] = best_cpu
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--manoeuvre", type=Path, default=LAP, help="manoeuvre file (default: the lap)")
    args = parser.parse_args()
    lap_path = args.manoeuvre.resolve()
    t0 = time.perf_counter()
    vehicle = load_vehicle(CAR)
    coupled = CoupledVehicle(vehicle, dt_s=1e-3)
    setup_s = time.perf_counter() - t0
    manoeuvre = load_manoeuvre(lap_path)

    def lap():
        return run_manoeuvre(manoeuvre, coupled)

    t_lap, result = _best(lap, args.repeat)
    n = result.t_s.size
    sim_s = float(result.t_s[-1])

    stepper = coupled.stepper
    u = [0.0] * len(coupled.model.input_names)

    def stepper_only() -> None:
        stepper.reset()
        for _ in range(n):
            stepper.step(u)

    rows = coupled.coupling_rows
    dot = np.dot

    def advance_rows() -> None:
        stepper.reset()
        for _ in range(n):
            dot(rows, stepper.advance(u)).tolist()

    fn = coupled.force_fns["fl"]
    alpha = result["slip_angle_rad"][0].tolist()
    kappa = result["slip_ratio"][0].tolist()
    fz = result["fz_n"][0].tolist()

    def tyres() -> None:
        for i in range(n):
            a, k, z = alpha[i], kappa[i], fz[i]
            fn(a, k, z)
            fn(a, k, z)
            fn(a, k, z)
            fn(a, k, z)

    split = vehicle.differential.split_floats
    drive = result["drive_torque_n_m"][0].tolist()

    def differential() -> None:
        for i in range(n):
            split(drive[i], 10.0)

    direct = vehicle.tire_front.forces
    t_step, _ = _best(stepper_only, args.repeat)
    _best(advance_rows, args.repeat)
    _best(tyres, args.repeat)
    _best(differential, args.repeat)
    n_direct = 2000
    t_direct, _ = _best(lambda: [direct(alpha[i], kappa[i], fz[i]) for i in range(n_direct)], args.repeat)
    # the driver alone, replayed on the recorded poses
    poses = np.stack(
        [
            result["x_m"][0],
            result["y_m"][0],
            result["psi_rad"][0],
            result["vx_m_per_s"][0],
            result["vy_m_per_s"][0],
            result["yaw_rate_rad_per_s"][0],
        ]
    ).T.tolist()

    def driver_only() -> None:
        from rig.track.manoeuvre import Path2D, PathDriver

        drv = PathDriver(Path2D.from_curvature(np.zeros(8), 1.0), lambda t, s: (10.0, 0.0), 1.53, 0.0, 1e9)
        command = drv.command
        for i in range(n):
            p = poses[i]
            command(i * 1e-3, p[0], p[1], p[2], p[3], p[4], p[5])

    _best(driver_only, args.repeat)
    per_step_us = 1e6 * t_lap / n
    # the breakdown uses CPU time (stable on a shared machine); it adds up to cpu_per_step_us
    cpu_per_step_us = 1e6 * _CPU[id(lap)] / n
    parts = {
        "stepper_advance_and_rows_us": 1e6 * _CPU[id(advance_rows)] / n,
        "tyres_4x_tabulated_us": 1e6 * _CPU[id(tyres)] / n,
        "differential_us": 1e6 * _CPU[id(differential)] / n,
        "driver_us": 1e6 * _CPU[id(driver_only)] / n,
    }
    parts["rest_planar_wheels_loads_recording_us"] = cpu_per_step_us - sum(parts.values())
    out = {
        "benchmark": "track lap, double-track + 7-DoF coupled at 1 kHz (fsae, Magic Formula tyres, LSD)",
        "lap": str(lap_path.relative_to(ROOT) if lap_path.is_relative_to(ROOT) else lap_path),
        "sim_s": sim_s,
        "steps": n,
        "wall_s": t_lap,
        "realtime_factor": sim_s / t_lap,
        "target_realtime_factor": 20.0,
        "meets_target": sim_s / t_lap >= 20.0,
        "setup_s": setup_s,
        "baseline_stepper_only": {
            "wall_s": t_step,
            "realtime_factor": sim_s / t_step,
            "per_step_us": 1e6 * t_step / n,
        },
        "cpu_realtime_factor": sim_s / _CPU[id(lap)],
        "cpu_baseline_stepper_realtime_factor": sim_s / _CPU[id(stepper_only)],
        "load_average_1min": os.getloadavg()[0],
        "coupled_over_stepper_cost": t_lap / t_step,
        "per_step_us": per_step_us,
        "cpu_per_step_us": cpu_per_step_us,
        "where_the_cpu_time_goes_us_per_step": parts,
        "direct_pacejka_call_us": 1e6 * t_direct / n_direct,
        "lap_distance_m": float(result["path_s_m"][0, -1]),
        "max_path_offset_m": float(np.max(np.abs(result["path_offset_m"]))),
        "repeat": args.repeat,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
