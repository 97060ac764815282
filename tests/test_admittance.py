import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.errors import AdmittanceParameterError
from sim.mujoco.admittance import (
    AdmittanceLaw,
    AdmittanceParams,
    AdmittanceState,
    RestWindow,
    WrenchFilter,
)


def _run(law: AdmittanceLaw, wrench: np.ndarray, steps: int) -> np.ndarray:
    state = AdmittanceState()
    out = np.empty((steps + 1, 6))
    out[0] = state.offset
    for i in range(steps):
        state = law.step(state, wrench)
        out[i + 1] = state.offset
    return out


def _spd(rng: np.random.Generator, scale: float) -> np.ndarray:
    A = rng.normal(size=(6, 6))
    return scale * (A @ A.T / 6 + np.eye(6))


def test_step_response_matches_the_analytic_solution():
    m, k, zeta, f = 2.0, 300.0, 0.4, 3.0
    params = AdmittanceParams.from_natural(
        mass=m, inertia=0.1, stiffness=k, stiffness_rotation=5.0, damping_ratio=zeta
    )
    dt = 2e-3
    x = _run(AdmittanceLaw(params, dt), np.array([0, 0, 0, f, 0, 0]), 500)[:, 3]
    wn = math.sqrt(k / m)
    wd = wn * math.sqrt(1 - zeta**2)
    t = dt * np.arange(501)
    analytic = f / k * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t)
                                                       + zeta / math.sqrt(1 - zeta**2)
                                                       * np.sin(wd * t)))
    # Exact zero-order-hold discretisation: equal at every sample, not just approximately.
    np.testing.assert_allclose(x, analytic, atol=1e-12)


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.6])
def test_overshoot_gives_the_damping_ratio(zeta):
    m, k = 1.0, 200.0
    params = AdmittanceParams.from_natural(
        mass=m, inertia=0.01, stiffness=k, stiffness_rotation=1.0, damping_ratio=zeta
    )
    assert params.damping_ratio[3] == pytest.approx(zeta)
    x = _run(AdmittanceLaw(params, 1e-4), np.array([0, 0, 0, 0, 0, 1.0]), 6000)[:, 5]
    overshoot = x.max() * k - 1.0
    # Invert the overshoot formula: zeta = -ln(Mp) / sqrt(pi^2 + ln(Mp)^2).
    measured = -math.log(overshoot) / math.sqrt(math.pi**2 + math.log(overshoot) ** 2)
    assert measured == pytest.approx(zeta, rel=1e-3)
    assert overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=2e-3)


def test_critically_damped_has_no_overshoot():
    params = AdmittanceParams.from_natural(mass=1.0, inertia=0.01, stiffness=200.0,
                                           stiffness_rotation=1.0, damping_ratio=1.0)
    x = _run(AdmittanceLaw(params, 1e-3), np.array([0, 0, 0, 2.0, 0, 0]), 3000)[:, 3]
    assert x.max() <= 2.0 / 200.0 + 1e-12
    assert x[-1] == pytest.approx(0.01, rel=1e-6)


def test_steady_state_is_inverse_stiffness_times_wrench_for_full_matrices():
    rng = np.random.default_rng(4)
    params = AdmittanceParams(M=_spd(rng, 1.0), B=_spd(rng, 40.0), K=_spd(rng, 200.0))
    law = AdmittanceLaw(params, 5e-3)
    w = rng.normal(size=6)
    x = _run(law, w, 4000)
    np.testing.assert_allclose(x[-1], np.linalg.solve(params.K, w), atol=1e-10)
    np.testing.assert_allclose(law.steady_state(w), np.linalg.solve(params.K, w))


def test_two_half_steps_equal_one_full_step():
    rng = np.random.default_rng(1)
    params = AdmittanceParams(M=_spd(rng, 1.0), B=_spd(rng, 10.0), K=_spd(rng, 100.0))
    s0 = AdmittanceState(offset=rng.normal(size=6) * 1e-3, velocity=rng.normal(size=6) * 1e-2)
    w = rng.normal(size=6)
    full = AdmittanceLaw(params, 4e-3).step(s0, w)
    half = AdmittanceLaw(params, 2e-3)
    two = half.step(half.step(s0, w), w)
    np.testing.assert_allclose(two.offset, full.offset, atol=1e-14)
    np.testing.assert_allclose(two.velocity, full.velocity, atol=1e-12)


def test_rotational_offset_is_a_rotation_about_the_torque_axis():
    k_rot = 4.0
    params = AdmittanceParams.from_natural(mass=1.0, inertia=0.02, stiffness=200.0,
                                           stiffness_rotation=k_rot, damping_ratio=1.0)
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    torque = 0.2 * axis
    law = AdmittanceLaw(params, 1e-3)
    state = AdmittanceState()
    for _ in range(3000):
        state = law.step(state, np.r_[torque, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(state.offset[:3], torque / k_rot, atol=1e-9)
    np.testing.assert_allclose(state.offset[3:], 0.0, atol=1e-15)
    R = state.T_desired_compliant[:3, :3]
    rv = Rotation.from_matrix(R).as_rotvec()
    assert np.linalg.norm(rv) == pytest.approx(0.2 / k_rot, rel=1e-9)
    np.testing.assert_allclose(rv / np.linalg.norm(rv), axis, atol=1e-9)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)


def test_target_wrench_enters_like_eq_2():
    params = AdmittanceParams.from_natural(mass=1.0, inertia=0.02, stiffness=100.0,
                                           stiffness_rotation=1.0)
    law = AdmittanceLaw(params, 1e-3)
    s = AdmittanceState()
    f = np.array([0, 0, 0, 1.0, 0, 0])
    a = law.step(s, f, wrench_target=f)
    b = law.step(s, 2 * f)
    np.testing.assert_allclose(a.offset, b.offset)


def test_pure_damper_drifts_at_force_over_damping():
    params = AdmittanceParams.from_natural(mass=1.0, inertia=0.02, stiffness=0.0,
                                           stiffness_rotation=1.0, damping_ratio=1.0)
    b = params.B[4, 4]
    law = AdmittanceLaw(params, 1e-3)
    s = AdmittanceState()
    for _ in range(12000):
        s = law.step(s, np.array([0, 0, 0, 0, 0.5, 0]))
    assert s.velocity[4] == pytest.approx(0.5 / b, rel=1e-6)
    with pytest.raises(AdmittanceParameterError, match="singular"):
        law.steady_state(np.ones(6))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"M": -np.ones(6), "B": np.ones(6), "K": np.ones(6)}, "positive definite"),
        ({"M": np.ones(6), "B": -np.ones(6), "K": np.ones(6)}, "semi-definite"),
        ({"M": np.ones(6), "B": np.ones(6), "K": np.triu(np.ones((6, 6)))}, "symmetric"),
        ({"M": np.ones(5), "B": np.ones(6), "K": np.ones(6)}, "finite"),
    ],
)
def test_bad_parameters_are_rejected(kwargs, match):
    with pytest.raises(AdmittanceParameterError, match=match):
        AdmittanceParams(**kwargs)


def test_bad_period_and_wrench_are_rejected():
    params = AdmittanceParams(M=np.ones(6), B=np.ones(6), K=np.ones(6))
    with pytest.raises(AdmittanceParameterError, match="dt"):
        AdmittanceLaw(params, 0.0)
    with pytest.raises(AdmittanceParameterError, match="wrench"):
        AdmittanceLaw(params, 1e-3).step(AdmittanceState(), np.array([np.nan] * 6))


def _rest_time(window, t, x, ready=None):
    """First time at which ``window`` reports rest on the samples ``x`` at times ``t``."""
    for i, (ti, xi) in enumerate(zip(t, x, strict=True)):
        if window.update(ti, xi, ready=True if ready is None else ready[i]):
            return ti
    return None


def test_rest_window_separates_a_drift_from_its_rate_limit():
    t = np.arange(0, 1.0, 1e-3)
    # A steady drift just under the rate is at rest after one window; just over, never.
    slow = RestWindow(np.array([1e-3]), 0.1)
    assert _rest_time(slow, t, (0.99e-3 * t)[:, None]) == pytest.approx(0.1, abs=1e-9)
    fast = RestWindow(np.array([1e-3]), 0.1)
    assert _rest_time(fast, t, (1.01e-3 * t)[:, None]) is None


def test_rest_window_ignores_zero_mean_jitter_and_counts_from_ready():
    t = np.arange(0, 1.0, 1e-3)
    # Zero-mean jitter whose instantaneous rate (0.5 m/s) is 5000 times the limit: at rest, one
    # window after the fingers are ready.
    x = (4e-5 * np.sign(np.sin(2 * np.pi * 50 * t + 0.1)))[:, None]
    w = RestWindow(np.array([1e-3]), 0.1)
    assert _rest_time(w, t, x, ready=t >= 0.3) == pytest.approx(0.4, abs=1.5e-3)
    assert abs(w.slope[0]) < 1e-3
    # A jump is motion: no rest until the window has (almost) left it behind.
    w = RestWindow(np.array([1e-3]), 0.1)
    jump = np.where(t >= 0.05, 5e-4, 0.0)[:, None]
    assert 0.13 < _rest_time(w, t, jump) <= 0.151


def test_rest_window_rejects_bad_input():
    with pytest.raises(AdmittanceParameterError, match="rate"):
        RestWindow(np.array([-1.0]), 0.1)
    with pytest.raises(AdmittanceParameterError, match="duration"):
        RestWindow(np.array([1.0]), 0.0)
    with pytest.raises(AdmittanceParameterError, match="shape"):
        RestWindow(np.array([1.0, 1.0]), 0.1).update(0.0, np.zeros(3))


def test_wrench_filter_step_response_gain_and_bandwidth():
    dt, fc = 1e-3, 10.0
    f = WrenchFilter(fc, dt)
    a = 1.0 - math.exp(-2 * math.pi * fc * dt)
    f.update(np.zeros(6))
    y = np.array([f.update(np.ones(6))[3] for _ in range(500)])
    # Exact discretisation: the step response is 1 - (1 - a)^k, and a constant passes unchanged.
    assert np.allclose(y, 1.0 - (1.0 - a) ** np.arange(1, 501), atol=1e-12)
    # A sinusoid at the cut-off comes out at -3 dB (1/sqrt(2), to the discretisation's 1e-3).
    t = np.arange(0, 2.0, dt)
    g = WrenchFilter(fc, dt)
    out = np.array([g.update(np.full(6, math.sin(2 * math.pi * fc * ti)))[0] for ti in t])
    assert np.max(np.abs(out[1000:])) == pytest.approx(1 / math.sqrt(2), rel=2e-2)
    # White noise: the output's std is the documented noise gain.
    rng = np.random.default_rng(0)
    h = WrenchFilter(fc, dt)
    noise = np.array([h.update(x) for x in rng.normal(size=(40000, 6))])[1000:]
    assert np.std(noise) == pytest.approx(h.noise_gain, rel=0.05)


def test_wrench_filter_off_passes_the_wrench_unchanged_and_rejects_bad_input():
    w = np.arange(6.0)
    assert np.array_equal(WrenchFilter(0.0, 1e-3).update(w), w)
    with pytest.raises(AdmittanceParameterError, match="cutoff"):
        WrenchFilter(-1.0, 1e-3)
    with pytest.raises(AdmittanceParameterError, match="dt"):
        WrenchFilter(5.0, 0.0)
