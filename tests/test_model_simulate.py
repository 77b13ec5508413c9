"""Time-domain simulation: FOH discretisation vs scipy.signal.lsim, Stepper vs simulate, and the non-linear
fixed-step integrator vs a fine-tolerance solve_ivp reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from rig.errors import ConfigError
from rig.model import ConnectionElement, NonlinearElement, build_model, load_car
from rig.model.library import BilinearDamper, BumpStop
from rig.model.simulate import Stepper, foh_step_loop, make_inputs, simulate, simulate_linear
from rig.model.statespace import StateSpace

CARS = Path(__file__).resolve().parents[1] / "configs" / "cars"
DT = 1e-3


def _chirp(t, amp=0.01, f0=0.5, f1=15.0):
    """Linear chirp displacement and its exact derivative."""
    k = (f1 - f0) / t[-1]
    phase = 2 * np.pi * (f0 * t + 0.5 * k * t**2)
    return amp * np.sin(phase), amp * np.cos(phase) * 2 * np.pi * (f0 + k * t)


def _inputs(model, n, rng):
    t = np.arange(n) * DT
    u = np.zeros((len(model.input_names), n))
    for i in range(4):
        z, v = _chirp(t + 0.1 * i)
        u[i], u[4 + i] = z, v
    u[8:] = 200.0 * rng.standard_normal((len(model.input_names) - 8, n))
    return t, u


@pytest.fixture(scope="module")
def champ():
    return build_model(load_car(CARS / "champcar_street.yaml"))


def test_simulate_agrees_with_lsim(champ):
    rng = np.random.default_rng(0)
    t, u = _inputs(champ, 5000, rng)
    x0 = 1e-3 * rng.standard_normal(2 * champ.n_dof)
    ss = champ.state_space()
    _, ref, _ = scipy.signal.lsim((ss.A, ss.B, ss.C, ss.D), u.T, t, X0=x0)  # FOH (interp=True)
    y = simulate(champ, u, DT, x0=x0)
    assert y.shape == (len(champ.output_names), 5000)
    err = np.abs(y - ref.T).max(axis=1) / np.abs(ref.T).max(axis=1)
    assert err.max() < 1e-8


def test_stepper_equals_simulate_linear(champ):
    rng = np.random.default_rng(1)
    _, u = _inputs(champ, 3000, rng)
    y = simulate(champ, u, DT)
    st = Stepper(champ, DT)
    ys = np.column_stack([st.step(u[:, k]) for k in range(u.shape[1])])
    scale = np.abs(y).max(axis=1, keepdims=True)
    assert np.max(np.abs(y - ys) / scale) < 1e-12
    # reset returns to the start; out= writes in place
    st.reset()
    out = np.empty(len(champ.output_names))
    assert st.step(u[:, 0], out=out) is out and np.array_equal(out, ys[:, 0])
    assert st.t_s == 0.0


def _nonlinear_model():
    car = load_car(CARS / "fsae.yaml")
    elements = [BumpStop(f"bump_{c}", c, 0.004, 150000.0) for c in ("fl", "fr", "rl", "rr")]
    elements += [BilinearDamper(f"bilin_{c}", c, 300.0, 900.0) for c in ("fl", "fr", "rl", "rr")]
    return build_model(car, elements=elements)


def test_nonlinear_simulate_equals_stepper_and_is_active():
    model = _nonlinear_model()
    rng = np.random.default_rng(3)
    _, u = _inputs(model, 2000, rng)
    u[:8] *= 3.0
    y = simulate(model, u, DT)
    st = Stepper(model, DT)
    ys = np.column_stack([st.step(u[:, k]) for k in range(u.shape[1])])
    assert np.max(np.abs(y - ys) / np.abs(ys).max(axis=1, keepdims=True)) < 1e-12
    lin = simulate(model.linearised(), u, DT)
    i = model.output_index("damper_x_fl")
    assert y[i].max() > 0.004 * 1.2  # bump stops engaged
    assert np.abs(y[i] - lin[i]).max() > 1e-3  # and they matter


def _reference(model, u_fun, t_end, t_eval):
    """Continuous non-linear ODE x' = A x + B u(t) + [0; M^-1 sum_e force_e(q, q', u, t)], each element's
    own ``force`` (the generic interface, not the integrator's batched path), solved with DOP853."""
    ss = model.state_space()
    n = model.n_dof
    minv = np.linalg.inv(model.M)

    def rhs(t, x):
        u = u_fun(t)
        g = sum(e.force(x[:n], x[n:], u, t) for e in model.nonlinear)
        return ss.A @ x + ss.B @ u + np.concatenate([np.zeros(n), minv @ g])

    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, t_end), np.zeros(2 * n), method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t_eval
    )
    return sol.y


def test_nonlinear_integrator_second_order_against_solve_ivp():
    model = _nonlinear_model()
    t_end = 1.0
    amp, f0, f1 = 0.03, 1.0, 12.0
    rate = (f1 - f0) / t_end

    def u_fun(t):
        phase = 2 * np.pi * (f0 * t + 0.5 * rate * t * t)
        u = np.zeros(len(model.input_names))
        u[:4] = amp * np.sin(phase)
        u[4:8] = amp * np.cos(phase) * 2 * np.pi * (f0 + rate * t)
        return u

    t_ref = np.arange(0.0, t_end + 1e-12, 2e-3)
    x_ref = _reference(model, u_fun, t_end, t_ref)
    ss = model.state_space()
    errors = []
    for dt in (2e-3, 1e-3, 5e-4):
        n = round(t_end / dt) + 1
        t = np.arange(n) * dt
        u = np.column_stack([u_fun(tk) for tk in t])
        st = Stepper(model, dt)
        xs = []
        for k in range(n):
            st.step(u[:, k])
            xs.append(st.x)
        x = np.array(xs).T[:, :: round(2e-3 / dt)]
        y, y_ref = ss.C[:7] @ x, ss.C[:7] @ x_ref  # the displacement outputs
        errors.append(np.abs(y - y_ref).max() / np.abs(y_ref).max())
    # 1 kHz is accurate to well under 0.1 % of the peak response, and the error falls as dt^2
    assert errors[1] < 1e-3
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(order > 1.7), (errors, order)
    damper = ss.C[model.output_index("damper_x_fl")] @ x_ref
    assert damper.max() > 0.004 * 1.5  # the bump stops engage (gap 4 mm at the damper)


class _GenericSpring(NonlinearElement):
    """A spring written with the generic force(q, qd, u, t) interface (no connection batching)."""

    def __init__(self, name, corner, k):
        super().__init__(name)
        self.corner, self.k = corner, k

    def bind(self, asm):
        self.d, _, _ = asm.suspension(self.corner, 1.0)

    def force(self, q, qd, u, t):
        return -self.k * self.d * (self.d @ q)


class _LinearLaw(ConnectionElement):
    def __init__(self, name, corner, k):
        super().__init__(name, corner)
        self.k = self.lin_k = k

    def law(self, delta, delta_d, t):
        return self.k * delta


def test_generic_and_connection_elements_agree_and_converge_to_linear():
    car = load_car(CARS / "fsae.yaml").with_corner("front", motion_ratio=1.0)
    generic = build_model(car, elements=[_GenericSpring("extra", "fl", 8000.0)])
    connection = build_model(car, elements=[_LinearLaw("extra", "fl", 8000.0)])
    rng = np.random.default_rng(5)
    _, u = _inputs(generic, 1500, rng)
    yg, yc = simulate(generic, u, DT), simulate(connection, u, DT)
    scale = np.abs(yc).max(axis=1, keepdims=True)
    assert np.max(np.abs(yg - yc) / scale) < 1e-12
    exact = simulate(connection.linearised(), u, DT)  # the same spring stamped linearly, exact FOH
    assert np.max(np.abs(yc - exact)[:7] / scale[:7]) < 2e-3


def test_inactive_bump_stop_changes_nothing():
    car = load_car(CARS / "fsae.yaml")
    model = build_model(car, elements=[BumpStop("far", "fl", 1.0, 1e6)])
    lin = build_model(car)
    rng = np.random.default_rng(7)
    _, u = _inputs(model, 1000, rng)
    y, y0 = simulate(model, u, DT), simulate(lin, u, DT)
    assert np.max(np.abs(y - y0) / np.abs(y0).max(axis=1, keepdims=True)) < 1e-11


def test_bad_simulation_arguments(champ):
    with pytest.raises(ConfigError, match=r"u: expected shape \(11, n_samples\)"):
        simulate(champ, np.zeros((4, 10)), DT)
    with pytest.raises(ConfigError, match="dt_s: must be a finite number > 0"):
        Stepper(champ, 0.0)
    with pytest.raises(ConfigError, match=r"x0: expected shape \(14,\)"):
        Stepper(champ, DT).reset(np.zeros(3))


def test_make_inputs_builds_the_input_array(champ):
    t = np.arange(500) * DT
    zr = np.vstack([np.sin(2 * np.pi * 2 * t + i) for i in range(4)]) * 0.01
    u = make_inputs(champ, zr, DT)
    assert u.shape == (len(champ.input_names), 500)
    assert np.allclose(
        u[4:8, 1:-1],
        (0.01 * 2 * np.pi * 2 * np.cos(2 * np.pi * 2 * t + np.arange(4)[:, None]))[:, 1:-1],
        rtol=1e-3,
        atol=1e-6,
    )
    assert not u[8:].any()
    with pytest.raises(ConfigError, match="zr_m: expected 4 rows"):
        make_inputs(champ, zr[:2], DT)


def _sdof(k_n_per_m: float, c_n_s_per_m: float, m_kg: float = 1.0) -> StateSpace:
    """m x'' + c x' + k x = k u (base excitation through the spring); outputs x and x'."""
    a = np.array([[0.0, 1.0], [-k_n_per_m / m_kg, -c_n_s_per_m / m_kg]])
    return StateSpace(a, np.array([[0.0], [k_n_per_m / m_kg]]), np.eye(2), np.zeros((2, 1)))


def test_modal_equals_the_expm_step_loop_from_a_non_zero_state(champ):
    # Both are the same exact FOH recursion; they differ by rounding only, which the modal transform
    # amplifies by cond(V) (about 1e2 here): 1e-9 of each output's peak leaves a wide margin above that
    rng = np.random.default_rng(5)
    _, u = _inputs(champ, 4000, rng)
    x0 = 1e-3 * rng.standard_normal(2 * champ.n_dof)
    ss = champ.state_space()
    run = simulate_linear(ss, u, DT, x0=x0)
    ref = foh_step_loop(ss, u, DT, x0=x0)
    assert run.method == "modal" and run.reason == ""
    assert np.max(np.abs(run.y - ref) / np.abs(ref).max(axis=1, keepdims=True)) < 1e-9
    np.testing.assert_array_equal(simulate(champ, u, DT, x0=x0), run.y)


def test_single_dof_step_and_free_response_closed_form():
    # FOH is exact for a constant input, so samples equal the closed form to rounding
    wn, zeta = 2 * np.pi * 3.0, 0.2
    ss = _sdof(wn**2, 2 * zeta * wn)
    t = np.arange(3000) * DT
    wd = wn * np.sqrt(1 - zeta**2)
    decay = np.exp(-zeta * wn * t)
    shape = np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)
    step = simulate_linear(ss, np.ones((1, len(t))), DT)
    assert step.method == "modal"
    np.testing.assert_allclose(step.y[0], 1 - decay * shape, rtol=0, atol=1e-12)
    free = simulate_linear(ss, np.zeros((1, len(t))), DT, x0=np.array([0.01, 0.0]))
    np.testing.assert_allclose(free.y[0], 0.01 * decay * shape, rtol=0, atol=1e-14)
    np.testing.assert_allclose(free.y[1], -0.01 * wn**2 / wd * decay * np.sin(wd * t), rtol=0, atol=1e-12)


def test_defective_and_repeated_poles():
    t = np.arange(2000) * DT
    u = np.ones((1, len(t)))
    # critically damped: a double pole with one eigenvector (defective): the step loop runs, with a reason
    wn = 2 * np.pi * 2.0
    crit = simulate_linear(_sdof(wn**2, 2 * wn), u, DT)
    assert crit.method == "step" and "defective" in crit.reason
    np.testing.assert_allclose(crit.y[0], 1 - (1 + wn * t) * np.exp(-wn * t), rtol=0, atol=1e-12)
    # two identical uncoupled oscillators: repeated poles, but diagonalisable: the modal path, exact
    one = _sdof(wn**2, 0.4 * wn)
    two = StateSpace(
        *(np.block([[x, np.zeros_like(x)], [np.zeros_like(x), x]]) for x in (one.A, one.B, one.C, one.D))
    )
    u2 = np.vstack([np.sin(2 * np.pi * 1.5 * t), np.ones(len(t))])
    run = simulate_linear(two, u2, DT)
    assert run.method == "modal"
    ref = foh_step_loop(two, u2, DT)
    assert np.max(np.abs(run.y - ref)) < 1e-12
    # overdamped: real poles only
    over = simulate_linear(_sdof(wn**2, 6 * wn), u, DT)
    assert over.method == "modal"
    assert np.max(np.abs(over.y - foh_step_loop(_sdof(wn**2, 6 * wn), u, DT))) < 1e-12
