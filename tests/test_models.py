"""The obstacles' motion models (estimation/models.py, bank_imm.py,
tracking.py) against closed forms, finite differences and each other.

Oracles: the straight line and the circle (an obstacle turning at w with
speed V from heading phi is at p + V/w [sin(phi + w t) - sin(phi),
cos(phi) - cos(phi + w t)]), central finite differences of the transitions
(Jacobians of the EKF and of the predictions), the single-obstacle
`ObstacleEstimator` for the bank's new models, and the IMM with no switching
and a prior on one model against that model's own filter.
"""

import os

import numpy as np
import pytest

from pfs_drake.estimation.bank import ObstacleEstimatorBank
from pfs_drake.estimation.bank_imm import ImmEstimatorBank, markov_matrix, mixture
from pfs_drake.estimation.estimator import (
    EstimatorParams,
    ObstacleEstimator,
    SensorParams,
    SimulateObstacleTracking,
)
from pfs_drake.estimation.kalman import initial_covariance
from pfs_drake.estimation.models import (
    arc_terms,
    ctrv_step,
    cv_transition_matrix,
    predict_states,
)
from pfs_drake.estimation.tracking import SimulateBankTracking
from pfs_drake.model.obstacle import ObstacleMotion, TrajectoryMotion
from pfs_drake.prediction.occupancy import predict_poses
from pfs_drake.scenario import (
    ScenarioError,
    build_scenario,
    load_scenario,
    plan_offline,
)
from pfs_drake.sim.simulate import simulate

MODELS = ("constant_acceleration", "constant_velocity", "ctrv", "imm")


def circle_samples(V=2.0, w=0.2, phi=0.3, t_end=20.0, dt=0.05):
    """[t, x, y, yaw] of the circle (yaw = heading) from the origin."""
    t = np.arange(0.0, t_end + 1e-9, dt)
    x = V / w * (np.sin(phi + w * t) - np.sin(phi))
    y = V / w * (np.cos(phi) - np.cos(phi + w * t))
    return np.column_stack([t, x, y, phi + w * t])


def test_arc_terms_series_meets_closed_form_and_derivatives():
    # On both sides of the series threshold |w t| = 1e-4 the two forms agree
    # to rounding (the series' first omitted term is ~(w t)^4 t / 120).
    t = 2.0
    for w in (0.49e-4, 0.51e-4):
        S, C, dS, dC = arc_terms(w, t)
        np.testing.assert_allclose(S, np.sin(w * t) / w, rtol=1e-12)
        np.testing.assert_allclose(C, (1 - np.cos(w * t)) / w, rtol=1e-6, atol=1e-14)
    # Derivatives against central differences (h = 1e-6: error ~h^2 t^3).
    for w in (1e-6, 0.3, -1.2):
        h = 1e-6
        Sp, Cp, _, _ = arc_terms(w + h, t)
        Sm, Cm, _, _ = arc_terms(w - h, t)
        _, _, dS, dC = arc_terms(w, t)
        np.testing.assert_allclose(dS, (Sp - Sm) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(dC, (Cp - Cm) / (2 * h), atol=1e-7)


@pytest.mark.parametrize("w", [0.0, 1e-7, 0.2, -0.8])
def test_ctrv_step_is_the_circle_and_its_jacobian(w):
    V, phi, dt = 2.0, 0.3, 0.7
    mean = np.array([1.0, -2.0, V * np.cos(phi), V * np.sin(phi), 0, 0, phi, w])
    out, F = ctrv_step(mean[None], np.array([dt]))
    if abs(w) > 1e-6:
        x = 1.0 + V / w * (np.sin(phi + w * dt) - np.sin(phi))
        y = -2.0 + V / w * (np.cos(phi) - np.cos(phi + w * dt))
    else:
        x, y = 1.0 + V * np.cos(phi) * dt, -2.0 + V * np.sin(phi) * dt
    np.testing.assert_allclose(out[0, :2], [x, y], atol=1e-12)
    np.testing.assert_allclose(np.hypot(*out[0, 2:4]), V, rtol=1e-14)
    np.testing.assert_allclose(out[0, 6], phi + w * dt, atol=1e-15)
    h = 1e-6
    J = np.empty((8, 8))
    for i in range(8):
        e = np.zeros(8)
        e[i] = h
        J[:, i] = (
            ctrv_step((mean + e)[None], [dt])[0] - ctrv_step((mean - e)[None], [dt])[0]
        )[0] / (2 * h)
    np.testing.assert_allclose(F[0], J, atol=1e-8)


def test_cv_transition_pins_acceleration():
    F = cv_transition_matrix(0.5)
    m = F @ np.array([0, 0, 1.0, 2.0, 3.0, 4.0, 0.1, 0.2])
    np.testing.assert_array_equal(m, [0.5, 1.0, 1.0, 2.0, 0.0, 0.0, 0.2, 0.2])


@pytest.mark.parametrize("model", MODELS)
def test_predict_states_closed_forms_and_jacobian(model):
    rng = np.random.default_rng(4)
    est = np.array([1.0, 2.0, 1.5, -0.5, 0.3, 0.2, 0.4, 0.25])
    A = rng.normal(size=(8, 8))
    P = A @ A.T * 1e-2
    t = np.array([0.0, 1.0, 2.0, 4.0])
    poses, cov = predict_states(model, est, P, t)
    p, v, a, w = est[:2], est[2:4], est[4:6], est[7]
    if model == "constant_acceleration":
        expect = p + np.outer(t, v) + 0.5 * np.outer(t * t, a)
    elif model == "constant_velocity":
        expect = p + np.outer(t, v)
    else:
        V, phi = np.hypot(*v), np.arctan2(v[1], v[0])
        arc = np.column_stack(
            [
                V / w * (np.sin(phi + w * t) - np.sin(phi)),
                V / w * (np.cos(phi) - np.cos(phi + w * t)),
            ]
        )
        expect = p + arc
        if model == "imm":  # plus the acceleration along v
            a_t = (a @ v) / (v @ v) * v
            expect = expect + 0.5 * np.outer(t * t, a_t)
    np.testing.assert_allclose(poses[:, :2], expect, atol=1e-12)
    np.testing.assert_allclose(poses[:, 2], est[6] + w * t, atol=1e-15)
    # J P J^T with J by central differences of the positions.
    h = 1e-6
    J = np.empty((len(t), 2, 8))
    for i in range(8):
        e = np.zeros(8)
        e[i] = h
        J[:, :, i] = (
            predict_states(model, est + e, P, t)[0][:, :2]
            - predict_states(model, est - e, P, t)[0][:, :2]
        ) / (2 * h)
    np.testing.assert_allclose(cov, J @ P @ J.transpose(0, 2, 1), atol=1e-8)


def test_predict_poses_dispatches_and_keeps_the_paper_model():
    est = np.array([1.0, 2.0, 1.5, -0.5, 0.3, 0.2, 0.4, 0.25])
    P = initial_covariance(EstimatorParams())
    t = np.linspace(0, 8, 81)
    poses, sigma = predict_poses(est, P, t)
    other, cov = predict_states("constant_acceleration", est, P, t)
    np.testing.assert_allclose(poses, other, atol=1e-12)
    lam = np.linalg.eigvalsh(cov)[:, -1]
    np.testing.assert_allclose(sigma, np.sqrt(lam), rtol=1e-9)
    poses_cv, sigma_cv = predict_poses(est, P, t, model="constant_velocity")
    np.testing.assert_allclose(poses_cv[:, 0], est[0] + est[2] * t, atol=1e-12)
    assert np.all(sigma_cv <= sigma + 1e-12)  # no acceleration spread


@pytest.mark.parametrize("model", ["constant_velocity", "ctrv"])
def test_bank_matches_the_single_estimator(model):
    # The bank's new models against `ObstacleEstimator` (the same filter,
    # one obstacle, F and Q formed per step instead of cached): the same
    # IEEE operations up to the matrices' construction, so a few ulps.
    motion = TrajectoryMotion(circle_samples())
    sensor = SensorParams()
    params = EstimatorParams(model=model)
    chain = SimulateObstacleTracking(motion, sensor, params, t_end=6.0, seed=3)
    bank = SimulateBankTracking([motion], sensor, params, t_end=6.0, seed=3)
    np.testing.assert_allclose(bank.estimate[0], chain.estimate, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(
        bank.covariance[0], chain.covariance, rtol=1e-9, atol=1e-12
    )


def test_single_estimator_refuses_imm():
    with pytest.raises(ValueError, match="imm"):
        ObstacleEstimator(EstimatorParams(model="imm"))
    with pytest.raises(ValueError, match="model"):
        EstimatorParams(model="kalman")
    with pytest.raises(ValueError, match="imm_prior"):
        EstimatorParams(model="imm", imm_prior=(0.5, 0.5, 0.5))


@pytest.mark.parametrize(
    "prior, model",
    [
        ((1.0, 0.0, 0.0), "constant_acceleration"),
        ((0.0, 1.0, 0.0), "constant_velocity"),
        ((0.0, 0.0, 1.0), "ctrv"),
    ],
)
def test_imm_without_switching_is_its_single_model(prior, model):
    # Pi = I and the prior on one model: the mixing keeps each filter's own
    # state, the other models keep probability 0, and the mixture is the
    # model's filter (tolerance: the mixture's arithmetic, sum of 1 x value
    # and 0 x others, is exact; the yaw wrap of the mixture too).
    motions = [
        TrajectoryMotion(circle_samples()),
        ObstacleMotion(position=(0, 0), velocity=(1.0, 0.2), acceleration=(0.2, 0)),
    ]
    sensor = SensorParams()
    imm = SimulateBankTracking(
        motions,
        sensor,
        EstimatorParams(model="imm", imm_stay_probability=1.0, imm_prior=prior),
        t_end=5.0,
        seed=5,
    )
    single = SimulateBankTracking(
        motions, sensor, EstimatorParams(model=model), t_end=5.0, seed=5
    )
    np.testing.assert_allclose(imm.estimate, single.estimate, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        imm.covariance, single.covariance, rtol=1e-10, atol=1e-14
    )


def test_imm_mixing_helpers():
    Pi = markov_matrix(0.9)
    np.testing.assert_allclose(Pi.sum(axis=1), 1.0)
    assert Pi[0, 0] == 0.9 and Pi[0, 1] == pytest.approx(0.05)
    # The mixture's moments: two point masses at yaw +-(pi - 0.1) mix to
    # yaw pi (the short way round), not 0.
    x = np.zeros((2, 8))
    x[0, 6], x[1, 6] = np.pi - 0.1, -np.pi + 0.1
    x[0, 0], x[1, 0] = 1.0, 3.0
    mean, cov = mixture(x, np.zeros((2, 8, 8)), np.array([0.5, 0.5]))
    assert abs(abs(mean[6]) - np.pi) < 1e-12
    assert mean[0] == pytest.approx(2.0)
    assert cov[0, 0] == pytest.approx(1.0)  # spread of the means
    assert cov[6, 6] == pytest.approx(0.01)


def test_imm_probabilities_follow_the_motion():
    # On a circle the CTRV filter explains the measurements best.
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from pfs_drake.estimation.bank import AddObstacleSensorBank

    builder = DiagramBuilder()
    motion = TrajectoryMotion(circle_samples(V=3.0, w=0.4))
    sensors = AddObstacleSensorBank(builder, [motion], SensorParams(), t_end=10.0)
    dut = builder.AddSystem(ImmEstimatorBank(EstimatorParams(model="imm"), 1))
    builder.Connect(sensors.get_output_port(0), dut.get_input_port(0))
    diagram = builder.Build()
    sim = Simulator(diagram)
    diagram.SetRandomContext(sim.get_mutable_context(), RandomGenerator(2))
    sim.AdvanceTo(10.0)
    mu = dut.mode_probabilities(dut.GetMyContextFromRoot(sim.get_context()))[0]
    # The Markov chain (stay 0.95) keeps every model above (1 - 0.95) / 2
    # per step, so the CTRV filter's probability stays well below 1 (0.49
    # measured, prior 1/3): it must be the largest.
    assert mu.argmax() == 2 and mu[2] > 0.4, f"model probabilities {mu} on a circle"


@pytest.mark.parametrize("model", MODELS)
def test_filters_track_a_circle(model):
    # Noise-free measurements (sigma floored 1e-4 m in the filter's model):
    # the turning models predict the circle 4 s ahead within centimetres;
    # the straight-line models are off by the arc's sagitta order
    # (V w t^2 / 2 = 3.2 m at 4 s for CV; CA follows the centripetal
    # acceleration, whose direction turns, so it is off too).
    V, w = 2.0, 0.2
    motion = TrajectoryMotion(circle_samples(V=V, w=w))
    sensor = SensorParams(sigma_x=0.0, sigma_y=0.0, sigma_yaw=0.0)
    params = EstimatorParams(model=model, sigma_x=1e-4, sigma_y=1e-4, sigma_yaw=1e-4)
    tracks = SimulateBankTracking([motion], sensor, params, t_end=12.0, seed=0)
    k = int(np.searchsorted(tracks.times, 10.0))
    poses, _ = predict_states(
        model, tracks.estimate[0, k], tracks.covariance[0, k], [4.0]
    )
    truth = motion.state_at(np.array([tracks.times[k] + 4.0]))[0]
    error = np.hypot(*(poses[0, :2] - truth[:2]))
    if model == "ctrv":
        assert error < 0.05, error
    elif model == "imm":
        # The mixture carries the straight-line filters' share (their
        # velocity lags the turning one): 0.14 m measured, a 20th of CV's.
        assert error < 0.25, error
    else:
        assert error > 0.5, error


def test_bank_default_model_unchanged_class():
    # The default builds the bank that existed before the models.
    dut = ObstacleEstimatorBank(EstimatorParams(), 2)
    assert type(dut) is ObstacleEstimatorBank
    assert dut._propagator.model == "constant_acceleration"


CASE_STUDY = os.path.join(
    os.path.dirname(__file__), "..", "diagrams", "scenarios", "kyriakopoulos1993.yaml"
)


def _with_sections(tmp_path, text: str) -> str:
    path = tmp_path / "s.yaml"
    path.write_text(open(CASE_STUDY).read() + text)
    return str(path)


def test_estimator_section_loads_and_names_bad_fields(tmp_path):
    dut = load_scenario(CASE_STUDY)
    assert dut.estimator.model == "constant_acceleration"
    assert build_scenario(dut, plan_offline(dut)).estimator.model == (
        "constant_acceleration"
    )
    dut = load_scenario(
        _with_sections(tmp_path, "estimator: {model: imm, imm_stay_probability: 0.9}\n")
    )
    built = build_scenario(dut)
    assert built.estimator.model == "imm"
    assert built.estimator.imm_stay_probability == 0.9
    assert built.st_planner.prediction_model == "imm"
    with pytest.raises(ScenarioError, match="estimator.model"):
        load_scenario(_with_sections(tmp_path, "estimator: {model: kalman}\n"))
    with pytest.raises(ScenarioError, match="st_planner.occupancy"):
        load_scenario(_with_sections(tmp_path, "st_planner: {occupancy: wide}\n"))


@pytest.mark.parametrize(
    "sections",
    [
        "estimator: {model: ctrv}\n",
        "estimator: {model: imm}\nst_planner: {occupancy: calibrated}\n",
        # Scored against the sensor's measurements (the diagram connects
        # `obstacle_{j}_measurement`), with the pooled warm-up.
        "st_planner: {occupancy: calibrated, occupancy_scores: measurement, "
        "occupancy_warmup: pooled}\n",
        # The scaled warm-up with the covariance floor.
        "st_planner: {occupancy: calibrated, occupancy_scores: measurement, "
        "occupancy_warmup: scaled, occupancy_floor: true}\n",
    ],
)
def test_case_study_runs_with_other_models(tmp_path, sections):
    # The whole diagram with a non-default model (and the calibrated set):
    # the run arrives, and the estimate it logs follows the obstacle (the
    # case study's obstacle moves with constant velocity: every model
    # tracks it within the noise once converged).
    scenario = load_scenario(_with_sections(tmp_path, sections))
    result = simulate(scenario, controller="st_planner")
    assert result.summary["arrived"], result.summary
    columns = list(result.columns)
    t = result.log[:, columns.index("t")]
    late = t > 2.0
    for axis in ("x", "y"):
        est = result.log[late, columns.index(f"obs0_{axis}_est")]
        true = result.log[late, columns.index(f"obs0_{axis}")]
        # The largest of ~1000 filtered errors with 2 cm noise: ~4 sigma
        # of the filtered position (1-1.5 cm), 5.2 cm measured with imm.
        assert np.max(np.abs(est - true)) < 0.1, axis
