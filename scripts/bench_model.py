"""Benchmark the ride model's time-domain simulation (issues 2 and 18); prints one JSON object.

1. 60 s of 7-DoF simulation at 1 kHz with four wheel inputs, in one process, timings interleaved: the plain
   first-order-hold step loop (the matrix exponential once, then per sample ``x = Ad x + Phi0 u_k +
   Phi1 (u_{k+1} - u_k)`` and ``y_k = C x + D u_k`` in numpy), the same loop with the input drive and the
   outputs hoisted out as one product each (``rig.model.simulate.foh_step_loop``, rig's fallback),
   ``scipy.signal.lsim`` (same first-order hold) and rig's ``simulate_linear`` (modal recursions through
   ``sosfilt``); ratios = baseline time / rig's time.
2. The same 60 s with non-linear elements (four bump stops, four bilinear dampers): real-time factor
   = simulated time / wall time (target >= 100).

FRF sweeps are benchmarked in ``scripts/bench_sweep.py``. Times are the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import scipy.signal

from rig.model import build_model, load_car
from rig.model.library import BilinearDamper, BumpStop
from rig.model.simulate import Stepper, discretise_foh, foh_step_loop, simulate, simulate_linear

CAR = Path(__file__).resolve().parents[1] / "configs" / "cars" / "fsae.yaml"


def _best(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _road_inputs(model, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """Four wheelpan displacement inputs (band-limited random, 10 mm rms) and their velocities."""
    u = np.zeros((len(model.input_names), n))
    b, a = scipy.signal.butter(2, 20.0, fs=1 / dt)
    for i in range(4):
        z = scipy.signal.lfilter(b, a, rng.standard_normal(n))
        u[i] = 0.01 * z / z.std()
        u[4 + i] = np.gradient(u[i], dt)
    return u


def plain_step_loop(ss, u: np.ndarray, dt: float) -> np.ndarray:
    """The plain FOH step loop: expm once, then one state update and one output per sample."""
    ad, phi0, phi1 = discretise_foh(ss.A, ss.B, dt)
    n = u.shape[1]
    x = np.zeros(ss.A.shape[0])
    y = np.empty((ss.C.shape[0], n))
    ut = np.ascontiguousarray(u.T)
    for k in range(n):
        y[:, k] = ss.C @ x + ss.D @ ut[k]
        if k + 1 < n:
            x = ad @ x + phi0 @ ut[k] + phi1 @ (ut[k + 1] - ut[k])
    return y


def bench_simulation(repeat: int, duration: float = 60.0) -> dict:
    car = load_car(CAR)
    model = build_model(car)
    dt = 1e-3
    n = round(duration / dt)
    t = np.arange(n) * dt
    u = _road_inputs(model, n, dt, np.random.default_rng(0))
    ss = model.state_space()
    t_plain = t_step = t_lsim = t_ours = float("inf")
    for _ in range(repeat):  # interleaved, so that a change of machine load hits all alike
        t_plain = min(t_plain, _best(lambda: plain_step_loop(ss, u, dt), 1)[0])
        t_step = min(t_step, _best(lambda: foh_step_loop(ss, u, dt), 1)[0])
        t_lsim = min(t_lsim, _best(lambda: scipy.signal.lsim((ss.A, ss.B, ss.C, ss.D), u.T, t), 1)[0])
        t_ours = min(t_ours, _best(lambda: simulate_linear(ss, u, dt), 1)[0])
    y_plain, y_step = plain_step_loop(ss, u, dt), foh_step_loop(ss, u, dt)
    _, y_lsim, _ = scipy.signal.lsim((ss.A, ss.B, ss.C, ss.D), u.T, t)
    run = simulate_linear(ss, u, dt)

    def rel(y_ref: np.ndarray) -> float:
        return float(np.max(np.abs(run.y - y_ref).max(axis=1) / np.abs(y_ref).max(axis=1)))

    corners = ("fl", "fr", "rl", "rr")
    elements = [BumpStop(f"bump_{c}", c, 0.004, 150000.0) for c in corners]
    elements += [BilinearDamper(f"bilin_{c}", c, 300.0, 900.0) for c in corners]
    nl_model = build_model(car, elements=elements)
    t_nl, _ = _best(lambda: simulate(nl_model, u, dt), 1)
    stepper = Stepper(nl_model, dt)
    out = np.empty(len(nl_model.output_names))
    ut = np.ascontiguousarray(u.T)

    def run_stepper() -> None:
        stepper.reset()
        for k in range(n):
            stepper.step(ut[k], out=out)

    t_stepper, _ = _best(run_stepper, 1)
    bumps_only = build_model(car, elements=elements[:4])
    t_bumps, _ = _best(lambda: simulate(bumps_only, u, dt), 1)
    return {
        "linear_1khz": {
            "duration_s": duration,
            "states": ss.A.shape[0],
            "outputs": len(model.output_names),
            "expm_step_loop_s": t_plain,
            "expm_step_loop_hoisted_s": t_step,
            "lsim_s": t_lsim,
            "rig_s": t_ours,
            "ratio_vs_expm_step_loop": t_plain / t_ours,
            "ratio_vs_expm_step_loop_hoisted": t_step / t_ours,
            "ratio_vs_lsim": t_lsim / t_ours,
            "max_rel_diff_vs_expm_step_loop": rel(y_plain),
            "max_rel_diff_vs_expm_step_loop_hoisted": rel(y_step),
            "max_rel_diff_vs_lsim": rel(y_lsim.T),
            "method": run.method,
            "fallback_reason": run.reason,
        },
        "nonlinear_1khz": {
            "elements": [e.name for e in nl_model.nonlinear],
            "simulate_s": t_nl,
            "real_time_factor": duration / t_nl,
            "stepper_us_per_step": t_stepper / n * 1e6,
            "stepper_real_time_factor": duration / t_stepper,
        },
        "nonlinear_1khz_4_bump_stops": {"simulate_s": t_bumps, "real_time_factor": duration / t_bumps},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--duration-s", type=float, default=60.0)
    args = parser.parse_args()
    result = {"bench": "model", **bench_simulation(args.repeat, args.duration_s)}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
