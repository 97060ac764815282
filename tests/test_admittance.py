import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.errors import AdmittanceParameterError
from sim.mujoco.admittance import AdmittanceLaw, AdmittanceParams, AdmittanceState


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
