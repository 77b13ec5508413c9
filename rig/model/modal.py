"""Modal analysis: natural frequencies, damping ratios, labelled mode shapes, and the root locus over damping
(seed 002 Figs 2-3).

Damped poles are the eigenvalues of the state matrix A (seed 000's form). A complex pair ``lambda`` gives
``wn = |lambda|``, ``zeta = -Re(lambda)/|lambda|``, ``wd = Im(lambda)``; two real poles of one overdamped mode
give ``wn = sqrt(l1 l2)``, ``zeta = -(l1 + l2) / (2 wn) >= 1`` and ``wd = 0``. Undamped natural frequencies
come from ``K phi = w^2 M phi``; each damped mode is matched to an undamped one by the modal assurance
criterion (MAC, Hungarian assignment). A mode is labelled by where its kinetic energy sits
(``T_i = M_ii |phi_i|^2 / 2``): heave, pitch or roll when a sprung-mass coordinate dominates (``twist`` for
the chassis twist ``theta_t``; an element's other extra DoF gives its own name), else a wheel-hop mode
(``wheel_hop_<corner>``, or ``wheel_hop_<axle>_in_phase|anti_phase`` when both wheels of an axle move).
Non-linear elements enter through their linearisation at static equilibrium.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize

from rig.errors import ConfigError
from rig.model.config import CarConfig
from rig.model.model import Model, build_model

_BODY_LABELS = {"z_s": "heave", "theta_p": "pitch", "theta_r": "roll", "theta_t": "twist"}


@dataclasses.dataclass(frozen=True)
class Mode:
    """One mode. ``fn_hz``: the undamped natural frequency (``K phi = w^2 M phi``); ``wn_hz``: the
    pole's ``|lambda| / 2 pi`` (what a modal fit of a measurement identifies); ``fd_hz``: the damped
    ``Im(lambda) / 2 pi`` (0 when overdamped). ``shape`` maps DoF name -> real amplitude (largest
    component 1, phase-aligned); ``energy`` maps DoF name -> kinetic-energy fraction; ``poles`` are the
    damped poles (rad/s). JSON (``rig modes --json``) names them as ``rig modal`` does: ``fn_hz`` the
    pole's frequency, ``fn_undamped_hz``, ``fd_hz``."""

    name: str
    fn_hz: float
    fd_hz: float
    zeta: float
    wn_hz: float
    shape: dict[str, float]
    energy: dict[str, float]
    poles: tuple[complex, ...]

    @property
    def overdamped(self) -> bool:
        """Real poles only (two for an overdamped mode, ``zeta >= 1``): no resonance, no oscillation."""
        return all(p.imag == 0 for p in self.poles)

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "fn_hz": self.wn_hz,
            "fn_undamped_hz": self.fn_hz,
            "fd_hz": self.fd_hz,
            "zeta": self.zeta,
            "overdamped": self.overdamped,
            "shape": dict(self.shape),
            "energy": dict(self.energy),
            "poles": [[p.real, p.imag] for p in self.poles],
        }


def _normalise(phi: np.ndarray) -> np.ndarray:
    """Rotate and scale so the largest component is exactly 1; return the real part."""
    k = int(np.argmax(np.abs(phi)))
    return (phi / phi[k]).real


def _wheel_label(phi: np.ndarray, energy: np.ndarray, dofs: Sequence[str]) -> str:
    """Name a wheel mode by which wheels move and their relative phase."""
    wheels = {d[4:]: (energy[i], phi[i]) for i, d in enumerate(dofs) if d.startswith("z_u_")}
    top = max(wheels, key=lambda c: wheels[c][0])
    moving = [c for c in wheels if wheels[c][0] > 0.1 * wheels[top][0]]
    if len(moving) == 1:
        return f"wheel_hop_{top}"
    sign = {c: wheels[c][1] > 0 for c in wheels}
    if set(moving) in ({"fl", "fr"}, {"rl", "rr"}):
        axle = "front" if top[0] == "f" else "rear"
        return f"wheel_hop_{axle}_{'in_phase' if sign[moving[0]] == sign[moving[1]] else 'anti_phase'}"
    if set(wheels) == {"fl", "fr", "rl", "rr"}:
        lr_same = sign["fl"] == sign["fr"] and sign["rl"] == sign["rr"]
        lr_opp = sign["fl"] != sign["fr"] and sign["rl"] != sign["rr"]
        fr_same = sign["fl"] == sign["rl"]
        if lr_same:
            return "wheel_hop_heave" if fr_same else "wheel_hop_pitch"
        if lr_opp:
            return "wheel_hop_roll" if fr_same else "wheel_hop_warp"
        return f"wheel_hop_{top}"
    if len(moving) == 2:
        return f"wheel_hop_{'in_phase' if sign[moving[0]] == sign[moving[1]] else 'anti_phase'}"
    return f"wheel_hop_{top}"


def _labels(shapes: list[np.ndarray], energies: np.ndarray, dofs: Sequence[str]) -> list[str]:
    """One label per mode. Modes are assigned one-to-one to the sprung-mass DoFs and to as many "wheel"
    slots as there are wheel DoFs, maximising the summed kinetic-energy fraction (a wheel slot scores a mode's
    total wheel energy, so a mode with energy spread over four wheels still counts as a wheel mode)."""
    body = [i for i, d in enumerate(dofs) if not d.startswith("z_u_")]
    wheel = [i for i, d in enumerate(dofs) if d.startswith("z_u_")]
    score = np.hstack(
        [energies[:, body], np.repeat(energies[:, wheel].sum(axis=1, keepdims=True), len(wheel), axis=1)]
    )
    rows, cols = scipy.optimize.linear_sum_assignment(-score)
    labels = [""] * len(shapes)
    for r, c in zip(rows, cols, strict=True):
        labels[r] = (
            _BODY_LABELS.get(dofs[body[c]], dofs[body[c]])
            if c < len(body)
            else _wheel_label(shapes[r], energies[r], dofs)
        )
    return labels


def _damped_groups(lam: np.ndarray, vecs: np.ndarray, n: int) -> list[tuple[list[int], np.ndarray]]:
    """Group the 2n poles into n modes: conjugate pairs, and real poles paired by shape similarity."""
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
    cplx = [i for i in range(2 * n) if lam[i].imag > tol]
    real = [i for i in range(2 * n) if abs(lam[i].imag) <= tol]
    groups = []
    for i in cplx:
        j = int(np.argmin(np.abs(lam - np.conj(lam[i]))))
        groups.append(([i, j], vecs[:n, i]))
    real = sorted(real, key=lambda i: lam[i].real)
    while real:
        i = real.pop(0)
        if not real:
            groups.append(([i], vecs[:n, i]))
            break
        macs = [_mac(vecs[:n, i], vecs[:n, j]) for j in real]
        j = real.pop(int(np.argmax(macs)))
        groups.append(([i, j], vecs[:n, i]))
    return groups


def _mac(a: np.ndarray, b: np.ndarray) -> float:
    return float(abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real))


def modes(model: Model) -> list[Mode]:
    """All modes of the (linearised) model, sorted by undamped natural frequency."""
    lin = model.linearised()
    n = lin.n_dof
    w2, phi_u = scipy.linalg.eigh(lin.K, lin.M)
    fn = np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)
    a = lin.state_space().A
    lam, vecs = np.linalg.eig(a)
    groups = _damped_groups(lam, vecs, n)
    if len(groups) != n:
        raise ConfigError(f"modes: could not pair the {2 * n} poles into {n} modes")
    cost = np.array([[-_mac(g[1], phi_u[:, j]) for j in range(n)] for g in groups])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    diag_m = np.diag(lin.M)
    out = []
    for r, c in zip(rows, cols, strict=True):
        idx, phi = groups[r]
        poles = tuple(complex(lam[i]) for i in idx)
        if len(idx) == 2 and abs(poles[0].imag) > 0:
            wn = abs(poles[0])
            zeta, wd = -poles[0].real / wn, abs(poles[0].imag)
        elif len(idx) == 2:
            wn = float(np.sqrt(poles[0].real * poles[1].real))
            zeta, wd = -(poles[0].real + poles[1].real) / (2 * wn), 0.0
        else:
            wn, zeta, wd = abs(poles[0].real), 1.0, 0.0
        shape = _normalise(phi)
        e = diag_m * np.abs(phi) ** 2
        out.append(
            Mode(
                name="",
                fn_hz=float(fn[c]),
                fd_hz=float(wd / (2 * np.pi)),
                zeta=float(zeta),
                wn_hz=float(wn / (2 * np.pi)),
                shape={d: float(x) for d, x in zip(lin.dof_names, shape, strict=True)},
                energy={d: float(x) for d, x in zip(lin.dof_names, e / e.sum(), strict=True)},
                poles=poles,
            )
        )
    energies = np.array([[mo.energy[d] for d in lin.dof_names] for mo in out])
    labels = _labels([np.array(list(mo.shape.values())) for mo in out], energies, lin.dof_names)
    out = [dataclasses.replace(mo, name=name) for mo, name in zip(out, labels, strict=True)]
    out.sort(key=lambda mo: mo.fn_hz)
    seen: dict[str, int] = {}
    for i, mo in enumerate(out):
        seen[mo.name] = seen.get(mo.name, 0) + 1
        if seen[mo.name] > 1:
            out[i] = dataclasses.replace(mo, name=f"{mo.name}_{seen[mo.name]}")
    return out


def mode_by_name(mode_list: Sequence[Mode], name: str) -> Mode:
    for mo in mode_list:
        if mo.name == name:
            return mo
    raise ConfigError(f"mode {name!r}: not found; modes: {', '.join(m.name for m in mode_list)}")


@dataclasses.dataclass(frozen=True)
class RootLocus:
    """Poles (n_c, 2 n) and labelled modes for each damping value ``c_n_s_per_m`` of one axle's dampers."""

    axle: str
    c_n_s_per_m: np.ndarray
    poles: np.ndarray
    modes: list[list[Mode]]
    nominal_c_n_s_per_m: float
    nominal_poles: np.ndarray

    def to_json(self) -> dict[str, Any]:
        names = sorted({mo.name for ms in self.modes for mo in ms})
        tracks = {name: {"zeta": [], "fn_hz": [], "fd_hz": []} for name in names}
        for ms in self.modes:
            by = {mo.name: mo for mo in ms}
            for name in names:
                mo = by.get(name)
                for key, attr in (("zeta", "zeta"), ("fn_hz", "wn_hz"), ("fd_hz", "fd_hz")):
                    tracks[name][key].append(getattr(mo, attr) if mo else None)
        return {
            "corner": self.axle,
            "c_n_s_per_m": self.c_n_s_per_m.tolist(),
            "nominal_c_n_s_per_m": self.nominal_c_n_s_per_m,
            "poles_re": self.poles.real.tolist(),
            "poles_im": self.poles.imag.tolist(),
            "modes": tracks,
        }


def root_locus(
    car: CarConfig, axle: str, c_n_s_per_m: np.ndarray, *, kind: str = "full7", corner: str = "fl"
) -> RootLocus:
    """Poles of the model as the damper coefficient of both corners of ``axle`` (front|rear) varies."""
    if axle not in ("front", "rear"):
        raise ConfigError(f"corner: expected 'front' or 'rear', got {axle!r}")
    c_values = np.asarray(c_n_s_per_m, dtype=float)
    if c_values.ndim != 1 or not c_values.size or np.any(c_values < 0) or not np.all(np.isfinite(c_values)):
        raise ConfigError(f"damping values: expected finite values >= 0, got {c_values!r}")
    poles, mode_sets = [], []
    for c in c_values:
        m = build_model(car.with_corner(axle, damper_n_s_per_m=float(c)), kind, corner=corner)
        lam = np.linalg.eigvals(m.linearised().state_space().A)
        poles.append(lam[np.argsort(lam.imag)])
        mode_sets.append(modes(m))
    nominal = build_model(car, kind, corner=corner).linearised().state_space().A
    return RootLocus(
        axle=axle,
        c_n_s_per_m=c_values,
        poles=np.array(poles),
        modes=mode_sets,
        nominal_c_n_s_per_m=car.corner(axle).damper_n_s_per_m,
        nominal_poles=np.linalg.eigvals(nominal),
    )


def plot_root_locus(locus: RootLocus, path: str, *, title: str = "") -> None:
    """Root-locus plot (Agg backend): poles vs damping (colour = damping), nominal setup marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    c = np.repeat(locus.c_n_s_per_m[:, None], locus.poles.shape[1], axis=1)
    sc = ax.scatter(locus.poles.real.ravel(), locus.poles.imag.ravel(), c=c.ravel(), s=6, cmap="viridis")
    ax.plot(
        locus.nominal_poles.real,
        locus.nominal_poles.imag,
        "rs",
        mfc="none",
        ms=8,
        label=f"nominal {locus.nominal_c_n_s_per_m:.0f} N s/m",
    )
    wmax = float(np.max(np.abs(locus.poles.imag))) or 1.0
    for zeta in (0.1, 0.2, 0.5, 0.7, 1.0):
        ang = np.arccos(min(zeta, 1.0))
        r = np.array([0, wmax * 1.1])
        ax.plot(-r * np.cos(ang), r * np.sin(ang), color="0.8", lw=0.6)
        ax.text(-r[1] * np.cos(ang), r[1] * np.sin(ang), f"ζ={zeta}", fontsize=7, color="0.5")
    fig.colorbar(sc, ax=ax, label=f"{locus.axle} damping (N s/m)")
    ax.set_xlabel("Re (1/s)")
    ax.set_ylabel("Im (rad/s)")
    ax.set_ylim(bottom=0)
    ax.set_title(title or f"Root locus over {locus.axle} damping")
    ax.legend(loc="lower left")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
