"""A half-car drop test as a LabVIEW .lvm, from a generator independent of rig.model.

The rig (configs/cars/halfcar_lab.yaml) is a roll-plane half car: body heave ``z`` and roll ``phi`` (rad,
positive left side up), wheels ``z_l``, ``z_r`` (m, up), each side with wheel rate ``k``, wheel damping
``c``, tyre ``k_t``, ``c_t``, unsprung mass ``m_u``, at ``y = +-b`` (half track). About static equilibrium::

    M q'' + C q' + K q = 0,   q = [z, phi, z_l, z_r]
    K = [[2k, 0, -k, -k], [0, 2k b^2, -k b, k b], [-k, -k b, k + k_t, 0], [-k, k b, 0, k + k_t]]

(C likewise with c, c_t), M = diag(m_s, I_roll, m_u, m_u). The free response from rest at ``q0`` is the
closed form ``x(t) = V exp(Lambda t) V^-1 x0`` of ``x' = A x``, ``A = [[0, I], [-M^-1 K, -M^-1 C]]``; the
modes are the eigenvalues ``lambda`` of ``A``: ``fn = |lambda| / 2 pi``, ``zeta = -Re lambda / |lambda|``,
named by the eigenvector's largest (mass-weighted) part. The car is dropped from a lift
(:func:`drop_signals`). LVDTs (mm, 0.5 um RMS noise, seeded) on the body above each wheel (``z +- b phi``)
and on each wheel. Writes ``drop.lvm`` (LabVIEW's Write To Measurement File layout: both header levels,
Multi_Headings, one X column), ``drop_map.yaml`` (roles ``disp_sprung_fl/fr``, ``disp_unsprung_fl/fr``) and
prints the generator's modes as JSON.

    python scripts/make_lab_drop.py OUTDIR
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CAR = ROOT / "configs" / "cars" / "halfcar_lab.yaml"
CHANNELS = {
    "LVDT_Body_L": "disp_sprung_fl",
    "LVDT_Body_R": "disp_sprung_fr",
    "LVDT_Wheel_L": "disp_unsprung_fl",
    "LVDT_Wheel_R": "disp_unsprung_fr",
}


@dataclass(frozen=True, kw_only=True)
class HalfCar:
    """The generator's parameters (SI), per side where it says so; the values of halfcar_lab.yaml."""

    m_s: float = 230.0
    i_roll: float = 18.0
    m_u: float = 22.0
    k: float = 2 * 30000.0 * 0.9**2
    c: float = 2 * 400.0 * 0.9**2
    k_t: float = 260000.0
    c_t: float = 100.0
    b: float = 0.6

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M, C, K of the module docstring."""

        def stiffness(k: float, kt: float) -> np.ndarray:
            b = self.b
            return np.array(
                [[2 * k, 0, -k, -k], [0, 2 * k * b * b, -k * b, k * b], [-k, -k * b, k + kt, 0],
                 [-k, k * b, 0, k + kt]]
            )

        mass = np.diag([self.m_s, self.i_roll, self.m_u, self.m_u])
        return mass, stiffness(self.c, self.c_t), stiffness(self.k, self.k_t)

    def system(self) -> np.ndarray:
        mass, damping, stiffness = self.matrices()
        inv = np.linalg.inv(mass)
        return np.block([[np.zeros((4, 4)), np.eye(4)], [-inv @ stiffness, -inv @ damping]])

    def modes(self) -> list[dict[str, float | str]]:
        """Underdamped modes: name (heave, roll, wheel_hop_in_phase, wheel_hop_anti_phase), fn, zeta."""
        lam, vec = np.linalg.eig(self.system())
        mass = np.diag(self.matrices()[0])
        out = []
        for j in np.flatnonzero(lam.imag > 0):
            shape = np.abs(vec[:4, j]) * np.sqrt(mass)
            part = int(np.argmax(shape))
            if part < 2:
                name = ("heave", "roll")[part]
            else:
                same = np.real(vec[2, j] * np.conj(vec[3, j])) > 0
                name = "wheel_hop_in_phase" if same else "wheel_hop_anti_phase"
            out.append({"name": name, "fn_hz": float(abs(lam[j]) / (2 * np.pi)),
                        "zeta": float(-lam[j].real / abs(lam[j]))})
        return sorted(out, key=lambda m: m["fn_hz"])

    def free_response(self, x0: np.ndarray, t: np.ndarray) -> np.ndarray:
        """q(t) (4 x n) from the state ``x0 = [q0, q0']``: ``V exp(Lambda t) V^-1 x0`` (module docstring)."""
        lam, vec = np.linalg.eig(self.system())
        coef = np.linalg.solve(vec, x0)
        return np.real(vec[:4] @ (coef[:, None] * np.exp(lam[:, None] * t[None, :])))


def drop_signals(
    *, car: HalfCar = HalfCar(), fs_hz: float = 5000.0, duration_s: float = 4.0, hold_s: float = 0.5,
    height_m: float = 0.01, roll_rad: float = 0.01, noise_m: float = 0.5e-6, seed: int = 16,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time (s) and the four LVDT signals (mm) of one drop from ``height_m`` (module docstring).

    The car hangs at rest on its top-out stops, tyres ``height_m`` above the floor and the body rolled by
    ``roll_rad``, until ``hold_s``; it falls freely (``-g t^2 / 2``, the springs unloaded) and lands at
    ``v = sqrt(2 g h)``. At touchdown (about static equilibrium, up positive) the tyres are unloaded,
    ``z_l = z_r = d_t`` (the static tyre deflection ``(m_s / 2 + m_u) g / k_t``), the springs at zero load,
    ``z = d_t + d_s`` (``d_s = m_s g / 2k``), and every coordinate moves down at ``v``; from there the
    closed-form free response."""
    g = 9.80665
    d_t = (car.m_s / 2 + car.m_u) * g / car.k_t
    d_s = car.m_s * g / (2 * car.k)
    q_land = np.array([d_t + d_s, roll_rad, d_t, d_t])
    lin_land = np.array([1.0, 0.0, 1.0, 1.0])  # the linear coordinates fall; roll stays
    v = np.sqrt(2 * g * height_m)
    t_fall = v / g
    t = np.arange(round(duration_s * fs_hz)) / fs_hz
    q = np.empty((4, t.size))
    before = t < hold_s
    falling = (t >= hold_s) & (t < hold_s + t_fall)
    after = t >= hold_s + t_fall
    q[:, before] = (q_land + height_m * lin_land)[:, None]
    tf = t[falling] - hold_s
    q[:, falling] = q_land[:, None] + lin_land[:, None] * (height_m - 0.5 * g * tf**2)[None, :]
    x0 = np.concatenate([q_land, -v * lin_land])
    q[:, after] = car.free_response(x0, t[after] - hold_s - t_fall)
    z, phi, zl, zr = q
    rng = np.random.default_rng(seed)
    metres = {"LVDT_Body_L": z + car.b * phi, "LVDT_Body_R": z - car.b * phi, "LVDT_Wheel_L": zl,
              "LVDT_Wheel_R": zr}
    return t, {k: 1e3 * (v + noise_m * rng.standard_normal(t.size)) for k, v in metres.items()}


def write_lvm(path: Path, t: np.ndarray, signals: dict[str, np.ndarray], *, unit: str = "mm") -> None:
    """One segment in the layout of LabVIEW's Write To Measurement File (NI tutorial 4139)."""
    names = list(signals)
    tab, n = "\t", len(names)
    per = lambda value: tab.join([value] * n) + tab  # noqa: E731
    lines = [
        "LabVIEW Measurement\t", "Writer_Version\t2", "Reader_Version\t2", "Separator\tTab",
        "Decimal_Separator\t.", "Multi_Headings\tYes", "X_Columns\tOne", "Time_Pref\tRelative",
        "Operator\thalf-car rig", "Date\t2026/12/17", "Time\t10:15:00.0000000000000000",
        "***End_of_Header***\t", "\t",
        f"Channels\t{n}" + tab * n, f"Samples{tab}{per(str(t.size))}", f"Date{tab}{per('2026/12/17')}",
        f"Time{tab}{per('10:15:00.0000000000000000')}", f"Y_Unit_Label{tab}{per(unit)}",
        f"X_Dimension{tab}{per('Time')}", f"X0{tab}{per(f'{t[0]:.16E}')}",
        f"Delta_X{tab}{per(f'{t[1] - t[0]:.6E}')}", "***End_of_Header***\t",
        "X_Value\t" + tab.join(names) + "\tComment",
    ]
    cols = np.column_stack([t, *signals.values()])
    lines += [tab.join(f"{v:.9f}" for v in row) for row in cols]
    path.write_text("\r\n".join(lines) + "\r\n")


def write_map(path: Path, *, car: Path = CAR) -> None:
    """The MAP of the drop test: the LVDT channels as displacement roles, mm, and the rig's car file
    (relative to the MAP)."""
    lines = [f"car: {os.path.relpath(car, path.parent)}", "channels:"]
    lines += [f"  {role}: {{channel: {name}, unit: mm}}" for name, role in CHANNELS.items()]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", type=Path)
    args = parser.parse_args()
    args.outdir.mkdir(parents=True, exist_ok=True)
    t, signals = drop_signals()
    write_lvm(args.outdir / "drop.lvm", t, signals)
    write_map(args.outdir / "drop_map.yaml")
    print(json.dumps({"modes": HalfCar().modes()}, indent=2))


if __name__ == "__main__":
    main()
