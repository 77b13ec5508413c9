"""Least-squares fit of the Magic Formula to tyre test data (issue 9; seed 000 Fig 1).

Data: a CSV of slip angle, normal load and lateral force, optionally camber, slip ratio and longitudinal force
(:func:`read_tire_csv`). The fit (:func:`fit_tire`) minimises the force residuals of
:class:`rig.track.tire.PacejkaTire` (``Fy``, plus ``Fx`` when given, both in N, equal weights) with
``scipy.optimize.least_squares`` (trust-region reflective, bounds keeping C in (0, 2], E <= 1 and peak
friction and stiffness positive). Parameter standard errors come from the Jacobian at the solution under the
usual assumption of independent residuals of equal variance:

    ``cov = s^2 (J^T J)^-1``, ``s^2 = sum(r^2) / (m - n)`` (m residuals, n parameters),

computed through the SVD of ``J`` (pseudo-inverse, so a non-identifiable direction shows up as a huge error
rather than a crash). The fit reports RMS residual and ``R^2 = 1 - SS_res / SS_tot`` per force channel.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from rig.errors import ConfigError
from rig.track.tire import MFCombined, MFLateral, MFLongitudinal, PacejkaTire

#: CSV columns: required, then optional; ``*_deg`` columns are accepted instead of ``*_rad`` and converted.
REQUIRED_COLUMNS = ("slip_angle_rad", "fz_n", "fy_n")
OPTIONAL_COLUMNS = ("camber_rad", "slip_ratio", "fx_n")
_DEG_ALIASES = {"slip_angle_deg": "slip_angle_rad", "camber_deg": "camber_rad"}

LATERAL_PARAMS = ("pcy1", "pdy1", "pdy2", "pey1", "pey2", "pky1", "pky2", "phy1", "pvy1")
CAMBER_PARAMS = ("pdy3", "pky3", "pvy3")
LONGITUDINAL_PARAMS = ("pcx1", "pdx1", "pdx2", "pex1", "pkx1", "phx1", "pvx1")
COMBINED_PARAMS = ("rbx1", "rbx2", "rby1", "rby2")

_BOUNDS = {
    "pcy1": (0.05, 2.0),
    "pcx1": (0.05, 2.0),
    "pdy1": (1e-3, 10.0),
    "pdx1": (1e-3, 10.0),
    "pky1": (1e-3, 1e3),
    "pkx1": (1e-3, 1e3),
    "pky2": (0.05, 20.0),
    "pey1": (-20.0, 1.0),
    "pex1": (-20.0, 1.0),
    "rbx1": (0.0, 200.0),
    "rby1": (0.0, 200.0),
    "rbx2": (0.0, 200.0),
    "rby2": (0.0, 200.0),
}
_SECTION_OF = {
    **{f.name: "lateral" for f in dataclasses.fields(MFLateral)},
    **{f.name: "longitudinal" for f in dataclasses.fields(MFLongitudinal)},
    **{f.name: "combined" for f in dataclasses.fields(MFCombined)},
}


@dataclasses.dataclass(frozen=True)
class TireData:
    """Tyre test points (1-D arrays of equal length, SI, our sign conventions: see :mod:`rig.track.tire`).

    ``fx_n`` is None when the data has no longitudinal force; ``camber_rad`` and ``slip_ratio`` are zeros
    when absent.
    """

    slip_angle_rad: np.ndarray
    fz_n: np.ndarray
    fy_n: np.ndarray
    camber_rad: np.ndarray
    slip_ratio: np.ndarray
    fx_n: np.ndarray | None = None
    source: str = "<memory>"

    @property
    def n_points(self) -> int:
        return int(self.fz_n.size)


def tire_data(
    slip_angle_rad: Sequence[float] | np.ndarray,
    fz_n: Sequence[float] | np.ndarray,
    fy_n: Sequence[float] | np.ndarray,
    *,
    camber_rad: Sequence[float] | np.ndarray | None = None,
    slip_ratio: Sequence[float] | np.ndarray | None = None,
    fx_n: Sequence[float] | np.ndarray | None = None,
    source: str = "<memory>",
) -> TireData:
    """A validated :class:`TireData` from arrays (same length, finite; ``fx_n`` needs ``slip_ratio``)."""
    cols = {"slip_angle_rad": slip_angle_rad, "fz_n": fz_n, "fy_n": fy_n}
    for name, value in (("camber_rad", camber_rad), ("slip_ratio", slip_ratio), ("fx_n", fx_n)):
        if value is not None:
            cols[name] = value
    if "fx_n" in cols and "slip_ratio" not in cols:
        raise ConfigError(f"{source}: column fx_n needs a slip_ratio column")
    arrays = {k: np.asarray(v, float).reshape(-1) for k, v in cols.items()}
    n = arrays["fz_n"].size
    for name, arr in arrays.items():
        if arr.size != n:
            raise ConfigError(f"{source}: column {name}: expected {n} values, got {arr.size}")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ConfigError(f"{source}: column {name}: non-finite value at index {bad[0]}")
    zeros = np.zeros(n)
    return TireData(
        slip_angle_rad=arrays["slip_angle_rad"],
        fz_n=arrays["fz_n"],
        fy_n=arrays["fy_n"],
        camber_rad=arrays.get("camber_rad", zeros),
        slip_ratio=arrays.get("slip_ratio", zeros),
        fx_n=arrays.get("fx_n"),
        source=source,
    )


def read_tire_csv(path: str | Path) -> TireData:
    """Read tyre test data: ``#`` comment lines, one header line, then numeric rows.

    Columns (any order, extra columns ignored): ``slip_angle_rad`` (or ``slip_angle_deg``), ``fz_n``,
    ``fy_n``; optional ``camber_rad`` (or ``camber_deg``), ``slip_ratio``, ``fx_n``. Errors are one line
    naming the file and line: a missing column, a non-numeric or non-finite value, a short row, too few rows.
    """
    p = str(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            lines = list(enumerate(fh, start=1))
    except OSError as err:
        raise ConfigError(f"{p}: cannot read tyre data: {err.strerror or err}") from err
    rows = [(no, line) for no, line in lines if line.strip() and not line.lstrip().startswith("#")]
    if not rows:
        raise ConfigError(f"{p}: no header line (expected columns {', '.join(REQUIRED_COLUMNS)})")
    parsed = list(csv.reader([line for _, line in rows]))
    header = [h.strip() for h in parsed[0]]
    index: dict[str, tuple[int, float]] = {}
    for i, name in enumerate(header):
        target, scale = (_DEG_ALIASES[name], math.pi / 180.0) if name in _DEG_ALIASES else (name, 1.0)
        if target in REQUIRED_COLUMNS + OPTIONAL_COLUMNS:
            if target in index:
                raise ConfigError(f"{p}: line {rows[0][0]}: column {target} given twice (as {name})")
            index[target] = (i, scale)
    for name in REQUIRED_COLUMNS:
        if name not in index:
            raise ConfigError(
                f"{p}: line {rows[0][0]}: missing column {name!r}; found: {', '.join(header) or 'nothing'}"
            )
    values = {name: np.empty(len(parsed) - 1) for name in index}
    for k, ((line_no, _), fields) in enumerate(zip(rows[1:], parsed[1:], strict=True)):
        for name, (col, scale) in index.items():
            if col >= len(fields):
                raise ConfigError(
                    f"{p}: line {line_no}: missing value for column {name} ({len(fields)} fields)"
                )
            text = fields[col].strip()
            try:
                x = float(text)
            except ValueError:
                raise ConfigError(
                    f"{p}: line {line_no}: column {name}: expected a number, got {text!r}"
                ) from None
            if not math.isfinite(x):
                raise ConfigError(
                    f"{p}: line {line_no}: column {name}: expected a finite number, got {text!r}"
                )
            values[name][k] = x * scale
    if len(parsed) - 1 < 10:
        raise ConfigError(f"{p}: expected at least 10 data rows, got {len(parsed) - 1}")
    return tire_data(
        values["slip_angle_rad"],
        values["fz_n"],
        values["fy_n"],
        camber_rad=values.get("camber_rad"),
        slip_ratio=values.get("slip_ratio"),
        fx_n=values.get("fx_n"),
        source=p,
    )


@dataclasses.dataclass(frozen=True)
class FitResult:
    """Fitted tyre, the fitted coefficient names/values/standard errors and the goodness of fit."""

    tire: PacejkaTire
    params: tuple[str, ...]
    values: np.ndarray
    std_errors: np.ndarray
    rms_fy_n: float
    r2_fy: float
    rms_fx_n: float | None
    r2_fx: float | None
    n_points: int
    at_bound: tuple[str, ...]
    success: bool
    message: str
    nfev: int

    def coefficient(self, name: str) -> tuple[float, float]:
        """``(value, standard error)`` of a fitted coefficient."""
        i = self.params.index(name)
        return float(self.values[i]), float(self.std_errors[i])

    def report_markdown(self) -> str:
        """A markdown fit report: goodness of fit and a coefficient table with standard errors."""
        lines = [
            f"# Tyre fit: {self.tire.name}",
            "",
            "Magic Formula MF-5.2 (Pacejka 2006, Section 4.3.2), least squares over the force residuals "
            "(scipy.optimize.least_squares, trf).",
            "",
            f"- points: {self.n_points}; function evaluations: {self.nfev}; converged: {self.success} "
            f"({self.message})",
            f"- nominal load fz0_n: {self.tire.fz0_n:g} N (fixed)",
            f"- Fy: RMS residual {self.rms_fy_n:.3f} N, R^2 {self.r2_fy:.6f}",
        ]
        if self.rms_fx_n is not None:
            lines.append(f"- Fx: RMS residual {self.rms_fx_n:.3f} N, R^2 {self.r2_fx:.6f}")
        fz0 = self.tire.fz0_n
        lines.append(
            f"- at fz0: peak mu_y {self.tire.peak_mu_y(fz0):.4f}, cornering stiffness "
            f"{self.tire.cornering_stiffness_n_per_rad(fz0):.1f} N/rad"
        )
        if self.at_bound:
            lines.append(f"- at a bound (standard error not meaningful): {', '.join(self.at_bound)}")
        lines += ["", "| coefficient | value | std error | rel. error |", "| --- | ---: | ---: | ---: |"]
        for name, value, se in zip(self.params, self.values, self.std_errors, strict=True):
            rel = f"{abs(se / value):.2%}" if value != 0 else "-"
            lines.append(f"| {name} | {value:.6g} | {se:.3g} | {rel} |")
        return "\n".join(lines) + "\n"


def _default_params(data: TireData) -> tuple[str, ...]:
    params = LATERAL_PARAMS
    if np.ptp(data.camber_rad) > 0:
        params += CAMBER_PARAMS
    if data.fx_n is not None:
        params += LONGITUDINAL_PARAMS
        combined = (np.abs(data.slip_angle_rad) > 1e-6) & (np.abs(data.slip_ratio) > 1e-6)
        if np.count_nonzero(combined) >= len(COMBINED_PARAMS):
            params += COMBINED_PARAMS
    return params


def _slope_per_n(x: np.ndarray, f: np.ndarray, fz: np.ndarray, limit: float) -> float:
    """Least-squares ``f = k Fz x`` over ``|x| <= limit``: small-slip stiffness per unit load."""
    near = (np.abs(x) <= limit) & (fz > 0)
    den = float(np.sum((fz[near] * x[near]) ** 2))
    return float(np.sum(f[near] * fz[near] * x[near]) / den) if den > 0 else 0.0


def _start(data: TireData, fz0: float) -> PacejkaTire:
    """Starting coefficients from the data: peak friction, small-slip stiffness, typical shape factors."""
    fz = np.maximum(data.fz_n, 1e-9)
    pure_y = np.abs(data.slip_ratio) < 1e-6
    mu_y = float(np.max(np.abs(data.fy_n[pure_y]) / fz[pure_y])) if pure_y.any() else 1.0
    k_y = -_slope_per_n(data.slip_angle_rad[pure_y], data.fy_n[pure_y], data.fz_n[pure_y], 0.03)
    sin_term = math.sin(2.0 * math.atan(0.5))  # pky2 = 2 to start
    lateral = MFLateral(pcy1=1.3, pdy1=max(mu_y, 0.1), pky1=max(k_y / sin_term, 1.0), pky2=2.0)
    if data.fx_n is None:
        return PacejkaTire(fz0_n=fz0, lateral=lateral, name="fit")
    pure_x = np.abs(data.slip_angle_rad) < 1e-6
    mu_x = float(np.max(np.abs(data.fx_n[pure_x]) / fz[pure_x])) if pure_x.any() else 1.0
    k_x = _slope_per_n(data.slip_ratio[pure_x], data.fx_n[pure_x], data.fz_n[pure_x], 0.03)
    longitudinal = MFLongitudinal(pcx1=1.5, pdx1=max(mu_x, 0.1), pkx1=max(k_x, 1.0))
    combined = MFCombined(rbx1=10.0, rbx2=5.0, rby1=10.0, rby2=5.0)
    return PacejkaTire(fz0, lateral, longitudinal, combined, name="fit")


def _with_values(base: PacejkaTire, params: tuple[str, ...], x: np.ndarray) -> PacejkaTire:
    changes: dict[str, dict[str, float]] = {"lateral": {}, "longitudinal": {}, "combined": {}}
    for name, value in zip(params, x, strict=True):
        changes[_SECTION_OF[name]][name] = float(value)
    sections = {
        s: dataclasses.replace(getattr(base, s), **c)
        for s, c in changes.items()
        if getattr(base, s) is not None
    }
    return dataclasses.replace(base, **sections)


def _r2(resid: np.ndarray, y: np.ndarray) -> float:
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    return 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0 else math.nan


def fit_tire(
    data: TireData,
    *,
    initial: PacejkaTire | None = None,
    fz0_n: float | None = None,
    params: Sequence[str] | None = None,
    name: str = "fit",
) -> FitResult:
    """Fit Magic Formula coefficients to ``data`` by least squares (module docstring for the method).

    ``initial`` gives the starting values and every coefficient not fitted (its longitudinal and combined
    sections are kept for lateral-only data); without it the start comes from the data. ``fz0_n`` (the nominal
    load, a normalising constant, not fitted) defaults to ``initial.fz0_n`` or the median load of the data.
    ``params`` defaults to the lateral set, plus camber terms when the camber varies, plus longitudinal (and
    combined-slip) terms when the data has ``fx_n`` (and points with both slips).
    """
    source = data.source
    if initial is not None:
        fz0 = float(fz0_n if fz0_n is not None else initial.fz0_n)
        base = dataclasses.replace(initial, fz0_n=fz0)
        if data.fx_n is not None and base.longitudinal is None:
            start = _start(data, fz0)
            base = dataclasses.replace(base, longitudinal=start.longitudinal, combined=start.combined)
    else:
        fz0 = float(fz0_n if fz0_n is not None else np.median(data.fz_n))
        base = _start(data, fz0)
    if not (math.isfinite(fz0) and fz0 > 0):
        raise ConfigError(f"{source}: fz0_n: nominal load must be > 0 N, got {fz0!r}")
    base = dataclasses.replace(base, name=name)
    names = tuple(params) if params is not None else _default_params(data)
    for p in names:
        if p not in _SECTION_OF:
            raise ConfigError(f"{source}: fit parameter {p!r} is not a Magic Formula coefficient")
        if getattr(base, _SECTION_OF[p]) is None:
            raise ConfigError(f"{source}: fit parameter {p!r} needs longitudinal data (an fx_n column)")
    n_res = data.n_points * (1 if data.fx_n is None else 2)
    if n_res <= len(names):
        raise ConfigError(f"{source}: {data.n_points} points cannot determine {len(names)} coefficients")
    if not np.all(data.fz_n > 0):
        row = int(np.flatnonzero(data.fz_n <= 0)[0])
        raise ConfigError(f"{source}: fz_n must be > 0 N for fitting, got {data.fz_n[row]!r} at index {row}")
    lower = np.array([_BOUNDS.get(p, (-np.inf, np.inf))[0] for p in names])
    upper = np.array([_BOUNDS.get(p, (-np.inf, np.inf))[1] for p in names])
    x0 = np.array([getattr(getattr(base, _SECTION_OF[p]), p) for p in names], float)
    margin = 1e-9 * (1.0 + np.abs(np.where(np.isfinite(lower), lower, 0.0)))
    x0 = np.clip(x0, lower + margin, upper - margin)

    def residuals(x: np.ndarray) -> np.ndarray:
        tire = _with_values(base, names, x)
        fx, fy = tire.forces(data.slip_angle_rad, data.slip_ratio, data.fz_n, data.camber_rad)
        r = fy - data.fy_n
        return r if data.fx_n is None else np.concatenate([r, fx - data.fx_n])

    sol = least_squares(residuals, x0, bounds=(lower, upper), method="trf", x_scale="jac")
    tire = _with_values(base, names, sol.x)
    r = sol.fun
    dof = n_res - len(names)
    s2 = float(r @ r) / dof
    _, sv, vt = np.linalg.svd(sol.jac, full_matrices=False)
    tol = sv[0] * max(sol.jac.shape) * np.finfo(float).eps
    inv_sv2 = np.where(sv > tol, 1.0 / np.where(sv > tol, sv, 1.0) ** 2, np.inf)
    cov = (vt.T * inv_sv2) @ vt
    std = np.sqrt(s2 * np.abs(np.diag(cov)))
    at_bound = tuple(p for p, active in zip(names, sol.active_mask, strict=True) if active != 0)
    ry = r[: data.n_points]
    rx = None if data.fx_n is None else r[data.n_points :]
    return FitResult(
        tire=tire,
        params=names,
        values=np.asarray(sol.x, float),
        std_errors=std,
        rms_fy_n=float(np.sqrt(np.mean(ry**2))),
        r2_fy=_r2(ry, data.fy_n),
        rms_fx_n=None if rx is None else float(np.sqrt(np.mean(rx**2))),
        r2_fx=None if rx is None or data.fx_n is None else _r2(rx, data.fx_n),
        n_points=data.n_points,
        at_bound=at_bound,
        success=bool(sol.success),
        message=str(sol.message),
        nfev=int(sol.nfev),
    )


def plot_tire_surface(
    tire: PacejkaTire,
    path: str | Path,
    *,
    data: TireData | None = None,
    max_slip_angle_rad: float = math.radians(15.0),
    max_fz_n: float | None = None,
) -> Path:
    """Write the lateral-force surface ``Fy(alpha, Fz)`` at zero camber and slip ratio (seed 000 Fig 1).

    Left: the surface with the pure-lateral, zero-camber data points overlaid; right: ``Fy`` vs slip angle at
    the data's loads (or five loads), model lines and data points. Slip angle is shown in degrees.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if data is not None:
        pure = (np.abs(data.slip_ratio) < 1e-6) & (np.abs(data.camber_rad) < 1e-6)
        a_pts, fz_pts, fy_pts = data.slip_angle_rad[pure], data.fz_n[pure], data.fy_n[pure]
        max_slip_angle_rad = max(max_slip_angle_rad, float(np.max(np.abs(data.slip_angle_rad))))
        fz_top = float(np.max(data.fz_n)) * 1.1
        loads = np.unique(np.round(fz_pts, -1)) if fz_pts.size else np.array([tire.fz0_n])
    else:
        a_pts = fz_pts = fy_pts = np.empty(0)
        fz_top = 2.0 * tire.fz0_n
        loads = tire.fz0_n * np.array([0.4, 0.7, 1.0, 1.4, 1.8])
    fz_top = max_fz_n or fz_top
    if loads.size > 8:
        loads = np.quantile(loads, np.linspace(0, 1, 6))
    alpha = np.linspace(-max_slip_angle_rad, max_slip_angle_rad, 61)
    fz = np.linspace(0.02 * fz_top, fz_top, 40)
    aa, ff = np.meshgrid(alpha, fz)
    _, fy = tire.forces(aa, 0.0, ff)
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot_surface(np.degrees(aa), ff, fy, cmap="viridis", alpha=0.75, linewidth=0)
    if a_pts.size:
        ax.scatter(np.degrees(a_pts), fz_pts, fy_pts, color="k", s=4, label="data")
        ax.legend(loc="upper left")
    ax.set_xlabel("slip angle (deg)")
    ax.set_ylabel("Fz (N)")
    ax.set_zlabel("Fy (N)")
    ax.set_title(f"lateral force surface: {tire.name}")
    ax2 = fig.add_subplot(1, 2, 2)
    for i, load in enumerate(loads):
        colour = f"C{i % 10}"
        _, fy_line = tire.forces(alpha, 0.0, np.full_like(alpha, load))
        ax2.plot(np.degrees(alpha), fy_line, color=colour, label=f"Fz {load:.0f} N")
        if a_pts.size:
            near = np.abs(fz_pts - load) <= 0.02 * load + 5.0
            ax2.plot(np.degrees(a_pts[near]), fy_pts[near], ".", color=colour, ms=3)
    ax2.set_xlabel("slip angle (deg)")
    ax2.set_ylabel("Fy (N)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    ax2.set_title("Fy vs slip angle (lines: model, dots: data)")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_fit_report(result: FitResult, data: TireData, directory: str | Path) -> tuple[Path, Path]:
    """Write ``fit_report.md`` and ``fy_surface.png`` into ``directory`` (created); return both paths."""
    out = Path(directory)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"{out}: cannot create report directory: {err.strerror or err}") from err
    report = out / "fit_report.md"
    report.write_text(result.report_markdown() + "\n![Fy surface](fy_surface.png)\n")
    png = plot_tire_surface(result.tire, out / "fy_surface.png", data=data)
    return report, png
