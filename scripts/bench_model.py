"""Benchmark the ride model (issue 2 "Speed"); prints one JSON object.

1. 60 s of 7-DoF simulation at 1 kHz with four wheel inputs: ``rig.model.simulate.simulate`` against
   ``scipy.signal.lsim`` (same first-order hold) in the same process; ratio = lsim time / our time.
2. The same 60 s with non-linear elements (four bump stops, four bilinear dampers): real-time factor
   = simulated time / wall time (target >= 100).
3. FRFs of 10,000 setups (100 x 100 front/rear damping grid) x 500 frequencies, heave input, z_s and theta_p
   outputs: batched modal superposition against a loop of ``np.linalg.solve`` per setup; ratio.

Times are the best of ``--repeat`` runs (default 3) for the fast paths and one run for the baselines.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import scipy.signal

from rig.model import build_model, load_car
from rig.model.frf import damping_sweep_state_space, frf_batch_modal, input_vectors
from rig.model.library import BilinearDamper, BumpStop
from rig.model.simulate import Stepper, simulate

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


def bench_simulation(repeat: int) -> dict:
    car = load_car(CAR)
    model = build_model(car)
    dt, duration = 1e-3, 60.0
    n = round(duration / dt)
    t = np.arange(n) * dt
    u = _road_inputs(model, n, dt, np.random.default_rng(0))
    ss = model.state_space()
    t_lsim, (_, y_lsim, _) = _best(lambda: scipy.signal.lsim((ss.A, ss.B, ss.C, ss.D), u.T, t), 1)
    t_ours, y = _best(lambda: simulate(model, u, dt), repeat)
    rel = float(np.max(np.abs(y - y_lsim.T).max(axis=1) / np.abs(y_lsim.T).max(axis=1)))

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

    t_step, _ = _best(run_stepper, 1)
    bumps_only = build_model(car, elements=elements[:4])
    t_bumps, _ = _best(lambda: simulate(bumps_only, u, dt), 1)
    return {
        "linear_60s_1khz": {
            "lsim_s": t_lsim,
            "ours_s": t_ours,
            "ratio": t_lsim / t_ours,
            "max_rel_diff": rel,
            "outputs": len(model.output_names),
            "method": "modal lfilter, FOH",
        },
        "nonlinear_60s_1khz": {
            "elements": [e.name for e in nl_model.nonlinear],
            "simulate_s": t_nl,
            "real_time_factor": duration / t_nl,
            "stepper_us_per_step": t_step / n * 1e6,
            "stepper_real_time_factor": duration / t_step,
        },
        "nonlinear_60s_1khz_4_bump_stops": {"simulate_s": t_bumps, "real_time_factor": duration / t_bumps},
    }


def bench_frf(repeat: int, n_setups: int = 10_000, n_freq: int = 500) -> dict:
    model = build_model(load_car(CAR)).linearised()
    side = round(float(np.sqrt(n_setups)))
    cf, cr = np.meshgrid(np.linspace(300, 4000, side), np.linspace(300, 4000, side), indexing="ij")
    cf, cr = cf.ravel(), cr.ravel()
    f = np.linspace(0.5, 25.0, n_freq)
    w = 2 * np.pi * f
    outputs = [model.output_index("z_s"), model.output_index("theta_p")]
    u0, u1 = input_vectors(model, ["heave"])

    def ours() -> np.ndarray:
        a, b, c, d = damping_sweep_state_space(model, cf, cr, outputs=["z_s", "theta_p"])
        return frf_batch_modal(a, b, c, d, u0, u1, w)

    t_ours, h = _best(ours, repeat)

    # Baseline: the same setups as second-order matrices (C is linear in the damper coefficients), then one
    # np.linalg.solve of (-w^2 M + jw C + K) Q = B u per setup (stacked over frequency) and the output map.
    def variant(front: float, rear: float):
        car = model.car.with_corner("front", damper_n_s_per_m=front).with_corner(
            "rear", damper_n_s_per_m=rear
        )
        return build_model(car)

    base, unit_f, unit_r = variant(0.0, 0.0), variant(1.0, 0.0), variant(0.0, 1.0)
    c_setups = (
        base.C[None] + cf[:, None, None] * (unit_f.C - base.C) + cr[:, None, None] * (unit_r.C - base.C)
    )

    def baseline() -> np.ndarray:
        out = np.empty((len(cf), len(outputs), 1, n_freq), dtype=complex)
        jw = 1j * w[:, None, None]
        uw = u0[None] + jw * u1[None]
        rhs = base.B[None] @ uw
        o = (
            base.Oq[outputs][None]
            + jw * base.Ov[outputs][None]
            - (w[:, None, None] ** 2) * base.Oa[outputs][None]
        )
        mk = -(w[:, None, None] ** 2) * base.M + base.K
        for s in range(len(cf)):
            q = np.linalg.solve(mk + jw * c_setups[s], rhs)
            out[s] = np.moveaxis(o @ q + base.Ou[outputs][None] @ uw, 0, -1)
        return out

    t_base, h_ref = _best(baseline, 1)
    rel = float(np.max(np.abs(h - h_ref)) / np.max(np.abs(h_ref)))
    return {
        "frf_setups": {
            "setups": len(cf),
            "frequencies": n_freq,
            "ours_s": t_ours,
            "baseline_loop_solve_s": t_base,
            "ratio": t_base / t_ours,
            "max_rel_diff": rel,
            "method": "batched eig + modal superposition; baseline: np.linalg.solve per setup, (500, 7, 7)",
        }
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--setups", type=int, default=10_000)
    args = parser.parse_args()
    result = {"bench": "model", **bench_simulation(args.repeat), **bench_frf(args.repeat, args.setups)}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
