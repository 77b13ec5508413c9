"""What the rig plays and what the workshop does: the tests of one session, as model inputs on the
integrator's half-step grid (:mod:`truthsim.integrate`).

* :class:`RigTest`: band-limited random wheelpan motion, velocity white between ``band_hz`` (seed 002's
  constant-velocity rig input, its eqs 20-23) at ``velocity_rms_m_per_s`` per moving wheelpan, in a
  pattern (``heave``: all in phase; ``pitch``: front against rear; ``roll``: left against right;
  ``warp``: one diagonal against the other; a single corner; ``road``: independent left and right
  tracks, the rear following the front after wheelbase / speed), with an optional static aero load
  (actuator -> N downforce) ramped in during the unrecorded lead-in.
* :class:`DropTest`: the body lifted by a force at a point and released (``repeats`` times), or
  (``target="car"``) the whole car lifted ``height_m`` clear of the wheelpans and dropped onto its wheels.
* :class:`HammerTest`: half-sine blows on a wheel (``fl`` ..) or the body at a corner
  (``body_fl`` ..), ``repeats`` times.

The wheelpans stay still in drop and hammer tests (no road input: the modal-only diagnosis route).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field

import numpy as np

from truthsim.model import Layout, Model

LEAD_S = 3.0
"""Unrecorded lead-in of every test: random motion fades in over its first second, aero loads ramp in
over its first 1.5 s, so the recording starts settled."""
RELEASE_S = 0.5
"""Drop tests release, and hammer tests strike first, this long into the recording."""
PATTERNS = {
    "heave": {"fl": 1.0, "fr": 1.0, "rl": 1.0, "rr": 1.0},
    "pitch": {"fl": 1.0, "fr": 1.0, "rl": -1.0, "rr": -1.0},
    "roll": {"fl": 1.0, "fr": -1.0, "rl": 1.0, "rr": -1.0},
    "warp": {"fl": 1.0, "fr": -1.0, "rl": -1.0, "rr": 1.0},
    **{c: {c: 1.0} for c in ("fl", "fr", "rl", "rr")},
}


def _rng(seed: int, key: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(key.encode())]))


@dataclass(frozen=True)
class RigTest:
    """A seven-post rig test with random wheelpan motion (module docstring)."""

    name: str
    mode: str
    velocity_rms_m_per_s: float
    seed: int = 0
    aero_n: dict[str, float] = field(default_factory=dict)
    band_hz: tuple[float, float] = (0.4, 25.0)
    speed_m_per_s: float = 20.0

    external = False
    unilateral = False


@dataclass(frozen=True)
class DropTest:
    """A drop test (module docstring): ``target`` ``heave`` (lift at the CG), ``front``/``rear`` (at the
    axle's centre line), ``left``/``right`` (at the CG's side, half the front track out), or ``car``."""

    name: str
    target: str
    lift_n: float = 0.0
    height_m: float = 0.02
    repeats: int = 1
    seed: int = 0

    external = True

    @property
    def unilateral(self) -> bool:
        return self.target == "car"


@dataclass(frozen=True)
class HammerTest:
    """Hammer blows (module docstring): ``peak_n`` downward, a half-sine of ``pulse_s``, every
    ``interval_s``."""

    name: str
    target: str
    peak_n: float = 1500.0
    pulse_s: float = 0.004
    repeats: int = 3
    interval_s: float = 2.5
    seed: int = 0

    external = True
    unilateral = False


Session = RigTest | DropTest | HammerTest


@dataclass(frozen=True)
class SessionInputs:
    """One test's inputs on the half-step grid: wheelpan positions ``r`` and velocities ``rd`` (n, corners),
    aero forces ``fa`` (n, actuators), external generalised forces ``q`` (n, n_q) or None, the initial
    state ``x0`` (2 n_q,) or None (static equilibrium), and the hammer force record (n,) or None."""

    r: np.ndarray
    rd: np.ndarray
    fa: np.ndarray
    q: np.ndarray | None
    x0: np.ndarray | None
    hammer_n: np.ndarray | None = None


def grid(duration_s: float, h_s: float) -> np.ndarray:
    """Half-step grid times (s) covering the lead-in and ``duration_s`` (odd count)."""
    n = round((LEAD_S + duration_s) / h_s)
    return np.arange(2 * n + 1) * (h_s / 2)


def _fade(t: np.ndarray, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """Half-cosine ramp 0 -> 1 over [0, t_end] and its time derivative."""
    x = np.clip(t / t_end, 0.0, 1.0)
    ramp = 0.5 - 0.5 * np.cos(np.pi * x)
    rate = np.where((t > 0) & (t < t_end), 0.5 * np.pi / t_end * np.sin(np.pi * x), 0.0)
    return ramp, rate


def band_random(
    t: np.ndarray, rms: float, band_hz: tuple[float, float], rng: np.random.Generator, delay_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and velocity (m/s) whose velocity is white in ``band_hz`` with RMS ``rms``, on the
    uniform grid ``t`` (``t[0] = 0``), both from one Fourier series of period ``T = t[-1]`` (lines
    ``k / T``, Gaussian coefficients on the lines in band, the position its term-by-term integral, zero
    mean), optionally delayed by ``delay_s`` (a phase ramp, exact for the periodic signal). The series
    depends on ``T``, ``band_hz`` and ``rng`` only, not on the grid's step: a finer grid samples the same
    motion (what the step-halving check needs)."""
    n_p = t.size - 1  # one period; the last grid point repeats the first
    period = float(t[-1])
    k = np.arange(math.ceil(band_hz[0] * period), math.floor(band_hz[1] * period) + 1)
    k = k[k > 0]
    coef = rng.standard_normal(k.size) + 1j * rng.standard_normal(k.size)
    f = k / period
    coef = coef * np.exp(-2j * np.pi * f * delay_s)
    spec = np.zeros(n_p // 2 + 1, complex)
    spec[k] = coef
    vel = np.fft.irfft(spec, n_p)
    scale = rms / np.sqrt(np.mean(vel**2))
    pos_spec = np.zeros_like(spec)
    pos_spec[k] = coef / (2j * np.pi * f)
    pos = np.fft.irfft(pos_spec, n_p) * scale
    vel = vel * scale
    return np.append(pos, pos[0]), np.append(vel, vel[0])


def _rig_inputs(test: RigTest, model: Model, t: np.ndarray) -> SessionInputs:
    corners = model.corners
    r, rd = np.zeros((t.size, len(corners))), np.zeros((t.size, len(corners)))
    fade, fade_rate = _fade(t, 1.0)
    if test.mode == "road":
        wheelbase = model.car.a_m + model.car.b_m
        delay = wheelbase / test.speed_m_per_s
        for side in ("l", "r"):
            for axle, tau in (("f", 0.0), ("r", delay)):
                c = axle + side
                if c in corners:
                    p, v = band_random(t, test.velocity_rms_m_per_s, test.band_hz, _rng(test.seed, side), tau)
                    i = corners.index(c)
                    r[:, i], rd[:, i] = fade * p, fade * v + fade_rate * p
    else:
        if test.mode not in PATTERNS:
            raise ValueError(
                f"{test.name}: mode {test.mode!r}: expected road or one of {', '.join(PATTERNS)}"
            )
        pattern = PATTERNS[test.mode]
        p, v = band_random(t, test.velocity_rms_m_per_s, test.band_hz, _rng(test.seed, test.mode))
        for i, c in enumerate(corners):
            w = pattern.get(c, 0.0)
            r[:, i], rd[:, i] = w * fade * p, w * (fade * v + fade_rate * p)
    ramp, _ = _fade(t, 1.5)
    fa = np.zeros((t.size, len(model.actuators)))
    for i, (name, _x, _y) in enumerate(model.actuators):
        fa[:, i] = test.aero_n.get(name, 0.0) * ramp
    unknown = set(test.aero_n) - {a for a, _x, _y in model.actuators}
    if unknown:
        raise ValueError(f"{test.name}: aero_n: unknown actuators {sorted(unknown)}")
    return SessionInputs(r, rd, fa, None, None)


def lift_point(model: Model, target: str) -> tuple[float, float]:
    car = model.car
    points = {
        "heave": (0.0, 0.0),
        "front": (car.a_m, 0.0),
        "rear": (-car.b_m, 0.0),
        "left": (0.0, car.front.track_m / 2),
        "right": (0.0, -car.front.track_m / 2),
    }
    if target not in points:
        raise ValueError(f"drop target {target!r}: expected car or one of {', '.join(points)}")
    return model.corner_point("fl") if model.kind == "quarter" else points[target]


def _hanging_state(model: Model, height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The car held by slings at its corners (each lifting the corner's static load), tyres
    ``height_m`` clear of the wheelpans, wheels hanging at rest: (x0, the slings' generalised force)."""
    if model.rigid:
        raise ValueError("a drop onto the wheels needs tyres and unsprung masses")
    static = model.static_loads()
    nq = model.n_q
    droop = np.linalg.solve(model.Kc, -static)  # wheel travel with the wheels hanging: Kc w = -T_s
    wheels = static / model.kt + height_m  # z_c from static: the tyre gap height_m
    body_rows = np.stack([model.point(*model.corner_point(c)) for c in model.corners])
    n_body = nq - len(model.corners)
    body, *_ = np.linalg.lstsq(body_rows[:, :n_body], wheels - droop, rcond=None)
    q = np.zeros(nq)
    q[:n_body] = body
    for i, c in enumerate(model.corners):
        q[model.index[f"z_{c}"]] = body_rows[i, :n_body] @ body + droop[i]
    slings = sum(static[i] * model.point(*model.corner_point(c)) for i, c in enumerate(model.corners))
    return np.concatenate([q, np.zeros(nq)]), slings


def _drop_inputs(test: DropTest, model: Model, t: np.ndarray) -> SessionInputs:
    nc, na, nq = len(model.corners), len(model.actuators), model.n_q
    zeros = np.zeros((t.size, nc))
    q = np.zeros((t.size, nq))
    x0 = None
    if test.target == "car":
        x0, slings = _hanging_state(model, test.height_m)
        q[t < LEAD_S + RELEASE_S] = slings
    else:
        gen = model.point(*lift_point(model, test.target)) * test.lift_n
        cycle = 6.0
        for k in range(test.repeats):
            t0 = LEAD_S - 2.0 + k * cycle  # lift over 1 s, hold 1.5 s, release at t0 + 2.5
            ramp, _ = _fade(t - t0, 1.0)
            held = (t >= t0) & (t < t0 + 2.5)
            q[held] += np.outer(ramp[held], gen)
    return SessionInputs(zeros, zeros.copy(), np.zeros((t.size, na)), q, x0)


def hammer_point(model: Model, target: str) -> tuple[np.ndarray, str]:
    if target in model.corners:
        gen = np.zeros(model.n_q)
        if model.rigid:
            raise ValueError("a hammer blow on a wheel needs unsprung masses")
        gen[model.index[f"z_{target}"]] = 1.0
        return gen, "wheel"
    if target.startswith("body_") and target[5:] in model.corners:
        return model.point(*model.corner_point(target[5:])), "body"
    raise ValueError(f"hammer target {target!r}: expected a corner of {model.corners} or body_<corner>")


def _hammer_inputs(test: HammerTest, model: Model, t: np.ndarray) -> SessionInputs:
    nc, na = len(model.corners), len(model.actuators)
    gen, _ = hammer_point(model, test.target)
    force = np.zeros(t.size)
    for k in range(test.repeats):
        t0 = LEAD_S + RELEASE_S + k * test.interval_s
        on = (t >= t0) & (t <= t0 + test.pulse_s)
        force[on] += test.peak_n * np.sin(np.pi * (t[on] - t0) / test.pulse_s)
    zeros = np.zeros((t.size, nc))
    return SessionInputs(zeros, zeros.copy(), np.zeros((t.size, na)), -np.outer(force, gen), None, force)


def session_inputs(test: Session, model: Model, t: np.ndarray) -> SessionInputs:
    """The test's inputs on the half-step grid ``t`` (s)."""
    if isinstance(test, RigTest):
        return _rig_inputs(test, model, t)
    if isinstance(test, DropTest):
        return _drop_inputs(test, model, t)
    return _hammer_inputs(test, model, t)


def stack_inputs(model: Model, inputs: list[SessionInputs]) -> tuple[np.ndarray, Layout, np.ndarray | None]:
    """The batch's ``u`` (n, n_u, batch) in :meth:`truthsim.model.Layout.slices` order, its layout and
    the initial states (2 n_q, batch) or None."""
    external = any(i.q is not None for i in inputs)
    layout = Layout(len(model.corners), len(model.actuators), external)
    cols = []
    for i in inputs:
        parts = [i.r, i.rd, i.fa]
        if external:
            parts.append(i.q if i.q is not None else np.zeros((i.r.shape[0], model.n_q)))
        cols.append(np.concatenate(parts, axis=1))
    u = np.stack(cols, axis=-1)
    x0 = None
    if any(i.x0 is not None for i in inputs):
        x0 = np.stack([i.x0 if i.x0 is not None else np.zeros(2 * model.n_q) for i in inputs], axis=-1)
    return u, layout, x0
