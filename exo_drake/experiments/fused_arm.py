"""The cuffed arms, the human's muscles and the sEMG the robot reads, as one system: the rest of
the active-human Section V loop's fast path (``build_upper_limb(..., fast=True)``).

In the modular loop (``exo_drake.experiments.upper_limb``) this part is a dozen systems: the
exoskeleton and the human arm as two chains of one continuous ``MultibodyPlant``, the cuffs
(``exo_drake.robot.straps``), the human's excitations (``MuscleExcitation``), activation dynamics
and eq (1), its Hill muscles on its own joints, the raw sEMG of the excitations
(``ExcitationSemg``), the robot's filters (``SemgProcessing``) and eq (16)
(``EndpointStiffnessEstimator``). Every integrator stage then runs the plant and the Python
muscle output, and every sample half a dozen Python updates. ``FusedCoupledArm`` holds the same
state and applies the same functions:

- continuous state x = [q_e, q_h, v_e, v_h] (the coupled plant's order, rad and rad/s); its
  derivative is one compiled call, ``coupled_arm_kernel``: the cuff torque
  tau_c = K (q_h - q_e) + D (v_h - v_e) (``strap_gain``), the human's muscle torque
  G F(a, q_h) (``hill_kernel``, ``joint_torque_matrix``), each chain's total actuation clamped to
  its URDF effort limit as the continuous plant clamps it, and both chains' closed-form forward
  dynamics (``two_link_acceleration_kernel``; the module docstring of ``exo_drake.robot.plants``);
- at the activation period: the excitations (``excitations_kernel``) of the motor control's
  torque demand and the co-contraction command, one step of the activation dynamics
  (``activation_step_kernel``) and eq (1) (``activation_kernel``);
- at the sEMG rate: the raw sample of the excitations (``ExcitationSemgSamples``, faults
  included), one sample of the filters (``semg_processing_step_kernel`` on
  ``semg_processing_matrices``) and, with eq (18), one sample of eq (16)
  (``endpoint_stiffness_step``).

Every update reads the values from before the updates at its instant, as the modular blocks do
when Drake updates them together, so the two loops agree to round-off (``tests/test_fused_arm.py``;
the closed form against ``MultibodyPlant`` is the only source of difference). Float only, like the
modular active loop (its sEMG source and truth are float-only blocks); the modular diagram is the
one to convert and linearise.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import ContinuousStateIndex, LeafSystem

from exo_drake.human.muscle import MuscleSetParams, hill_constants, hill_kernel
from exo_drake.human.muscle_control import (
    ActivationDynamicsParams,
    activation_rates,
    activation_step_kernel,
    excitation_constants,
    excitations_kernel,
    joint_torque_matrix,
)
from exo_drake.human.semg import (
    SemgFilterParams,
    SyntheticSemgParams,
    activation_kernel,
    semg_processing_matrices,
    semg_processing_step_kernel,
)
from exo_drake.human.semg_source import ExcitationSemgSamples, raw_semg_kernel
from exo_drake.human.stiffness_transfer import (
    endpoint_stiffness_gain,
    endpoint_stiffness_step,
    transferred_impedance_kernel,
)
from exo_drake.kernels import kernel
from exo_drake.robot.plants import (
    TwoLinkParams,
    human_arm_params,
    two_link_acceleration_kernel,
    two_link_coefficients,
    upper_limb_exo_params,
)
from exo_drake.robot.straps import StrapParams, strap_gain
from exo_drake.scalar import clip, result_array, row_dot

STATE_ORDER = np.array([0, 1, 4, 5, 2, 3, 6, 7])
"""Where [q_e, v_e, q_h, v_h] (``strap_gain``'s order) sits in x = [q_e, q_h, v_e, v_h]."""


@kernel
def coupled_arm_kernel(x, tau_exo, human, strap, exo_limit, human_limit, g,
                       ea11, ea12, ea22, eb, eg1, eg2, ha11, ha12, ha22, hb, hg1, hg2,
                       joint, b0, b1, l_s, l_opt, h, f_max, gamma, continuous):
    """dx/dt of x = [q_e, q_h, v_e, v_h] (module docstring) for the exoskeleton's actuation
    ``tau_exo`` (N m, motors and disturbance) and the human's activation state ``human`` =
    [u_n, a]; ``strap`` is ``strap_gain`` with its columns in x's order. The actuations joint by
    joint (compiled, each whole-array operation would allocate, at every RK3 stage)."""
    a = human[b0.shape[0]:]
    force = hill_kernel(a, x[2:4], joint, b0, b1, l_s, l_opt, h, f_max, gamma, continuous)[0]
    tau_e = result_array(2, x, tau_exo, human)
    tau_h = result_array(2, x, tau_exo, human)
    for i in range(2):
        cuff = row_dot(strap, i, x)
        tau_e[i] = clip(tau_exo[i] + cuff, -exo_limit[i], exo_limit[i])
        tau_h[i] = clip(row_dot(g, i, force) - cuff, -human_limit[i], human_limit[i])
    acc_e = two_link_acceleration_kernel(x[0:2], x[4:6], tau_e, ea11, ea12, ea22, eb, eg1, eg2)
    acc_h = two_link_acceleration_kernel(x[2:4], x[6:8], tau_h, ha11, ha12, ha22, hb, hg1, hg2)
    out = result_array(8, x, acc_e, acc_h)
    for i in range(4):
        out[i] = x[4 + i]
    out[4], out[5], out[6], out[7] = acc_e[0], acc_e[1], acc_h[0], acc_h[1]
    return out


@kernel
def human_activation_kernel(demand, cocontraction, q_h, human, rise, fall, joint, b0, b1, l_s,
                            l_opt, h, f_max, gamma, continuous, g, partner, side, shape_factor):
    """One activation period of the human's muscles: the excitations of the torque demand and
    co-contraction at q_h, one step of the activation dynamics and eq (1); ``human`` = [u_n, a]
    before, returned after."""
    u = excitations_kernel(demand, cocontraction, q_h, joint, b0, b1, l_s, l_opt, h, f_max,
                           gamma, continuous, g, partner, side, shape_factor, 2)
    neural = activation_step_kernel(u, human[:b0.shape[0]], rise, fall)
    return np.concatenate((neural, activation_kernel(neural, shape_factor)))


@kernel
def semg_sample_kernel(demand, cocontraction, q_h, semg, envelope, k, carrier, additive, limit,
                       A1, B1, C1, A2, B2, C2, D2, gain, floor, joint, b0, b1, l_s, l_opt, h,
                       f_max, gamma, continuous, g, partner, side, shape_factor):
    """One sEMG sample: the raw sample of the excitations (``raw_semg_kernel``), the filters
    (``semg_processing_step_kernel``) and eq (16) (``endpoint_stiffness_step``, on the envelope
    held before the sample). ``semg`` = [raw, x_pre, x_env, envelope at the last sample]; returns
    [semg, envelope, k] after the sample."""
    m = b0.shape[0]
    u = excitations_kernel(demand, cocontraction, q_h, joint, b0, b1, l_s, l_opt, h, f_max,
                           gamma, continuous, g, partner, side, shape_factor, 2)
    n_pre = A1.shape[0]
    step = semg_processing_step_kernel(semg[:m], semg[m:m + n_pre], semg[m + n_pre:-m],
                                       A1, B1, C1, A2, B2, C2, D2)
    k_next = endpoint_stiffness_step(k, envelope, semg[-m:], gain, floor)
    return np.concatenate((raw_semg_kernel(u, carrier, additive, limit), step[:-m], envelope,
                           step[-m:], k_next))


class FusedArmConstants:
    """The kernels' constant arguments for the cuffed arms, the human's muscles and the sEMG
    chain (``FusedCoupledArm``'s parameters): ``arm`` (``coupled_arm_kernel`` after x, the
    actuation and the activation state), ``human`` (``human_activation_kernel`` after its four
    signals), ``semg`` (``semg_sample_kernel`` after the sample's carrier, additive and limit),
    ``excitation`` (``excitations_kernel`` after its three signals), ``hill``, ``g``, ``eq18``
    (``transferred_impedance_kernel`` after K and q, or None), ``samples``
    (``ExcitationSemgSamples``), ``floor`` (eq (16)'s initial K), ``human_rest`` (the activation
    state at rest), ``lengths`` (the human arm's links, m), ``m`` muscles and ``semg_size``."""

    def __init__(self, exo, arm, cuffs, muscles, shape_factor, dynamics, fs, duration_s, seed,
                 synthetic, mvc, filters, fault, endpoint):
        m = self.m = len(muscles.names)
        self.g, self.hill = joint_torque_matrix(muscles), hill_constants(muscles)
        self.lengths = np.asarray(arm.length, float)
        self.arm = (strap_gain(cuffs)[:, np.argsort(STATE_ORDER)].copy(),
                    np.asarray(exo.effort_limit, float), np.asarray(arm.effort_limit, float),
                    self.g, *two_link_coefficients(exo), *two_link_coefficients(arm), *self.hill)
        muscle = (*excitation_constants(muscles), float(shape_factor))
        self.human = (*activation_rates(dynamics), *muscle)
        self.excitation = (*muscle, 2)
        self.human_rest = np.concatenate([np.zeros(m), activation_kernel(np.zeros(m),
                                                                           float(shape_factor))])
        self.samples = ExcitationSemgSamples(m, fs, duration_s, seed, synthetic, fault)
        (A1, B1, C1, _), (A2, B2, C2, D2) = semg_processing_matrices(fs, m, mvc, filters)
        self.eq18 = None
        if endpoint is None:       # eq (16) not used: a gain of zero keeps K at its floor
            gain, floor = np.zeros((m, 2)), np.ones(2)
        else:
            (model, ago, anta, floor, period, n_channels), self.eq18 = endpoint
            if abs(period * fs - 1.0) > 1e-12 or n_channels != m:
                raise ValueError(f"endpoint: eq (16) is sampled with the sEMG here; period="
                                 f"{period!r} and n_channels={n_channels!r} must be 1/fs="
                                 f"{1.0 / fs!r} and {m}")
            gain, floor = endpoint_stiffness_gain(model, ago, anta, m), np.asarray(floor, float)
        self.floor = floor
        self.semg = (A1, B1, C1, A2, B2, C2, D2, gain, floor, *muscle)
        self.semg_size = 2 * m + A1.shape[0] + A2.shape[0]


class FusedCoupledArm(LeafSystem):
    """The cuffed arms, the human's muscles and the robot's sEMG chain (module docstring).

    Inputs: ``exo_torque`` (2, N m: the exoskeleton's motors plus the disturbance),
    ``torque_demand`` (2, N m: the human's motor control), ``cocontraction`` (1, in [0, 1]).
    Outputs: ``state`` x = [q_e, q_h, v_e, v_h]; ``human_activation`` a (n_muscles, eq (1) of the
    activation dynamics' state); ``semg_envelope`` (n_muscles, the robot's processed sEMG, held
    between samples); with ``endpoint`` also ``endpoint_stiffness`` (eq (16)'s K, N/m) and
    ``transferred_impedance`` [K_J (2), C (2)] (eq (18) at the exoskeleton's angles,
    ``transferred_impedance_kernel``); ``excitation`` (n_muscles) and ``muscle_joint_torque``
    (2, N m) for logging. ``endpoint``: the arguments of ``EndpointStiffnessEstimator`` (model,
    agonists, antagonists, initial stiffness, period, channels) and of eq (18) (the arm's link
    lengths, nu), or None without eq (18).
    """

    def __init__(self, exo: TwoLinkParams = upper_limb_exo_params(),
                 arm: TwoLinkParams = human_arm_params(), cuffs: StrapParams = StrapParams(),
                 muscles: MuscleSetParams = MuscleSetParams(), shape_factor: float = -1.5,
                 dynamics: ActivationDynamicsParams = ActivationDynamicsParams(),
                 fs: float = 1024.0, duration_s: float = 20.0, seed: int = 0,
                 synthetic: SyntheticSemgParams = SyntheticSemgParams(), mvc=None,
                 filters: SemgFilterParams = SemgFilterParams(), fault=None, endpoint=None):
        super().__init__()
        c = FusedArmConstants(exo, arm, cuffs, muscles, shape_factor, dynamics, fs, duration_s,
                              seed, synthetic, mvc, filters, fault, endpoint)
        m = self._m = c.m
        self._derivative = coupled_arm_kernel.for_scalar(float)
        self._human_step = human_activation_kernel.for_scalar(float)
        self._semg_step = semg_sample_kernel.for_scalar(float)
        self._hill = hill_kernel.for_scalar(float)
        self._excitations = excitations_kernel.for_scalar(float)
        self._transferred = transferred_impedance_kernel.for_scalar(float)
        self._g, self._hill_args, self._eq18 = c.g, c.hill, c.eq18
        self._arm, self._human_args, self._semg_args = c.arm, c.human, c.semg
        self._excitation_args, self._samples = c.excitation, c.samples

        self._tau = self.DeclareVectorInputPort("exo_torque", 2)
        self._demand = self.DeclareVectorInputPort("torque_demand", 2)
        self._co = self.DeclareVectorInputPort("cocontraction", 1)
        self.DeclareContinuousState(4, 4, 0)
        self._human = self.DeclareDiscreteState(c.human_rest)
        self._semg = self.DeclareDiscreteState(c.semg_size)
        self._env = self.DeclareDiscreteState(m)
        self._k = self.DeclareDiscreteState(c.floor)
        self.DeclarePeriodicDiscreteUpdateEvent(dynamics.period_s, 0.0, self._activation_update)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / fs, 0.0, self._semg_update)
        self.DeclareStateOutputPort("state", ContinuousStateIndex(0))
        self.DeclareStateOutputPort("semg_envelope", self._env)
        xc, human = {self.xc_ticket()}, {self.discrete_state_ticket(self._human)}
        self.DeclareVectorOutputPort(
            "human_activation", m, lambda c, o: o.SetFromVector(
                c.get_discrete_state(self._human).CopyToVector()[m:]),
            prerequisites_of_calc=human)
        if endpoint is not None:
            self.DeclareStateOutputPort("endpoint_stiffness", self._k)
            self.DeclareVectorOutputPort(
                "transferred_impedance", 4, self._calc_transferred,
                prerequisites_of_calc={self.discrete_state_ticket(self._k)} | xc)
        self.DeclareVectorOutputPort(
            "excitation", m, lambda c, o: o.SetFromVector(self._excitations(
                *self._signals(c), *self._excitation_args)),
            prerequisites_of_calc={self._demand.ticket(), self._co.ticket()} | xc)
        self.DeclareVectorOutputPort("muscle_joint_torque", 2, self._calc_muscle_torque,
                                     prerequisites_of_calc=human | xc)

    def set_rest(self, context, q):
        """Both chains at rest at the joint angles ``q`` (2, rad)."""
        q = np.asarray(q, float)
        self.GetMyMutableContextFromRoot(context).SetContinuousState(
            np.concatenate([q, q, np.zeros(4)]))

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.SetFromVector(self._derivative(
            context.get_continuous_state_vector().CopyToVector(), self._tau.Eval(context),
            context.get_discrete_state(self._human).CopyToVector(), *self._arm))

    def _signals(self, context):
        """(torque demand, co-contraction, q_h): what the excitations are made from."""
        return (self._demand.Eval(context), self._co.Eval(context)[0],
                context.get_continuous_state_vector().CopyToVector()[2:4])

    def _calc_muscle_torque(self, context, output):
        q_h = context.get_continuous_state_vector().CopyToVector()[2:4]
        a = context.get_discrete_state(self._human).CopyToVector()[self._m:]
        output.SetFromVector(self._g @ self._hill(a, q_h, *self._hill_args)[0])

    def _calc_transferred(self, context, output):
        output.SetFromVector(self._transferred(
            context.get_discrete_state(self._k).CopyToVector(),
            context.get_continuous_state_vector().CopyToVector()[:2], *self._eq18))

    def _activation_update(self, context, discrete_state):
        discrete_state.set_value(self._human, self._human_step(
            *self._signals(context), context.get_discrete_state(self._human).CopyToVector(),
            *self._human_args))

    def _semg_update(self, context, discrete_state):
        state = context.get_discrete_state
        x = self._semg_step(*self._signals(context), state(self._semg).CopyToVector(),
                            state(self._env).CopyToVector(), state(self._k).CopyToVector(),
                            *self._samples.row(context.get_time()), *self._semg_args)
        m, n = self._m, x.shape[0] - self._m - 2
        discrete_state.set_value(self._semg, x[:n])
        discrete_state.set_value(self._env, x[n:n + m])
        discrete_state.set_value(self._k, x[n + m:])
