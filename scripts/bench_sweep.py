"""Benchmark of ``rig sweep`` (issues 8 and 18); prints one JSON object.

0. FRFs: 10,000 front x rear damping setups of the Champcar, 500 frequencies, the outputs of the 4 metrics
   below, heave input, all given the same assembled matrices, in chunks of 500 setups: rig's
   ``sweep_frfs`` (stability check, then the affine-family interpolation of a damper sweep) against a plain
   eigendecomposition of each full state space plus chunked matrix products
   (``H = (C V) diag(1 / (jw - lambda)) (V^-1 B u) + D u``), and rig's own modal path; ratios and the
   largest difference.
1. Linear: 10,000 front x rear damping setups of the Champcar (seed 002 Table 1), 500 frequencies, 4 metrics
   (peak heave, peak pitch, front and rear CPLV) under the heave swept sine, by the batched sweep; against a
   per-setup loop of ``np.linalg.solve`` on ``(-w^2 M + jw C + K) Q = B u`` (given the same matrices for
   free, metrics computed the same way), timed on ``--baseline-setups`` setups and scaled to 10,000.
2. Time domain: 1,000 setups (front damping x rear damping x rebound of a bilinear damper on every corner)
   simulated for ``--duration-s`` each, serial and on a local Dask cluster (2 worker processes, 127.0.0.1),
   speed-up and identity of the results. The serial baseline runs in this process with one BLAS/OpenMP
   thread (threadpoolctl, as each Dask worker has): with the default thread pools a 14-state step on two
   processes' worth of BLAS threads is several times slower and the speed-up is overstated. The speed-up is
   given without and with the cluster's start; the CPU seconds of the serial run and of each worker say
   how much of the two cores the runs got on a shared machine (wall time above CPU time: waiting for a core).

Small sizes (``--linear-side 10 --baseline-setups 10 --time-setups-side 2 --duration-s 0.2``) check that
the script runs (tests/test_benches.py).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_info

from rig.core.procs import one_thread_each
from rig.model import car_from_dict, car_to_dict, load_car
from rig.study import SweepOptions, parse_vary, run_sweep
from rig.study import metrics as mx
from rig.study.params import grid
from rig.study.sweep import _assemble, _state_spaces, sweep_frfs

CAR = Path(__file__).resolve().parents[1] / "configs" / "cars" / "champcar_street.yaml"
METRICS = ("peak_heave", "peak_pitch", "cplv_front", "cplv_rear")


def baseline(car, paths, values, opts: SweepOptions) -> np.ndarray:
    """Per-setup direct FRFs by np.linalg.solve and the same metrics."""
    outputs = mx.outputs_for(METRICS)
    x, _ = _assemble(car, paths, values, outputs, ["heave"])
    f = opts.f_hz
    w = 2 * np.pi * f
    jw = 1j * w[:, None, None]
    out = np.empty((len(values), len(METRICS)))
    for s in range(len(values)):
        m, c, k, b = x["M"][s], x["C"][s], x["K"][s], x["B"][s]
        u = x["U0"][s] + jw * x["U1"][s]  # (F, m, 1)
        q = np.linalg.solve(-(w[:, None, None] ** 2) * m + jw * c + k, b @ u)
        o = x["Oq"][s] + jw * x["Ov"][s] - (w[:, None, None] ** 2) * x["Oa"][s]
        y = o @ q + x["Ou"][s] @ u  # (F, p, 1)
        h = np.moveaxis(y, 0, -1)[None]  # (1, p, 1, F)
        q0 = np.linalg.solve(k, x["G"][s])
        static = {o_[5:]: float(x["Oq"][s][i] @ q0) for i, o_ in enumerate(outputs) if o_.startswith("f_cp_")}
        out[s] = mx.metrics_from_frf(
            h, f, outputs=outputs, metrics=METRICS, inp=opts.input,
            static_n={key: np.array([v]) for key, v in static.items()}, gain=np.ones(1),
            wheelbase_m=np.array([car.wheelbase_m]),
        )[0]  # fmt: skip
    return out


def eig_matmul_frfs(x: dict[str, np.ndarray], w: np.ndarray) -> np.ndarray:
    """The baseline: H (setups, outputs, inputs, freq) by eigendecomposition of each full state space and
    batched matrix products over frequency."""
    a, b, c, d = _state_spaces(x)  # B and D carry the input combinations [U0, U1]
    k = b.shape[-1] // 2
    s_count, p, n = c.shape
    lam, v = np.linalg.eig(a)
    vinv = np.linalg.inv(v)
    cv, vb = c @ v, vinv @ b  # (s, p, N), (s, N, 2k)
    res = cv[:, :, None, :, None] * np.moveaxis(vb, 2, 1)[:, None, :, :, None]  # (s, p, 2k, N, 1)
    res = res.reshape(s_count, p * 2 * k, n)
    pole = 1.0 / (1j * w[None, None, :] - lam[:, :, None])  # (s, N, F)
    h = (res @ pole).reshape(s_count, p, 2, k, len(w))
    jw = 1j * w
    return h[:, :, 0] + h[:, :, 1] * jw + d[..., :k, None] + d[..., k:, None] * jw


def bench_frf(car, params, opts: SweepOptions, chunk: int, repeat: int) -> dict:
    outputs = mx.outputs_for(METRICS)
    paths = [p.path for p in params]
    values = grid(params)
    x, assembly = _assemble(car, paths, values, outputs, ["heave"])
    w = 2 * np.pi * opts.f_hz
    parts = [(s0, min(s0 + chunk, len(values))) for s0 in range(0, len(values), chunk)]
    pieces = [({k: v[s0:s1] for k, v in x.items()}, values[s0:s1], s0) for s0, s1 in parts]

    methods = set()

    def rig(xs, vs, s0, method="auto"):
        h, how = sweep_frfs(xs, vs, opts.f_hz, paths=paths, offset=s0, method=method)
        if method == "auto":
            methods.add(how)
        return h

    runs = {
        "rig": rig,
        "modal": lambda xs, vs, s0: rig(xs, vs, s0, "modal"),
        "base": lambda xs, vs, s0: eig_matmul_frfs(xs, w),
    }
    best = dict.fromkeys(runs, float("inf"))
    out = {}
    for _ in range(repeat):  # interleaved, so that a change of machine load hits all three alike
        for name, fn in runs.items():
            t0 = time.perf_counter()
            out[name] = np.concatenate([fn(*piece) for piece in pieces])
            best[name] = min(best[name], time.perf_counter() - t0)
    t_rig, t_modal, t_base = best["rig"], best["modal"], best["base"]
    h, h_modal, h_base = out["rig"], out["modal"], out["base"]
    peak = np.max(np.abs(h_base), axis=-1, keepdims=True)
    return {
        "setups": len(values),
        "n_freq": len(w),
        "outputs": list(outputs),
        "chunk": chunk,
        "assembly": assembly,
        "rig_methods": sorted(methods),
        "baseline_eig_matmul_s": t_base,
        "rig_modal_s": t_modal,
        "rig_s": t_rig,
        "ratio_vs_eig_matmul": t_base / t_rig,
        "ratio_modal_vs_eig_matmul": t_base / t_modal,
        "max_rel_diff_vs_eig_matmul": float(np.max(np.abs(h - h_base) / peak)),
        "max_rel_diff_modal_vs_eig_matmul": float(np.max(np.abs(h_modal - h_base) / peak)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--linear-side", type=int, default=100, help="linear setups = side^2 (default 10,000)")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--baseline-setups", type=int, default=1000)
    ap.add_argument("--time-setups-side", type=int, default=10, help="setups = side^3 (default 1000)")
    ap.add_argument("--duration-s", type=float, default=2.0)
    ap.add_argument("--dt-s", type=float, default=1e-3)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    car = load_car(CAR)
    side = args.linear_side
    params = [
        parse_vary(car, f"front_damping=1000:20000:{side}"),
        parse_vary(car, f"rear_damping=1000:20000:{side}"),
    ]
    opts = SweepOptions(metrics=METRICS, n_freq=500)
    frf = bench_frf(car, params, opts, 500, args.repeat)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = run_sweep(car, params, opts)
        times.append(time.perf_counter() - t0)
    nb = min(args.baseline_setups, len(res.values))
    t0 = time.perf_counter()
    ref = baseline(car, res.paths, res.values[:nb], opts)
    t_base = (time.perf_counter() - t0) * len(res.values) / nb
    linear = {
        "setups": len(res.values),
        "n_freq": opts.n_freq,
        "metrics": list(METRICS),
        "sweep_s": min(times),
        "sweep_s_runs": times,
        "assembly": res.assembly,
        "baseline_solve_loop_s": t_base,
        "baseline_setups_timed": nb,
        "speedup_vs_solve_loop": t_base / min(times),
        "max_rel_diff_vs_baseline": float(np.max(np.abs(ref - res.metrics[:nb]) / np.abs(ref))),
        "target_s": 5.0,
        "meets_target": min(times) <= 5.0,
    }

    tree = car_to_dict(car)
    tree["elements"] = [
        {"type": "bilinear_damper", "corner": "all", "bump_n_s_per_m": 800.0, "rebound_n_s_per_m": 2400.0}
    ]
    nl = car_from_dict(tree, "bench_nonlinear.yaml")
    n = args.time_setups_side
    tparams = [
        parse_vary(nl, f"front_damping=4000:12000:{n}"),
        parse_vary(nl, f"rear_damping=3000:9000:{n}"),
        parse_vary(nl, f"elements.0.rebound_n_s_per_m=1000:4000:{n}"),
    ]
    topts = SweepOptions(metrics=METRICS, duration_s=args.duration_s, dt_s=args.dt_s)
    run_sweep(nl, [parse_vary(nl, "front_damping=4000,5000")], topts)  # warm-up (imports, first calls)
    with one_thread_each():
        blas_threads = sorted({pool["num_threads"] for pool in threadpool_info()})
        t0, c0 = time.perf_counter(), time.process_time()
        serial = run_sweep(nl, tparams, topts)
        t_serial, cpu_serial = time.perf_counter() - t0, time.process_time() - c0
    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = LocalCluster(
        host="127.0.0.1", protocol="tcp://", n_workers=args.workers, threads_per_worker=1,
        processes=True, dashboard_address=None,
    )  # fmt: skip
    with Client(cluster) as client:
        client.wait_for_workers(args.workers)
        t_start = time.perf_counter() - t0
        cpu0 = client.run(time.process_time)
        t0 = time.perf_counter()
        dask_res = run_sweep(nl, tparams, topts, scheduler=cluster.scheduler_address)
        t_dask = time.perf_counter() - t0
        cpu1 = client.run(time.process_time)
    cluster.close()
    timed = {
        "setups": len(serial.values),
        "method": serial.method,
        "duration_s_each": args.duration_s,
        "dt_s": args.dt_s,
        "serial_s": t_serial,
        "serial_blas_threads": blas_threads,
        "serial_cpu_s": cpu_serial,
        "dask_s": t_dask,
        "dask_worker_cpu_s": [cpu1[w] - cpu0[w] for w in cpu0],
        "dask_workers": args.workers,
        "cluster_start_s": t_start,
        "speedup_on_dask": t_serial / t_dask,
        "speedup_on_dask_with_cluster_start": t_serial / (t_dask + t_start),
        "identical_to_serial": bool(np.array_equal(serial.metrics, dask_res.metrics)),
        "scheduler": dask_res.scheduler,
    }
    print(
        json.dumps(
            {
                "cpu_count": os.cpu_count(),
                "load_avg_1min": os.getloadavg()[0],
                "frf": frf,
                "linear": linear,
                "time_domain": timed,
            }
        )
    )


if __name__ == "__main__":
    main()
