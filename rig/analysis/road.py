"""Roughness of a measured road profile: its ISO 8608 class and its International Roughness Index.

ISO 8608 (2016, sections 5-6 and Table 1): the one-sided displacement PSD Gd(n) (m^3, n in cycles/m) is
fitted with Gd(n) = Gd(n0) (n / n0)^-w, n0 = 0.1 cycles/m, over n = 0.011-2.83 cycles/m (clipped to
what the profile's length and sample spacing resolve); with w = 2 the class follows from Gd(n0): class
k (A = 0 ... H = 7) has the geometric mean 16e-6 * 4^k m^3 and the limits a factor 2 either side.

IRI (Sayers 1995, "On the calculation of International Roughness Index from longitudinal road profile",
TRR 1501; ASTM E1926): the golden quarter car, per unit sprung mass,

    zs'' = -k2 (zs - zu) - c (zs' - zu')
    mu zu'' = k2 (zs - zu) + c (zs' - zu') - k1 (zu - y)

with k1 = kt/ms = 653 s^-2, k2 = ks/ms = 63.3 s^-2, c = cs/ms = 6.0 s^-1, mu = mu/ms = 0.15, driven at
80 km/h. Driven by the profile slope y' (m/m) instead of the elevation, the states are slopes too, and
IRI = (1/n) sum |zs' - zu'| / V over the run, in m/m (x 1000: m/km). The slope input is the 250 mm moving
average of the profile: s_i = (y_{i+k} - y_i) / (k dx), k = max(1, round(0.25 / dx)). The states start
at the slope of the first 11 m (z1 = z3 = (y(11 m) - y(0)) / 11, z2 = z4 = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from rig.controller.profile import RoadProfile, uniform_grid
from rig.core.iso8608 import ISO8608_GD_N0_M3, ISO8608_N0_PER_M, ISO8608_WAVINESS
from rig.core.results import JsonFields
from rig.errors import ConfigError

GOLDEN_CAR = {"k1": 653.0, "k2": 63.3, "c": 6.0, "mu": 0.15}
"""Sayers' golden-car parameters, per unit sprung mass: kt/ms, ks/ms (s^-2), cs/ms (s^-1), mu/ms."""
IRI_SPEED_M_PER_S = 80.0 / 3.6
IRI_BASELENGTH_M = 0.25
IRI_INIT_LENGTH_M = 11.0
ISO8608_BAND_PER_M = (0.011, 2.83)


@dataclass(frozen=True, kw_only=True)
class Iso8608Fit(JsonFields):
    """One track's PSD fit: Gd(n0) with w = 2 and its class; the free fit's w and Gd(n0); the bands used."""

    gd_n0_m3: float
    road_class: str
    waviness_free: float
    gd_n0_free_m3: float
    n_min_per_m: float
    n_max_per_m: float
    bands: int


@dataclass(frozen=True, kw_only=True)
class TrackRoughness(JsonFields):
    """IRI (m/km) and ISO 8608 fit of one wheel track."""

    iri_m_per_km: float
    iso8608: Iso8608Fit


@dataclass(frozen=True, kw_only=True)
class RoadReport(JsonFields):
    """Roughness of a two-track profile (``rig road``): per track, the mean IRI of the two tracks and the
    class of their mean Gd(n0); length and median sample spacing in m."""

    source: str
    length_m: float
    spacing_m: float
    left: TrackRoughness
    right: TrackRoughness
    mean_iri_m_per_km: float
    gd_n0_m3: float
    road_class: str


def golden_car_matrices(dx_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete golden car over one step dt = dx / V (zero-order hold on the slope input):
    x_{i+1} = ST x_i + PR s_i, ST = exp(A dt), PR = A^-1 (ST - I) B; x = (zs, zs', zu, zu').
    At dx = 250 mm and 50 mm these agree with Sayers' published coefficient tables (World Bank Technical
    Paper 46, 1986) within 1e-4 relative (tests/test_road_profile.py)."""
    k1, k2, c, mu = (GOLDEN_CAR[k] for k in ("k1", "k2", "c", "mu"))
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-k2, -c, k2, c],
            [0.0, 0.0, 0.0, 1.0],
            [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu],
        ]
    )
    b = np.array([0.0, 0.0, 0.0, k1 / mu])
    st = scipy.linalg.expm(a * dx_m / IRI_SPEED_M_PER_S)
    pr = np.linalg.solve(a, (st - np.eye(4)) @ b)
    return st, pr


def iri_m_per_km(distance_m: np.ndarray, elevation_m: np.ndarray) -> float:
    """IRI of one track (module docstring), m/km; an irregular profile is first put on a uniform grid."""
    dx, z = uniform_grid(np.asarray(distance_m, float), np.asarray(elevation_m, float))
    k = max(1, round(IRI_BASELENGTH_M / dx))
    if (z.size - 1) * dx < IRI_INIT_LENGTH_M:
        length = (z.size - 1) * dx
        raise ConfigError(f"IRI needs at least {IRI_INIT_LENGTH_M:g} m of profile, got {length:g} m")
    slope = (z[k:] - z[:-k]) / (k * dx)
    i11 = round(IRI_INIT_LENGTH_M / dx)
    s0 = (z[i11] - z[0]) / (i11 * dx)
    st, pr = golden_car_matrices(dx)
    x = np.array([s0, 0.0, s0, 0.0])
    rs = np.empty(slope.size)
    for i, s in enumerate(slope):
        x = st @ x + pr * s
        rs[i] = abs(x[0] - x[2])
    return 1000.0 * float(rs.mean())


def iso8608_fit(distance_m: np.ndarray, elevation_m: np.ndarray) -> Iso8608Fit:
    """ISO 8608 fit of one track (module docstring). The PSD is Welch's (Hann, half overlap, linear
    detrend, segments of a quarter of the profile), averaged in third-octave bands of n; the fits are
    least squares in log-log over the bands inside the ISO range that hold at least one line above
    3 df: Gd(n0) with w = 2 (the class), and the free line (Gd(n0), w)."""
    dx, z = uniform_grid(np.asarray(distance_m, float), np.asarray(elevation_m, float))
    nperseg = min(z.size, 2 ** int(np.floor(np.log2(max(z.size / 4, 16)))))
    n, g = scipy.signal.welch(z, fs=1.0 / dx, window="hann", nperseg=nperseg, detrend="linear")
    lo = max(ISO8608_BAND_PER_M[0], 3.0 / (nperseg * dx))
    hi = min(ISO8608_BAND_PER_M[1], 0.25 / dx)
    centres = ISO8608_N0_PER_M * 2.0 ** (np.arange(-30, 31) / 3.0)
    band_n, band_g = [], []
    for nc in centres:
        lo_b, hi_b = nc * 2 ** (-1 / 6), nc * 2 ** (1 / 6)
        sel = (n >= lo_b) & (n < hi_b)
        if lo_b >= lo and hi_b <= hi and sel.any() and np.all(g[sel] > 0):
            band_n.append(nc)
            band_g.append(float(g[sel].mean()))
    if len(band_n) < 3:
        raise ConfigError(
            f"ISO 8608 fit needs 3 third-octave bands in {lo:.3g}-{hi:.3g} cycles/m; "
            f"the profile ({(z.size - 1) * dx:g} m at {dx:g} m) resolves {len(band_n)}"
        )
    u = np.log(np.asarray(band_n) / ISO8608_N0_PER_M)
    v = np.log(np.asarray(band_g))
    gd_n0 = float(np.exp(np.mean(v + ISO8608_WAVINESS * u)))
    slope, intercept = np.polyfit(u, v, 1)
    return Iso8608Fit(
        gd_n0_m3=gd_n0,
        road_class=iso8608_class(gd_n0),
        waviness_free=float(-slope),
        gd_n0_free_m3=float(np.exp(intercept)),
        n_min_per_m=float(band_n[0]),
        n_max_per_m=float(band_n[-1]),
        bands=len(band_n),
    )


def iso8608_class(gd_n0_m3: float) -> str:
    """ISO 8608 Table 1 class of Gd(n0): the class whose geometric mean is nearest on a log scale
    (class limits are a factor 2 either side of 16e-6 * 4^k m^3); below A is A, above H is H."""
    names = tuple(ISO8608_GD_N0_M3)
    k = round(np.log(gd_n0_m3 / ISO8608_GD_N0_M3[names[0]]) / np.log(4.0))
    return names[int(np.clip(k, 0, len(names) - 1))]


def road_report(profile: RoadProfile) -> RoadReport:
    """IRI and ISO 8608 fit of both tracks; the profile's class is that of the tracks' mean Gd(n0)."""
    tracks = {}
    for name, z in zip(("left", "right"), profile.tracks, strict=True):
        tracks[name] = TrackRoughness(
            iri_m_per_km=iri_m_per_km(profile.distance_m, z), iso8608=iso8608_fit(profile.distance_m, z)
        )
    gd = float(np.mean([t.iso8608.gd_n0_m3 for t in tracks.values()]))
    return RoadReport(
        source=profile.source,
        length_m=profile.length_m,
        spacing_m=float(np.median(np.diff(profile.distance_m))),
        left=tracks["left"],
        right=tracks["right"],
        mean_iri_m_per_km=float(np.mean([t.iri_m_per_km for t in tracks.values()])),
        gd_n0_m3=gd,
        road_class=iso8608_class(gd),
    )
