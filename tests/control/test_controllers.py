"""VibrationController: settings, step against batch, robustness, and the laws on exact cases.

The closed-loop cases run the published one-mode model (2.110) from beam_plant,
x2' = -1532.98 x1 - 1.62 x2 + 9.64 u, tip = -2 x1, released at 0.01 m, simulated exactly.
"""

from __future__ import annotations

import dataclasses
import math

from beam_estimation.exact_steps import adaptation_step_2x2
from beam_estimation.unknown_dynamics import (
    ExtendedStateObserver,
    NominalModel,
    RBFNetworkEstimator,
    USDE,
)
from beam_plant.plant import PlantConfig, PlantSimulation
from beam_plant.presets import make_preset
import numpy as np
from numpy.testing import assert_allclose, assert_array_equal
import pytest

from beam_control.actuator import ActuatorLimits
from beam_control.closed_loop import simulate_closed_loop
from beam_control.controllers import (
    ControlBatch,
    ControllerSettings,
    ControlStep,
    LAWS,
    one_mode_model_from_modal,
    VibrationController,
)
from beam_control.metrics import settling_time_s

K1, C1, B1 = 1532.98, 1.62, 9.64
RATE_HZ = 800.0
FIELDS = [f.name for f in dataclasses.fields(ControlBatch)]


def one_mode_plant(rate_hz: float = RATE_HZ, **changes: object) -> PlantSimulation:
    return PlantSimulation(PlantConfig(model='thesis_one_mode', sample_rate_hz=rate_hz,
                                       tip_release_m=0.01, **changes))


def controller(law: str, rate_hz: float = RATE_HZ, **changes: object) -> VibrationController:
    return VibrationController(1.0 / rate_hz, ControllerSettings(law=law, **changes))


def noisy_stream(seed: int = 3, n: int = 1200,
                 broken: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """A noisy decaying tip record [m] and voltages [V]; with NaN, inf and huge values."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE_HZ
    tip = 0.01 * np.exp(-1.5 * t) * np.cos(39.2 * t) + 2e-5 * rng.standard_normal(n)
    volts = rng.uniform(-0.6, 0.6, n)
    if broken:
        tip[rng.integers(5, n, n // 50)] = np.nan
        tip[[n // 12, n // 3]] = np.inf
        tip[n // 2] = 1e300
        volts[rng.integers(5, n, n // 50)] = np.nan
        volts[n // 4] = -np.inf
    return tip, volts


# ---- settings ---------------------------------------------------------------------------

@pytest.mark.parametrize('changes, field', [
    ({'law': 'lqr'}, 'law'),
    ({'model': NominalModel(input_gain=0.0)}, 'input_gain'),
    ({'model': (1.0, 2.0, 3.0)}, 'model'),
    ({'tip_mode_shape': 0.0}, 'tip_mode_shape'),
    ({'tip_mode_shape': math.nan}, 'tip_mode_shape'),
    ({'velocity_source': 'kalman'}, 'velocity_source'),
    ({'lipschitz_bound': 0.0}, 'lipschitz_bound'),
    ({'alpha': -1.0}, 'alpha'),
    ({'alpha': 1e9}, 'alpha'),
    ({'beta': math.inf}, 'beta'),
    ({'kp': -1.0}, 'kp'),
    ({'kd': math.nan}, 'kd'),
    ({'filter_time_constant_s': 0.0}, 'filter_time_constant_s'),
    ({'observer_bandwidth_rad_s': -5.0}, 'observer_bandwidth_rad_s'),
    ({'rbf_learning_gain': 0.0}, 'rbf_learning_gain'),
    ({'rbf_forgetting_rate_per_s': 0.0}, 'rbf_forgetting_rate_per_s'),
    ({'rbf_width': -1.0}, 'rbf_width'),
    ({'adaptation_gain': (1e11,)}, 'adaptation_gain'),
    ({'adaptation_gain': (0.0, 1e8)}, 'adaptation_gain'),
    ({'adaptation_gain': (1e40, 1e8)}, 'adaptation_gain'),
    ({'forgetting_rate_per_s': -0.1}, 'forgetting_rate_per_s'),
    ({'initial_parameters': (1.0, math.nan)}, 'initial_parameters'),
    ({'initial_parameters': (2e6, 1.0)}, 'initial_parameters'),
    ({'law': 'adaptive', 'model': NominalModel(stiffness=-5.0)}, 'initial_parameters'),
    ({'parameter_bounds': ((1.0, 0.0), (0.0, 1.0))}, 'parameter_bounds'),
    ({'parameter_bounds': ((0.0, 1.0),)}, 'parameter_bounds'),
    ({'parameter_bounds': 3.0}, 'parameter_bounds'),
    ({'limits': (-1.0, 1.0)}, 'limits'),
])
def test_settings_are_validated_naming_the_field(changes: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        ControllerSettings(**changes)


def test_settings_defaults_and_normalisation() -> None:
    settings = ControllerSettings(adaptation_gain=[1e10, 1e7], parameter_bounds=[[0, 5e3],
                                                                                 [-10, 10]])
    assert settings.adaptation_gain == (1e10, 1e7)
    assert settings.parameter_bounds == ((0.0, 5e3), (-10.0, 10.0))
    assert settings.start_parameters == (K1, C1)
    assert ControllerSettings(initial_parameters=[1.0, 2.0]).start_parameters == (1.0, 2.0)
    assert settings.limits == ActuatorLimits(-100.0, 250.0, 0.0)
    # a model outside the default box is fine for laws that do not adapt
    ControllerSettings(law='pd', model=NominalModel(stiffness=5e6))
    with pytest.raises(ValueError, match='sample_period_s'):
        VibrationController(0.0, settings)


def test_model_from_the_plants_first_mode() -> None:
    modal = make_preset('thesis_one_mode').modal_parameters()
    model = one_mode_model_from_modal(modal.natural_frequency[0], modal.damping_ratio[0],
                                      modal.input_gain[0])
    assert_allclose([model.stiffness, model.damping, model.input_gain], [K1, C1, B1],
                    rtol=1e-9)
    with pytest.raises(ValueError, match='natural_frequency_rad_s'):
        one_mode_model_from_modal(0.0, 0.01, 9.64)
    with pytest.raises(ValueError, match='input_gain'):
        one_mode_model_from_modal(39.0, 0.01, 0.0)


# ---- streaming --------------------------------------------------------------------------

@pytest.mark.parametrize('source', ['euler', 'levant'])
@pytest.mark.parametrize('law', LAWS)
def test_batch_equals_repeated_step(law: str, source: str) -> None:
    tip, volts = noisy_stream()
    # a narrow range so that the laws saturate (and 'adaptive' freezes) now and then
    changes = dict(velocity_source=source, limits=ActuatorLimits(-0.5, 0.5),
                   kp=60.0, kd=0.3, model=NominalModel(1.1 * K1, 0.8 * C1, B1))
    by_step = controller(law, **changes)
    by_batch = controller(law, **changes)
    steps = [by_step.step(y, u) for y, u in zip(tip, volts)]
    split = 517
    first = by_batch.batch(tip[:split], volts[:split])
    second = by_batch.batch(tip[split:], volts[split:])
    for name in FIELDS:
        stepped = np.array([getattr(s, name) for s in steps])
        batched = np.concatenate([getattr(first, name), getattr(second, name)])
        assert_array_equal(batched, stepped, err_msg=name)  # bit for bit
    rejected = np.count_nonzero(~np.isfinite(tip))
    assert by_batch.rejected_samples == by_step.rejected_samples == rejected > 20
    if law != 'none':
        assert np.any(first.saturated) and np.any(second.saturated)
    assert first.row(3) == steps[3]
    assert len(first) == split


@pytest.mark.parametrize('law', LAWS)
def test_no_input_produces_a_non_finite_command(law: str) -> None:
    limits = ActuatorLimits(-100.0, 250.0, slew_rate_v_per_s=1e5)
    ctrl = controller(law, limits=limits)
    bad = [math.nan, math.inf, -math.inf, 1e300, -1e308, 5e-324, 1e150, 0.0]
    volts = [math.nan, math.inf, 1e300, -1e300, 0.0]
    for y in bad:
        for u in volts:
            step = ctrl.step(y, u)
            assert math.isfinite(step.command_v)
            assert -100.0 <= step.command_v <= 250.0
    # and it recovers: ordinary samples give finite requests and a finite state again
    t = np.arange(400) / RATE_HZ
    run = ctrl.batch(0.005 * np.cos(39.2 * t), 0.0)
    assert np.all(np.isfinite(run.command_v))
    assert np.all(np.isfinite(run.requested_v[-100:]))
    assert np.all(np.isfinite(run.parameters))


@pytest.mark.parametrize('law', LAWS)
def test_a_rejected_sample_changes_no_state(law: str) -> None:
    tip, volts = noisy_stream(seed=11, n=300, broken=False)
    ctrl = controller(law)
    reference = controller(law)
    with_gap = ctrl.batch(np.insert(tip, 120, math.nan), np.insert(volts, 120, 0.3))
    without = reference.batch(tip, volts)
    assert ctrl.rejected_samples == 1 and reference.rejected_samples == 0
    for name in FIELDS:
        values = getattr(with_gap, name)
        assert_array_equal(np.delete(values, 120, axis=0), getattr(without, name),
                           err_msg=name)
    rejected = with_gap.row(120)
    assert rejected.command_v == 0.0 and rejected.requested_v == 0.0
    assert rejected.x1 == with_gap.x1[119] and rejected.parameters == with_gap.row(119).parameters
    # the fallback is 0 V clipped into the range
    shifted = controller(law, limits=ActuatorLimits(1.0, 5.0))
    assert shifted.step(math.nan, 0.0).command_v == 1.0


@pytest.mark.parametrize('law', ['usde', 'adaptive'])
def test_a_non_finite_voltage_is_replaced_by_the_previous_command(law: str) -> None:
    tip, volts = noisy_stream(seed=5, n=200, broken=False)
    volts[[0, 60, 61, 130]] = [math.nan, math.inf, math.nan, -math.inf]
    ctrl = controller(law)
    reference = controller(law)
    last_command = 0.0  # the rest voltage before the first command
    for y, u in zip(tip, volts):
        step = ctrl.step(y, u)
        assert step == reference.step(y, u if math.isfinite(u) else last_command)
        last_command = step.command_v


def test_no_law_and_the_fields_of_a_step() -> None:
    ctrl = controller('none')
    step = ctrl.step(0.004, 0.0)
    assert isinstance(step, ControlStep)
    assert step.command_v == 0.0 and step.requested_v == 0.0 and not step.saturated
    assert step.x1 == -0.002 and step.x2 == 0.0 and step.z == 20.0 * -0.002
    assert step.parameters == (K1, C1) and not step.adaptation_frozen
    assert ctrl.step(0.002, 0.0).x2 == pytest.approx(0.002 * RATE_HZ / 2.0, rel=1e-12)


# ---- the laws ---------------------------------------------------------------------------

def sliding_mode_closed_loop(t: np.ndarray, x10: float, alpha: float,
                             beta: float) -> np.ndarray:
    """x1(t) of z' = -beta z, x1' = -alpha x1 + z, from rest at x10."""
    return x10 * (np.exp(-alpha * t)
                  + alpha / (beta - alpha) * (np.exp(-alpha * t) - np.exp(-beta * t)))


def test_pd_on_the_exact_model_follows_z_dot_equals_minus_beta_z() -> None:
    # With the exact model (5.23) makes z' = -beta z in continuous time. The sampled loop
    # differs by its delays: the backward difference is the velocity half a sample late and
    # the held command acts on average half a sample late, so the error is O(h): it must
    # shrink 4 times when h does, towards the analytic solution.
    dense = np.linspace(0.0, 0.6, 600001)
    exact = sliding_mode_closed_loop(dense, -0.005, 20.0, 100.0)
    exact_settling = dense[np.flatnonzero(np.abs(exact) > 0.02 * 0.005)[-1] + 1]
    assert exact_settling == pytest.approx(0.20676, abs=1e-5)
    errors = []
    for rate in (800.0, 3200.0):
        run = simulate_closed_loop(one_mode_plant(rate), controller('pd', rate), int(0.6 * rate))
        x1 = run.tip_true_m / -2.0
        errors.append(np.max(np.abs(x1 - sliding_mode_closed_loop(run.time_s, -0.005, 20.0,
                                                                  100.0))) / 0.005)
        # the delays shift the response by a few samples (measured 3.6 h and 3.4 h)
        settled = settling_time_s(run.time_s, run.tip_true_m)
        assert abs(settled - exact_settling) < 4.0 / rate
    assert errors[0] < 0.015  # 1.36 % of the release at 800 Hz
    assert 3.8 < errors[0] / errors[1] < 4.2  # first order in h


@pytest.mark.parametrize('shape', [-2.0, 2.0])
def test_pd_classic_opposes_the_motion_whatever_the_sign_convention(shape: float) -> None:
    # tip_mode_shape = +2 with the tip read negated is the same physics: the commands agree
    plant = one_mode_plant()
    ctrl = controller('pd_classic', kp=50.0, kd=0.5, tip_mode_shape=shape)
    sign = -1.0 if shape > 0 else 1.0
    commands, tips = [], []
    for _ in range(int(4 * RATE_HZ)):
        sample = plant.sample()
        step = ctrl.step(sign * sample.measured[0], sample.measured[2])
        commands.append(step.command_v)
        tips.append(sample.true[0])
        plant.advance(step.command_v)
    reference = simulate_closed_loop(one_mode_plant(), controller('pd_classic', kp=50.0,
                                                                  kd=0.5), len(commands))
    assert_array_equal(commands, reference.command_v)
    # u = -sign(W1 b1) (kp y + kd y'), on y itself: at sample 1 (y' the backward difference)
    y0, y1 = reference.tip_measured_m[:2]
    assert reference.requested_v[1] == pytest.approx(
        50.0 * y1 + 0.5 * (y1 - y0) * RATE_HZ, rel=1e-12)
    # more damping than the open beam: settled in 0.70 s (open loop: 4.82 s)
    time_s = np.arange(len(tips)) / RATE_HZ
    assert settling_time_s(time_s, tips) < 1.0


class DisturbedPlant:
    """A matched disturbance d(t) [m/s^2] added to the input as d / b1 volts.

    The controller is told only its own command as the applied voltage, so the disturbance
    is part of Fw.
    """

    def __init__(self, plant: PlantSimulation, disturbance_mps2: float, start_s: float):
        self.plant = plant
        self.disturbance_mps2 = disturbance_mps2
        self.start_s = start_s
        self.command_v = 0.0

    def sample(self) -> object:
        sample = self.plant.sample()
        measured, true = sample.measured.copy(), sample.true.copy()
        measured[2] = true[2] = self.command_v
        return dataclasses.replace(sample, measured=measured, true=true)

    def advance(self, command_v: float) -> float:
        time_s = self.plant.index / self.plant.config.sample_rate_hz
        disturbance = self.disturbance_mps2 if time_s >= self.start_s else 0.0
        self.command_v = command_v
        self.plant.advance(command_v + disturbance / B1)
        return command_v


@pytest.mark.parametrize('law', ['pd', 'usde', 'usde_eso', 'usde_rbfnn'])
def test_estimator_laws_reject_a_step_disturbance_pd_keeps_an_offset(law: str) -> None:
    disturbance = 5.0  # m/s^2 from t = 1 s, i.e. 0.52 V at the input
    plant = DisturbedPlant(one_mode_plant(), disturbance, 1.0)
    run = simulate_closed_loop(plant, controller(law), int(3.5 * RATE_HZ))
    tail = run.time_s >= 3.0
    assert np.max(np.abs(run.tip_true_m[run.time_s < 1.0][-10:])) < 1e-8  # settled before
    if law == 'pd':
        # steady state of z' = -beta z + d: x1 = d / (alpha beta), exactly in the sampled
        # loop too (x2 = 0 there); tip = W1 x1 = -5 mm
        assert_allclose(run.tip_true_m[tail], -2.0 * disturbance / (20.0 * 100.0), rtol=1e-9)
    else:
        # (5.5) at rest: Fw_hat = k1 x1 - b1 u, and (5.23) then forces beta alpha x1 = 0
        assert np.max(np.abs(run.tip_true_m[tail])) < 1e-12
        assert_allclose(run.unknown_dynamics_mps2[tail], disturbance, rtol=1e-9)
        assert_allclose(run.command_v[tail], -disturbance / B1, rtol=1e-9)


@pytest.mark.parametrize('law, estimator', [
    ('usde', lambda h: USDE(h, NominalModel(), filter_time_constant_s=0.001)),
    ('usde_eso', lambda h: ExtendedStateObserver(h, NominalModel(),
                                                 observer_bandwidth_rad_s=1000.0)),
    ('usde_rbfnn', lambda h: RBFNetworkEstimator(h, NominalModel())),
])
def test_estimator_laws_use_the_estimators_of_beam_estimation(law: str, estimator) -> None:
    run = simulate_closed_loop(one_mode_plant(tip_noise_std_m=1e-6, noise_seed=4),
                               controller(law), 800)
    reference = estimator(1.0 / RATE_HZ).batch(run.x1, run.x2, run.applied_voltage_v)
    assert_array_equal(run.unknown_dynamics_mps2, reference[:, 0])
    assert_allclose(run.requested_v,
                    (-100.0 * run.z + K1 * run.x1 + C1 * run.x2 - 20.0 * run.x2
                     - run.unknown_dynamics_mps2) / B1, rtol=1e-9, atol=1e-12)


def test_adaptive_parameters_converge_from_a_20_percent_error() -> None:
    # thesis gains Gamma = diag(1e11, 1e8), kf = 1 ms, l = 0.1; the model 20 % high
    model = NominalModel(1.2 * K1, 1.2 * C1, B1)
    ctrl = controller('adaptive', model=model)
    run = simulate_closed_loop(one_mode_plant(), ctrl, int(3 * RATE_HZ))
    theta = run.parameters
    assert np.all(np.isfinite(theta))
    assert_array_equal(theta[0], [1.2 * K1, 1.2 * C1])
    # after the transient the stiffness is within 0.5 %, the damping within 15 %
    # (measured: 1535.98, 1.776; 20 % start error was 306.6 and 0.324)
    assert_allclose(theta[-1, 0], K1, rtol=0.005)
    assert_allclose(theta[-1, 1], C1, rtol=0.15)
    assert abs(theta[-1, 1] - C1) < 0.5 * abs(1.2 * C1 - C1)
    assert np.max(np.abs(run.tip_true_m[run.time_s > 0.5])) < 1e-5
    # the warm-up: 20 kf = 16 samples with Theta_hat held
    assert_array_equal(run.adaptation_frozen[:16], True)
    assert not np.any(run.adaptation_frozen[16:])
    # the control law is (6.10) with the estimate of the same sample
    assert_allclose(run.requested_v, (-100.0 * run.z + theta[:, 0] * run.x1
                                      + theta[:, 1] * run.x2 - 20.0 * run.x2) / B1,
                    rtol=1e-9, atol=1e-12)


def test_adaptive_stays_finite_with_absurd_gains() -> None:
    model = NominalModel(1.2 * K1, 1.2 * C1, B1)
    for gain in ((1e11, 1e8), (1e20, 1e20)):
        run = simulate_closed_loop(one_mode_plant(), controller(
            'adaptive', model=model, adaptation_gain=gain), int(2 * RATE_HZ))
        for name in ('command_v', 'requested_v', 'parameters', 'x1', 'x2', 'z'):
            assert np.all(np.isfinite(getattr(run, name))), name
        theta = run.parameters
        assert np.all((theta[:, 0] >= 0.0) & (theta[:, 0] <= 1e6))
        assert np.all((theta[:, 1] >= -1e3) & (theta[:, 1] <= 1e3))
        # even at 1e20 (Gamma h P ~ 1e14) the exact step lands on P^-1 Q
        assert_allclose(theta[-1, 0], K1, rtol=0.005)
        assert_allclose(theta[-1, 1], C1, rtol=0.15)


def test_adaptive_anti_windup_freezes_while_saturated_and_projects() -> None:
    model = NominalModel(1.2 * K1, 1.2 * C1, B1)
    bounds = ((1000.0, 2000.0), (0.0, 10.0))
    ctrl = controller('adaptive', model=model, limits=ActuatorLimits(-0.05, 0.05),
                      parameter_bounds=bounds)
    run = simulate_closed_loop(one_mode_plant(), ctrl, int(2 * RATE_HZ))
    theta = run.parameters
    assert run.saturated.sum() > 100
    assert np.all(run.command_v >= -0.05) and np.all(run.command_v <= 0.05)
    after_saturation = np.flatnonzero(run.saturated[:-1]) + 1
    assert_array_equal(theta[after_saturation], theta[after_saturation - 1])
    assert np.all(run.adaptation_frozen[after_saturation])
    for column, (low, high) in enumerate(bounds):
        assert np.all((theta[:, column] >= low) & (theta[:, column] <= high))
    assert np.any(theta[:, 0] == 1000.0) or np.any(theta[:, 1] == 0.0)  # projection acted
    assert np.any(~run.adaptation_frozen)


def test_adaptive_exact_parameter_step_against_the_matrix_exponential() -> None:
    """The Ch. 6 Theta_hat step, adaptation_step_2x2(..., tau=h, sign=+1)."""
    from scipy.linalg import expm

    rng = np.random.default_rng(2)
    for _ in range(20):
        root = rng.normal(size=(2, 2)) * rng.uniform(1e-4, 1e-2)
        p = root @ root.T
        n = rng.normal(size=2) * 1e-3
        gamma = np.array([10 ** rng.uniform(5, 9), 10 ** rng.uniform(3, 7)])
        theta = rng.normal(size=2) * 1000
        h = 1.25e-3
        g = np.sqrt(gamma)
        # the augmented system [Theta; 1]' = [[-Gamma P, Gamma N], [0, 0]] [Theta; 1]
        block = np.zeros((3, 3))
        block[:2, :2] = -gamma[:, None] * p * h
        block[:2, 2] = gamma * n * h
        expected = (expm(block) @ np.r_[theta, 1.0])[:2]
        got = adaptation_step_2x2(*theta, p[0, 0], p[0, 1], p[1, 1], *n, *g, tau=h, sign=1.0)
        assert_allclose(got, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())
    # singular P: Theta moves by h Gamma N; huge Gamma P h: Theta = P^-1 N
    assert_allclose(adaptation_step_2x2(1.0, 2.0, 0.0, 0.0, 0.0, 3.0, 4.0, 10.0, 100.0,
                                        tau=0.5, sign=1.0),
                    [1.0 + 0.5 * 100 * 3.0, 2.0 + 0.5 * 1e4 * 4.0], rtol=1e-12)
    p = np.array([[2.0, 0.5], [0.5, 1.0]])
    assert_allclose(adaptation_step_2x2(0.0, 0.0, 2.0, 0.5, 1.0, 1.0, 1.0, 1e10, 1e10,
                                        tau=1.0, sign=1.0),
                    np.linalg.solve(p, [1.0, 1.0]), rtol=1e-12)


# ---- runtime changes --------------------------------------------------------------------

def test_set_gains_keeps_state_and_validates() -> None:
    tip = 0.005 * np.cos(39.2 * np.arange(200) / RATE_HZ)
    ctrl = controller('usde')
    same = controller('usde')
    ctrl.batch(tip[:100], 0.0)
    same.batch(tip[:100], 0.0)
    ctrl.set_gains(beta=150.0, alpha=25.0)
    assert ctrl.settings.beta == 150.0 and ctrl.settings.alpha == 25.0
    changed, unchanged = ctrl.step(tip[100], 0.0), same.step(tip[100], 0.0)
    # the estimator state is kept: same x1, x2 and Fw_hat; the law uses the new gains
    assert (changed.x1, changed.x2, changed.unknown_dynamics_mps2) == (
        unchanged.x1, unchanged.x2, unchanged.unknown_dynamics_mps2)
    assert changed.z == 25.0 * changed.x1 + changed.x2
    assert changed.requested_v == pytest.approx(
        (-150.0 * changed.z + K1 * changed.x1 + C1 * changed.x2 - 25.0 * changed.x2
         - changed.unknown_dynamics_mps2) / B1, rel=1e-12)
    with pytest.raises(ValueError, match='beta'):
        ctrl.set_gains(beta=-1.0)
    with pytest.raises(ValueError, match='law'):
        ctrl.set_gains(law='pd')
    assert ctrl.settings.beta == 150.0
    ctrl.set_gains(limits=ActuatorLimits(-0.01, 0.01))
    assert abs(ctrl.step(0.01, 0.0).command_v) <= 0.01


def test_adaptive_reset_and_runtime_gain() -> None:
    ctrl = controller('adaptive', model=NominalModel(1.2 * K1, 1.2 * C1, B1))
    simulate_closed_loop(one_mode_plant(), ctrl, 800)
    learned = ctrl.parameters
    assert learned != (1.2 * K1, 1.2 * C1)
    ctrl.set_gains(adaptation_gain=(1e9, 1e6))
    assert ctrl.parameters == learned
    ctrl.reset(keep_parameters=True)
    assert ctrl.parameters == learned and ctrl.rejected_samples == 0
    assert ctrl.step(0.0, 0.0).parameters == learned
    ctrl.reset()
    assert ctrl.parameters == (1.2 * K1, 1.2 * C1)


def test_measurement_lowpass_has_unit_dc_gain_and_minus_3_db_at_its_cutoff() -> None:
    """The prewarped bilinear Butterworth: a constant passes from the first sample; a sine
    at the cut-off comes out at 1/sqrt(2) of its amplitude once the transient is gone."""
    period = 1.0 / 800.0
    settings = ControllerSettings(law='pd', measurement_lowpass_hz=15.0, alpha=1.0, beta=1.0)
    controller = VibrationController(period, settings)
    constant = controller.batch(np.full(50, 0.004), 0.0)
    assert_allclose(constant.x1, 0.004 / -2.0, rtol=1e-12, atol=0)
    controller.reset()
    t = np.arange(8000) * period
    steps = controller.batch(0.002 * np.sin(2 * np.pi * 15.0 * t), 0.0)
    amplitude = np.max(np.abs(steps.x1[4000:])) * 2.0
    assert amplitude / 0.002 == pytest.approx(1 / math.sqrt(2), rel=2e-3)


def test_measurement_lowpass_batch_equals_step_and_is_validated() -> None:
    period = 1.0 / 800.0
    settings = ControllerSettings(law='usde', measurement_lowpass_hz=10.0)
    rng = np.random.default_rng(4)
    tips = 0.003 * np.cos(np.arange(600) * 0.03) + 1e-5 * rng.standard_normal(600)
    tips[100] = math.nan
    first = VibrationController(period, settings)
    stepped = [first.step(y, 0.0).command_v for y in tips]
    second = VibrationController(period, settings)
    assert_array_equal(second.batch(tips, 0.0).command_v, stepped)
    with pytest.raises(ValueError, match='measurement_lowpass_hz'):
        ControllerSettings(measurement_lowpass_hz=-1.0)
    with pytest.raises(ValueError, match='Nyquist'):
        VibrationController(period, ControllerSettings(measurement_lowpass_hz=400.0))
