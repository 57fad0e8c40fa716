import dataclasses

import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff
from pydrake.multibody.plant import MultibodyPlant
from pydrake.symbolic import Evaluate, Expression, MakeVectorVariable

from exo_drake.control.adaptive import AdaptiveControllerParams
from exo_drake.control.fused import FusedUpperLimbController
from exo_drake.control.reference_model import ReferenceModelParams
from exo_drake.experiments.upper_limb import (
    UpperLimbScenario,
    build_upper_limb,
    eq19_scenario,
    initial_context,
)
from exo_drake.experiments.fused_arm import FusedCoupledArm
from exo_drake.experiments.fused_loop import FusedEq19Loop, FusedSectionVLoop
from exo_drake.faults import SENSOR_FAULTS, Fault
from exo_drake.robot.actuators import DeadzoneParams
from exo_drake.simulation import simulate

pytestmark = pytest.mark.filterwarnings("ignore:.*Assumption 3")
AGREEMENT_RAD = 1e-9


def replace(s, **kw):
    """``s`` with ``field=value`` or ``part__field=value`` replaced."""
    for key, value in kw.items():
        part, field = key.split("__") if "__" in key else (None, key)
        s = (dataclasses.replace(s, **{field: value}) if part is None else dataclasses.replace(
            s, **{part: dataclasses.replace(getattr(s, part), **{field: value})}))
    return s


def largest_difference(s, fault=Fault(), **build):
    """Runs the modular and the fast diagram of ``s``; returns the largest difference of every
    log they share (state in rad) and the two statuses."""
    logs, statuses = [], []
    build = {"log_period_s": 2e-3} | build
    for fast in (False, True):
        built = build_upper_limb(s, fast=fast, fault=fault, **build)
        result = simulate(built.diagram, s.duration_s, context=initial_context(built, s))
        statuses.append(result.status)
        logs.append({k: log.FindLog(result.context).data() for k, log in built.loggers.items()})
    assert logs[0].keys() == logs[1].keys()
    return {k: float(np.max(np.abs(logs[0][k] - logs[1][k]))) for k in logs[0]}, statuses


def largest_difference_checked(s, fault, form, **build):
    """``largest_difference`` after checking which fast form ``build_upper_limb`` picks."""
    assert type(build_upper_limb(s, fast=True, fault=fault, **build).systems["plant"]) is form
    return largest_difference(s, fault, **build)


EQ19_CASES = {   # every switch both diagrams support, a few per run
    "default": {},
    "no_deadzone_no_nn_printed_eta": {"use_deadzone": False, "controller__use_nn": False,
                                      "reference__eta_form": "printed"},
    "smooth_deadzone_no_compensation_printed_robust_frozen": {
        "deadzone__smooth": True, "controller__use_deadzone_compensation": False,
        "controller__robust_form": "printed", "controller__learning": False},
    "fast_learning_no_robust_interaction_smaller_root": {
        "controller__gamma": [2.0, 2.0], "controller__gamma_tau": [1.0, 1.0],
        "controller__robust_form": "none", "reference__eta_form": "interaction",
        "reference__lambda_root": "smaller", "reference__virtual_torque_sign": 1.0},
    "online_semg": {"human__semg_mode": "online"},
}


@pytest.mark.parametrize("case", EQ19_CASES)
def test_fast_equals_modular_eq19(case):
    """Eq (19)'s loop in one discrete system (``FusedEq19Loop``; with online sEMG processing,
    the fused controller beside Drake's plant) against the modular diagram."""
    s = replace(eq19_scenario(duration_s=0.4), **EQ19_CASES[case])
    form = MultibodyPlant if case == "online_semg" else FusedEq19Loop
    diff, statuses = largest_difference_checked(s, Fault(), form)
    assert statuses == ["ok", "ok"]
    assert diff["state"] < AGREEMENT_RAD, diff
    assert max(diff.values()) < 1e-9, diff


FAULTS = {
    "electrode_dropout": Fault("electrode_dropout", channel=1, onset_s=0.2),
    "electrode_saturation": Fault("electrode_saturation", channel=0, onset_s=0.2,
                                  magnitude=0.05),
    "sensor_noise": Fault("sensor_noise", channel=0, onset_s=0.2, magnitude=0.01, bias=0.02),
    "sensor_freeze": Fault("sensor_freeze", channel=1, onset_s=0.2),
    "actuator_loss": Fault("actuator_loss", channel=0, onset_s=0.2, magnitude=0.5),
}


@pytest.mark.parametrize("kind", FAULTS)
def test_fast_equals_modular_under_every_fault(kind):
    form = MultibodyPlant if kind in (*SENSOR_FAULTS, "actuator_loss") else FusedEq19Loop
    diff, statuses = largest_difference_checked(eq19_scenario(duration_s=0.4), FAULTS[kind],
                                                form)
    assert statuses == ["ok", "ok"]
    assert max(diff.values()) < AGREEMENT_RAD, diff


ACTIVE_CASES = {   # the whole-loop form's switches, a few per run
    "eq18_electrode_dropout": ({}, Fault("electrode_dropout", channel=0, onset_s=0.1), {}),
    "eq11_identified": ({"stiffness_source": "eq11"}, Fault(), {}),
    "eq11_illustrative_no_deadzone_no_delay": (
        {"stiffness_source": "eq11", "eq11_coefficients": "illustrative", "use_deadzone": False,
         "motor__neural_delay_s": 0.0}, Fault(), {}),
    "logged_every_control_period_weak_subject": (
        {"motor__strength": 0.4, "controller__use_nn": False}, Fault(), {"log_period_s": 1e-3}),
    "held_posture_saturating_electrode": (
        {}, Fault("electrode_saturation", channel=2, onset_s=0.15, magnitude=0.02),
        {"desired_posture": [0.2, 1.2]}),
}


@pytest.mark.parametrize("case", ACTIVE_CASES)
def test_whole_loop_equals_modular_active_human(case):
    """The whole active loop in one discrete system (``FusedSectionVLoop``) against the modular
    diagram, every log."""
    overrides, fault, build = ACTIVE_CASES[case]
    s = replace(UpperLimbScenario(duration_s=0.4), **overrides)
    diff, statuses = largest_difference_checked(s, fault, FusedSectionVLoop, **build)
    assert statuses == ["ok", "ok"]
    assert max(diff.values()) < AGREEMENT_RAD, diff


@pytest.mark.parametrize("kind", FAULTS)
def test_fast_equals_modular_active_human_under_every_fault(kind):
    """Each fault acting on its own piece: the sEMG faults in the whole-loop form, the sensor and
    actuator faults (which switch inside integration steps) in the fused arm and controller."""
    form = FusedCoupledArm if kind in (*SENSOR_FAULTS, "actuator_loss") else FusedSectionVLoop
    diff, statuses = largest_difference_checked(UpperLimbScenario(duration_s=0.4),
                                                FAULTS[kind], form)
    assert statuses == ["ok", "ok"]
    assert max(diff.values()) < AGREEMENT_RAD, diff


def test_fused_arm_form_equals_modular_when_the_log_period_is_not_whole_control_periods():
    diff, statuses = largest_difference_checked(UpperLimbScenario(duration_s=0.2), Fault(),
                                                FusedCoupledArm, log_period_s=2.5e-3)
    assert statuses == ["ok", "ok"]
    assert max(diff.values()) < AGREEMENT_RAD, diff


def test_fast_refuses_what_it_cannot_fuse():
    with pytest.raises(ValueError, match="human_source='constant'"):
        build_upper_limb(eq19_scenario(), human_source="constant", fast=True)
    s = replace(eq19_scenario(), reference__period_s=2e-3)
    with pytest.raises(ValueError, match="reference.period_s=0.002 must equal"):
        build_upper_limb(s, fast=True)


N = 2
INPUTS = [np.array([0.2, -0.1]),                  # joint_angle
          np.array([0.3, 0.1]),                   # velocity_estimate
          np.array([0.1, 0.0, 0.5, 0.2, 0.0, -0.1]),  # desired_state
          np.array([0.3, 0.1, 0.05, 0.2]),        # semg_envelope
          np.array([0.25, -0.05])]                # muscle_joint_angle


def fix_inputs(system, context, values):
    for i, u in enumerate(values):
        system.get_input_port(i).FixValue(context, u)


def test_one_update_matches_eqs_45_20_and_27_by_hand():
    # Network and compensation off, eta = 0 (tracking): tau = -z1 - K2 z2 - f tanh(z2 / d)
    # with z1 = q - q_d, z2 = x2 - q_r', q_r' = q_d' - Lambda z1 - eta_l (eq 28), and the applied
    # torque D(tau) of eq (20); eta_l' = -Gamma eta_l with eta_l(0) = 0 stays 0.
    p = AdaptiveControllerParams(use_nn=False, use_deadzone_compensation=False)
    fused = FusedUpperLimbController(controller=p, deadzone=DeadzoneParams())
    ctx = fused.CreateDefaultContext()
    fix_inputs(fused, ctx, INPUTS)
    quantities = fused.GetOutputPort("matching_quantities").Eval(ctx)
    lam = quantities[4 * N:5 * N]
    k_l = fused.GetOutputPort("eq11_stiffness").Eval(ctx)
    c_l = fused.GetOutputPort("eq11_viscosity").Eval(ctx)
    m_r = np.array([0.47, 0.50])
    c_m, k_m = c_l / m_r, k_l / m_r           # eq (26): Lambda is the larger root
    np.testing.assert_allclose(lam, 0.5 * (c_m + np.sqrt(c_m ** 2 - 4 * k_m)), rtol=1e-12)
    q, v, d = INPUTS[0], INPUTS[1], INPUTS[2]
    z1 = q - d[:2]
    z2 = v - (d[2:4] - lam * z1)
    tau = -z1 - np.array(p.K2) * z2 - 2.0 * np.tanh(z2 / 0.2)
    x = fused.EvalUniquePeriodicDiscreteUpdate(ctx)
    np.testing.assert_allclose(x.get_vector(0).CopyToVector(), tau, rtol=1e-12)
    g_r, g_l = 1 - 0.3 * np.sin(tau), 0.8 - 0.2 * np.cos(tau)
    b_l, b_r = np.array([-0.5, -0.3]), np.array([0.5, 0.3])
    applied = np.where(tau >= b_r, g_r * (tau - b_r), np.where(tau <= b_l, g_l * (tau - b_l),
                                                                  0.0))
    np.testing.assert_allclose(x.get_vector(1).CopyToVector(), applied, rtol=1e-12)
    np.testing.assert_array_equal(x.get_vector(2).CopyToVector(), np.zeros(N))


def test_scalar_conversion_of_the_update_and_outputs():
    fused = FusedUpperLimbController(reference=ReferenceModelParams(eta_form="interaction"))
    ctx = fused.CreateDefaultContext()
    fix_inputs(fused, ctx, INPUTS)
    rng = np.random.default_rng(3)
    x0 = [0.1 * rng.standard_normal(ctx.get_discrete_state(g).size()) for g in range(4)]
    for g, value in enumerate(x0):
        ctx.get_mutable_discrete_state(g).SetFromVector(value)
    expected = fused.EvalUniquePeriodicDiscreteUpdate(ctx)
    flat = np.concatenate(INPUTS)
    ad = fused.ToAutoDiffXd()
    c_ad = ad.CreateDefaultContext()
    flat_ad = InitializeAutoDiff(flat).reshape(-1)
    sym = fused.ToSymbolic()
    c_sym = sym.CreateDefaultContext()
    variables = MakeVectorVariable(len(flat), "u")
    start = 0
    for i, u in enumerate(INPUTS):
        ad.get_input_port(i).FixValue(c_ad, flat_ad[start:start + len(u)])
        sym.get_input_port(i).FixValue(c_sym, [Expression(v) for v in
                                               variables[start:start + len(u)]])
        start += len(u)
    for g, value in enumerate(x0):
        c_ad.get_mutable_discrete_state(g).SetFromVector(value)
        c_sym.get_mutable_discrete_state(g).SetFromVector(value)
    got_ad = ad.EvalUniquePeriodicDiscreteUpdate(c_ad)
    with np.errstate(all="ignore"):
        got_sym = sym.EvalUniquePeriodicDiscreteUpdate(c_sym)
    env = dict(zip(variables, flat))
    for g in range(4):
        want = expected.get_vector(g).CopyToVector()
        value_ad = got_ad.get_vector(g).CopyToVector()
        np.testing.assert_allclose([v.value() for v in value_ad], want, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(Evaluate(got_sym.get_vector(g).CopyToVector(), env)
                                   .reshape(-1), want, rtol=1e-10, atol=1e-12)
    # d tau / d z1 through the reference model: q_d enters z1 = q - q_d; a central difference
    # of the float update checks the AutoDiff gradient of tau with respect to the angles
    grad = ExtractGradient(got_ad.get_vector(0).CopyToVector())
    h = 1e-6
    for j in range(N):
        tau = []
        for sign in (1, -1):
            u = [np.array(v, copy=True) for v in INPUTS]
            u[0][j] += sign * h
            fix_inputs(fused, ctx, u)
            tau.append(fused.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector(0).CopyToVector())
        np.testing.assert_allclose(grad[:, j], (tau[0] - tau[1]) / (2 * h), rtol=1e-5,
                                   atol=1e-7)
    for name in ("weight_norms", "z2_estimate", "lambda", "activation", "eq11_stiffness"):
        port = fused.GetOutputPort(name).get_index()
        fix_inputs(fused, ctx, INPUTS)
        np.testing.assert_allclose(
            [v.value() for v in ad.get_output_port(port).Eval(c_ad)],
            fused.get_output_port(port).Eval(ctx), rtol=1e-12)
