"""Setup sweeps: evaluate many variants of one car, batched (linear) or simulated (non-linear), serially or
on Dask.

Linear cars (``method="frf"``): the model matrices of a chunk of setups are assembled without one model
build per setup. For each parameter the model is built once per distinct value (the others at the start
values); a setup's matrices are ``X_start + sum_i (X(p_i) - X_start)`` for every matrix ``X`` (M, C, K, B,
G, output maps, input vectors). That is exact when the parameters act on different elements (front and
rear dampers, springs, bars, masses) and is verified on sample setups against full builds; if it does not
hold (motion ratio and damper of the same corner, say) every setup is built. Then the state spaces (seed
000's form, ``rig.model.model``), restricted exactly to the states the input reaches (an invariant subspace
of every setup's A, verified), output rows that are equal in every setup computed once (left and right
contact loads of a symmetric car under heave), the FRFs and the metrics (:mod:`rig.study.metrics`). The
FRFs of a family affine in the parameters (a damper sweep: a few rank-one changes of C) come from exact
interpolation of Cramer's rational form (:func:`rig.model.frf.frf_affine_family`); otherwise by batched
modal superposition (:func:`rig.model.frf.frf_batch_modal`).

Stability: every setup's poles (eigenvalues of A) must have ``Re < -1e-9 |lambda|``; otherwise the sweep
raises a one-line :class:`rig.errors.ConfigError` naming the first unstable setup.

Cars with non-linear elements (``method="time"``): each setup is simulated (:func:`rig.model.simulate.
simulate`, the rig's own stepper) for ``duration_s`` with the swept sine or the ISO road of
:mod:`rig.study.metrics` and the metrics are taken from the record.

Work is split into fixed chunks of setups; the serial run and the Dask run evaluate the same chunks with
the same function, so their results are identical.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from rig.core.procs import one_thread_each
from rig.errors import ConfigError
from rig.model import CarConfig, build_model
from rig.model.frf import (
    frf_affine_family,
    frf_batch_modal,
    input_vectors,
    invariant_basis,
    output_rows,
)
from rig.model.simulate import make_inputs, simulate
from rig.model.statespace import state_space
from rig.study import metrics as mx
from rig.study.params import Param, apply

Progress = Callable[[int, int], None]
_KEYS = ("M", "C", "K", "B", "G", "Oq", "Ov", "Oa", "Ou", "U0", "U1", "geo")


@dataclass(frozen=True, kw_only=True)
class SweepOptions:
    """What to compute. Frequencies ``n_freq`` log-spaced in [f_min_hz, f_max_hz] (FRF metrics; the
    sweep band of the time-domain input too). ``method``: auto (time domain when the car has non-linear
    elements) | frf | time. ``chunk``: setups per task (default 500 for FRF, 20 for time domain)."""

    input: mx.InputSpec = field(default_factory=lambda: mx.InputSpec("heave"))
    metrics: tuple[str, ...] = ("peak_heave", "peak_pitch")
    f_min_hz: float = 0.5
    f_max_hz: float = 20.0
    n_freq: int = 500
    method: str = "auto"
    duration_s: float = 2.0
    dt_s: float = 1e-3
    seed: int = 0
    chunk: int | None = None

    @property
    def f_hz(self) -> np.ndarray:
        return np.geomspace(self.f_min_hz, self.f_max_hz, self.n_freq)

    def check(self) -> None:
        if not (0 < self.f_min_hz < self.f_max_hz) or self.n_freq < 2:
            raise ConfigError(
                f"frequency band: need 0 < fmin < fmax and n >= 2, got {self.f_min_hz:g}, "
                f"{self.f_max_hz:g}, {self.n_freq}"
            )
        if self.method not in ("auto", "frf", "time"):
            raise ConfigError(f"--method: expected auto, frf or time, got {self.method!r}")
        if self.method != "frf" and not (self.dt_s > 0 and self.duration_s >= 4 * self.dt_s):
            raise ConfigError(f"--duration-s/--dt-s: need dt > 0 and duration >= 4 dt, got {self.duration_s}")
        if self.method != "frf" and self.f_max_hz >= 0.5 / self.dt_s:
            raise ConfigError(f"--fmax {self.f_max_hz:g} Hz: must be below Nyquist {0.5 / self.dt_s:g} Hz")


@dataclass(frozen=True)
class SweepResult:
    """Values (setups, params) in SI, metrics (setups, metrics), and the start setup's values/metrics;
    how they were computed (``method`` frf | time, ``assembly`` of the FRF path, where the chunks ran,
    the wall time and the chunking). Its JSON summary is :func:`rig.study.report.summary`."""

    car: CarConfig
    params: tuple[Param, ...]
    values: np.ndarray
    metric_names: tuple[str, ...]
    metrics: np.ndarray
    start_values: np.ndarray
    start_metrics: np.ndarray
    options: SweepOptions
    method: str
    assembly: str
    scheduler: str
    wall_s: float
    chunks: int
    chunk_size: int

    @property
    def paths(self) -> list[str]:
        return [p.path for p in self.params]

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(p.values) for p in self.params)


@dataclass(frozen=True)
class SweepTask:
    """What every chunk of a sweep shares (pure and picklable, sent once per Dask task): the car, the
    swept parameter paths, the options and the resolved method (frf | time)."""

    car: CarConfig
    paths: tuple[str, ...]
    options: SweepOptions
    method: str


def resolve_method(car: CarConfig, options: SweepOptions) -> str:
    if "full7" not in car.kinds:
        raise ConfigError(f"{car.path}: kind: a setup study needs the full7 model, car has {car.kinds}")
    if options.method != "auto":
        return options.method
    return "frf" if build_model(car, "full7").is_linear else "time"


# ------------------------------------------------------------------------------------ linear (FRF) path


@dataclass(frozen=True)
class _Build:
    """What the model builds of one FRF-path chunk share: the car, the swept parameter paths, the model
    outputs and the named inputs."""

    car: CarConfig
    paths: tuple[str, ...]
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]

    def arrays(self, values: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The second-order matrices of the (linearised) full7 model the FRF path needs, of the car with
        the paths set to ``values`` (None: the car as it is)."""
        car = self.car if values is None else apply(self.car, self.paths, values)
        m = build_model(car, "full7").linearised()
        rows = output_rows(m, self.outputs)
        u0, u1 = input_vectors(m, self.inputs)
        geo = np.array([car.a_m, car.b_m, car.track_front_m, car.track_rear_m])
        return {
            "M": m.M, "C": m.C, "K": m.K, "B": m.B, "G": m.G,
            "Oq": m.Oq[rows], "Ov": m.Ov[rows], "Oa": m.Oa[rows], "Ou": m.Ou[rows],
            "U0": u0, "U1": u1, "geo": geo,
        }  # fmt: skip


def _assemble(
    car: CarConfig, paths: Sequence[str], values: np.ndarray, outputs: Sequence[str], inputs: Sequence[str]
) -> tuple[dict[str, np.ndarray], str]:
    """Stacked arrays (setups, ...) for ``values`` (setups, params): additive assembly, verified."""
    build = _Build(car, tuple(paths), tuple(outputs), tuple(inputs))
    if len(values) <= 3:
        return _per_setup(build, values), "per-setup"
    base = build.arrays()
    start = np.array([_current(car, p) for p in paths])
    stacked = {k: np.broadcast_to(v, (len(values), *v.shape)).copy() for k, v in base.items()}
    for i in range(len(paths)):
        uniq, inv = np.unique(values[:, i], return_inverse=True)
        deltas = _deltas(build, base, start, i, uniq)
        for k in _KEYS:
            stacked[k] += deltas[k][inv]
    picks = sorted({0, len(values) // 2, len(values) - 1})
    for s in picks:
        direct = build.arrays(values[s])
        for k in _KEYS:
            scale = max(float(np.max(np.abs(direct[k]))), 1e-300)
            if np.max(np.abs(direct[k] - stacked[k][s])) > 1e-10 * scale:
                return _per_setup(build, values), "per-setup"
    return stacked, "additive"


def _deltas(
    build: _Build, base: dict[str, np.ndarray], start: np.ndarray, i: int, uniq: np.ndarray
) -> dict[str, np.ndarray]:
    """``X(p_i = v) - X_start`` (``base``: the start's arrays) for each distinct value ``v`` of parameter
    ``i``: from the two end builds when the matrices are affine in the parameter (checked at a middle
    value), else one build per value."""

    def delta(val: float) -> dict[str, np.ndarray]:
        vals = start.copy()
        vals[i] = val
        arr = build.arrays(vals)
        return {k: arr[k] - base[k] for k in _KEYS}

    if len(uniq) == 1:
        return {k: v[None] for k, v in delta(uniq[0]).items()}
    lo, hi = delta(uniq[0]), delta(uniq[-1])
    frac = (uniq - uniq[0]) / (uniq[-1] - uniq[0])
    affine = {k: lo[k][None] + np.multiply.outer(frac, hi[k] - lo[k]) for k in _KEYS}
    if len(uniq) == 2:
        return affine
    mid = len(uniq) // 2
    check = delta(uniq[mid])
    for k in _KEYS:
        scale = max(float(np.max(np.abs(base[k]))), 1e-300)
        if np.max(np.abs(check[k] - affine[k][mid])) > 1e-11 * scale:
            per = [delta(v) for v in uniq]
            return {kk: np.stack([d[kk] for d in per]) for kk in _KEYS}
    return affine


def _per_setup(build: _Build, values: np.ndarray) -> dict[str, np.ndarray]:
    """Stacked arrays (setups, ...) from one model build per setup."""
    arrs = [build.arrays(v) for v in values]
    return {k: np.stack([a[k] for a in arrs]) for k in _KEYS}


def _current(car: CarConfig, path: str) -> float:
    from rig.study.params import numeric_paths

    return numeric_paths(car)[path]


def _state_spaces(x: dict[str, np.ndarray]) -> tuple[np.ndarray, ...]:
    """Batched ``A, B U, C, D U`` (:func:`rig.model.statespace.state_space` of the input combinations
    ``U = [U0, U1]``: B and D are linear in the input map, so ``B U`` and ``Ou U`` go in)."""
    u = np.concatenate([x["U0"], x["U1"]], axis=-1)  # (s, m, 2k)
    return tuple(state_space(x["M"], x["C"], x["K"], x["B"] @ u, x["Oq"], x["Ov"], x["Oa"], x["Ou"] @ u))


def _split(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(T, T')``: an orthonormal basis T invariant under every A that holds the states the inputs ``b``
    reach (:func:`rig.model.frf.invariant_basis`; a heave input on a symmetric car reaches 8 of 14) and its
    complement T'; verified on every setup. None if T is the whole space or the check fails."""
    s_count, n = a.shape[:2]
    picks = sorted({0, s_count - 1, s_count // 2})
    t = invariant_basis([a[0]] + [a[i] - a[0] for i in picks[1:]], np.hstack([b[i] for i in picks]))
    r = t.shape[1]
    if r == n:
        return None
    full, _ = np.linalg.qr(np.hstack([t, np.eye(n)]))
    tc = full[:, r:n]
    scale = np.max(np.abs(a))
    if np.max(np.abs(tc.T @ a @ t)) > 1e-10 * scale or np.max(np.abs(tc.T @ b)) > 1e-10 * np.max(np.abs(b)):
        return None
    return t, tc


def _poles(a: np.ndarray, split: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
    """Eigenvalues (setups, N) of every A. In the basis [T, T'] of :func:`_split` A is block upper
    triangular, so its poles are those of ``T^T A T`` and ``T'^T A T'`` (two smaller problems)."""
    if split is None:
        return np.linalg.eigvals(a)
    t, tc = split
    return np.concatenate([np.linalg.eigvals(t.T @ a @ t), np.linalg.eigvals(tc.T @ a @ tc)], axis=1)


def _distinct_rows(c: np.ndarray, d: np.ndarray) -> tuple[list[int], np.ndarray]:
    """Output rows that differ in some setup (a symmetric car under a symmetric input gives equal left and
    right contact loads): the rows to compute and, for every row, the computed row it equals."""
    keep: list[int] = []
    inverse = np.empty(c.shape[1], dtype=int)
    for i in range(c.shape[1]):
        for j, r in enumerate(keep):
            sc = max(float(np.max(np.abs(c[:, r]))), float(np.max(np.abs(d[:, r]))), 1e-300)
            if (
                np.max(np.abs(c[:, i] - c[:, r])) <= 1e-13 * sc
                and np.max(np.abs(d[:, i] - d[:, r])) <= 1e-13 * sc
            ):
                inverse[i] = j
                break
        else:
            inverse[i] = len(keep)
            keep.append(i)
    return keep, inverse


def _check_stable(lam: np.ndarray, paths: Sequence[str], values: np.ndarray, offset: int) -> None:
    bad = np.any(lam.real >= -1e-9 * np.abs(lam), axis=1)
    if bad.any():
        s = int(np.flatnonzero(bad)[0])
        worst = lam[s][np.argmax(lam[s].real)]
        setup = ", ".join(f"{p}={v:g}" for p, v in zip(paths, values[s], strict=True))
        raise ConfigError(
            f"sweep: {int(bad.sum())} setups of this chunk are unstable or undamped, e.g. "
            f"{_label(offset, s)} ({setup}): pole {worst.real:+.3g}{worst.imag:+.3g}j rad/s; narrow the range"
        )


def _label(offset: int, s: int) -> str:
    return "the start setup" if offset < 0 else f"setup {offset + s}"


def _static_loads(x: dict[str, np.ndarray], outputs: Sequence[str]) -> dict[str, np.ndarray]:
    """Static contact-patch loads (N) per setup from gravity (``static_corner_loads_n`` batched)."""
    q0 = np.linalg.solve(x["K"], x["G"][..., None])[..., 0]
    y0 = np.einsum("spn,sn->sp", x["Oq"], q0)
    return {o[5:]: y0[:, i] for i, o in enumerate(outputs) if o.startswith("f_cp_")}


def sweep_frfs(
    x: dict[str, np.ndarray],
    values: np.ndarray,
    f_hz: np.ndarray,
    *,
    paths: Sequence[str],
    offset: int = 0,
    method: str = "auto",
) -> tuple[np.ndarray, str]:
    """FRFs (setups, outputs, inputs, freq) of the assembled setups ``x`` at ``values`` (setups, params),
    after the stability check, and how: ``affine`` (:func:`rig.model.frf.frf_affine_family`, e.g. a damper
    sweep) when it applies, else ``modal`` (batched modal superposition on the reachable states);
    ``method="modal"`` forces the latter."""
    a, b, c, d = _state_spaces(x)
    split = _split(a, b)
    _check_stable(_poles(a, split), paths, values, offset)
    if split is not None:  # exact restriction to the reachable states (T is invariant under every A)
        t = split[0]
        a, b, c = t.T @ a @ t, t.T @ b, c @ t
    rows, inverse = _distinct_rows(c, d)
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    k = x["U0"].shape[-1]
    e0 = np.vstack([np.eye(k), np.zeros((k, k))])
    e1 = np.vstack([np.zeros((k, k)), np.eye(k)])
    c, d = c[:, rows], d[:, rows]
    h = frf_affine_family(a, b, c, d, e0, e1, values, w) if method == "auto" else None
    if h is not None:
        return h[:, inverse], "affine"
    return frf_batch_modal(a, b, c, d, e0, e1, w)[:, inverse], "modal"


def evaluate_frf(
    car: CarConfig, paths: Sequence[str], values: np.ndarray, options: SweepOptions, *, offset: int = 0
) -> tuple[np.ndarray, str]:
    """Metrics (setups, metrics) of the linear(ised) car at ``values`` (setups, params), and the assembly."""
    outputs = mx.outputs_for(options.metrics)
    inp = options.input
    x, how = _assemble(car, paths, np.atleast_2d(values), outputs, inp.frf_inputs)
    f = options.f_hz
    h, _ = sweep_frfs(x, np.atleast_2d(values), f, paths=paths, offset=offset)
    geo = x["geo"]
    gain = np.array([mx.input_gain(inp, *g) for g in geo])
    out = mx.metrics_from_frf(
        h,
        f,
        outputs=outputs,
        metrics=options.metrics,
        inp=inp,
        static_n=_static_loads(x, outputs),
        gain=gain,
        wheelbase_m=geo[:, 0] + geo[:, 1],
    )
    return out, how


# ------------------------------------------------------------------------------------ time-domain path


def record_inputs(car: CarConfig, model, options: SweepOptions) -> tuple[np.ndarray, list[np.ndarray]]:
    """Model inputs (inputs x time) of the study input on ``model`` and the FRF reference signal(s)."""
    inp = options.input
    n = round(options.duration_s / options.dt_s)
    t = np.arange(n) * options.dt_s
    groups = [name for name in model.input_names if name.startswith("zr_")]
    if inp.kind == "iso8608":
        zr = mx.iso_tracks(
            inp, n, options.dt_s, options.f_min_hz, options.f_max_hz, car.wheelbase_m, seed=options.seed
        )
        refs = [zr[0], zr[1]]
    else:
        g = mx.input_gain(inp, car.a_m, car.b_m, car.track_front_m, car.track_rear_m)
        z = mx.swept_signal(inp, t, options.f_min_hz, options.f_max_hz, g)
        u0, _ = input_vectors(model, [inp.kind])
        zr = np.stack([u0[model.input_index(gname), 0] * z for gname in groups])
        refs = [z]
    return make_inputs(model, zr, options.dt_s), refs


def evaluate_time(
    car: CarConfig, paths: Sequence[str], values: np.ndarray, options: SweepOptions, *, offset: int = 0
) -> np.ndarray:
    """Metrics (setups, metrics) by time-domain simulation of each setup (module docstring), with one BLAS
    thread (the 14-state step is far too small to gain from more; :func:`rig.core.procs.one_thread_each`)."""
    with one_thread_each():
        return _evaluate_time(car, paths, values, options, offset=offset)


def _evaluate_time(
    car: CarConfig, paths: Sequence[str], values: np.ndarray, options: SweepOptions, *, offset: int
) -> np.ndarray:
    outputs = mx.outputs_for(options.metrics)
    out = np.empty((len(values), len(options.metrics)))
    for s, vals in enumerate(np.atleast_2d(values)):
        variant = apply(car, paths, vals)
        model = build_model(variant, "full7")
        u, refs = record_inputs(variant, model, options)
        y = simulate(model, u, options.dt_s)
        rows = [model.output_index(o) for o in outputs]
        rec = dict(zip(outputs, y[rows], strict=True))
        if (
            not np.all(np.isfinite(y[rows]))
            or np.max(np.abs(rec.get("z_s", y[model.output_index("z_s")]))) > 1
        ):
            setup = ", ".join(f"{p}={v:g}" for p, v in zip(paths, vals, strict=True))
            raise ConfigError(
                f"sweep: {_label(offset, s)} ({setup}) is unstable in simulation (body motion diverges); "
                f"narrow the range or reduce --dt-s"
            )
        out[s] = mx.metrics_from_record(
            rec,
            refs,
            metrics=options.metrics,
            fs_hz=1.0 / options.dt_s,
            f1_hz=options.f_min_hz,
            f2_hz=options.f_max_hz,
            static_n=model.static_corner_loads_n(),
        )
    return out


def evaluate_chunk(task: SweepTask, values: np.ndarray, offset: int) -> tuple[np.ndarray, str]:
    """One task: metrics of ``values`` (setups, params; setup ``offset`` of the sweep first, -1 for the
    start setup) by the task's method, and the assembly; pure and picklable."""
    car, paths, options = task.car, task.paths, task.options
    if task.method == "frf":
        return evaluate_frf(car, paths, values, options, offset=offset)
    return evaluate_time(car, paths, values, options, offset=offset), "per-setup"


# ------------------------------------------------------------------------------------ running


def chunks(n_setups: int, size: int) -> list[tuple[int, int]]:
    return [(s, min(s + size, n_setups)) for s in range(0, n_setups, size)]


def run_sweep(
    car: CarConfig,
    params: Sequence[Param],
    options: SweepOptions,
    *,
    values: np.ndarray | None = None,
    scheduler: str | None = None,
    workers: int = 2,
    processes: bool = True,
    progress: Progress | None = None,
) -> SweepResult:
    """Evaluate every setup (default: the full factorial of ``params``) and the start setup.

    ``scheduler``: None (serial, in process), ``"local"`` (a loopback ``LocalCluster`` of ``workers``),
    or a Dask scheduler address ``tcp://HOST:PORT``. ``progress(done, total)`` is called per chunk.
    """
    from rig.study.params import grid

    options.check()
    if not params:
        raise ConfigError("sweep: nothing to vary (give at least one --vary NAME=LO:HI:N)")
    method = resolve_method(car, options)
    vals = grid(params) if values is None else np.atleast_2d(np.asarray(values, dtype=float))
    task = SweepTask(car, tuple(p.path for p in params), options, method)
    size = options.chunk or (500 if method == "frf" else 20)
    tasks = chunks(len(vals), size)
    t0 = time.perf_counter()
    start_values = np.array([_current(car, p) for p in task.paths])
    start_metrics, _ = evaluate_chunk(task, start_values[None], -1)
    if scheduler is None:
        parts = []
        for s0, s1 in tasks:
            parts.append(evaluate_chunk(task, vals[s0:s1], s0))
            if progress:
                progress(s1, len(vals))
        where = "serial"
    else:
        from rig.study.distributed import map_chunks

        parts, where = map_chunks(
            evaluate_chunk,
            [(task, vals[s0:s1], s0) for s0, s1 in tasks],
            sizes=[s1 - s0 for s0, s1 in tasks],
            scheduler=scheduler,
            workers=workers,
            processes=processes,
            progress=progress,
        )
    metrics = np.concatenate([p[0] for p in parts]) if parts else np.empty((0, len(options.metrics)))
    assembly = "+".join(sorted({p[1] for p in parts}))
    return SweepResult(
        car=car,
        params=tuple(params),
        values=vals,
        metric_names=options.metrics,
        metrics=metrics,
        start_values=start_values,
        start_metrics=start_metrics[0],
        options=options,
        method=method,
        assembly=assembly,
        scheduler=where,
        wall_s=time.perf_counter() - t0,
        chunks=len(tasks),
        chunk_size=size,
    )
