"""Section V's 1 kHz robot chain as one discrete update: the fast path of the upper-limb loop.

At every controller sample the modular loop (``exo_drake.experiments.upper_limb``) evaluates,
as separate systems reading one context: eq (1) on the processed sEMG, the Hill muscles (2)-(8)
at the exoskeleton's joint angles, the joint impedance (9)-(12), the reference model's matching
quantities (23)-(29); it then steps the adaptive law (45)-(47) and eta_l (27), and the deadzone
(20) acts on the held torque. ``FusedUpperLimbController`` does the same in one compiled call,
``fused_update_kernel``, made of the modular blocks' own kernels (no equation is written twice).
The held torque and the deadzone's output are discrete state, so between samples the plant reads
them without any Python callback.

Equal to the modular chain: each input is read at the instant the modular blocks read it and each
equation is the same function, so the two diagrams' trajectories agree to round-off
(``tests/test_fused.py``). The modular diagram stays the reference: it is what users compose,
inspect and linearise. Outputs for logging (``z2_estimate``, ``lambda``, the sEMG impedance) are
computed when they are read, from the same inputs and state as in the modular diagram.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from exo_drake.control.adaptive import (
    AdaptiveControllerParams,
    control_law_kernel,
    controller_bases,
    law_constants,
    weight_norms,
)
from exo_drake.control.reference_model import (
    ReferenceModelParams,
    eta_step_kernel,
    matching_constants,
    matching_kernel,
)
from exo_drake.human.arm_chain import impedance_estimate_constants, impedance_estimate_kernel
from exo_drake.human.impedance import JointImpedanceParams
from exo_drake.human.muscle import MuscleSetParams
from exo_drake.human.semg import ActivationParams
from exo_drake.kernels import kernel
from exo_drake.robot.actuators import (
    DeadzoneParams,
    deadzone_constants,
    deadzone_kernel,
    enforce_assumption3,
)


@kernel
def fused_update_kernel(q, v, d, envelope, q_muscle, k_in, c_in, x,
                        shape_factor, joint, b0, b1, l_s, l_opt, h, f_max, gamma, continuous,
                        ago_t, anta_t, alpha, beta, nu, transferred,
                        m, sign, eta_form, larger, period_ref,
                        centres, c_sq, scale, corner, centres_tau, c_sq_tau, scale_tau,
                        corner_tau, K2, f_bar, robust, boundary, gamma_w, theta, gamma_tau,
                        theta_tau, period, use_nn, use_dz, learning,
                        deadzone_on, b_l, b_r, smooth, sharpness):
    """One controller sample (module docstring) of the state x = [tau, D(tau), eta_l, W, W_tau]
    (W, W_tau row-major); returns x after it. ``transferred``: the reference model takes K, C
    from ``k_in``, ``c_in`` (eq 18) instead of eqs (11)-(12). One array in, one out: boxing
    each returned array costs about 1.5 us."""
    n = q.shape[0]
    nodes, nodes_tau = centres.shape[0], centres_tau.shape[0]
    tau, eta_l = x[:n], x[2 * n:3 * n]
    W = np.ascontiguousarray(x[3 * n:3 * n + nodes * n]).reshape((nodes, n))
    W_tau = np.ascontiguousarray(x[3 * n + nodes * n:]).reshape((nodes_tau, n))
    _, torque, _, k_l, c_l = impedance_estimate_kernel(
        envelope, q_muscle, shape_factor, joint, b0, b1, l_s, l_opt, h, f_max, gamma,
        continuous, ago_t, anta_t, alpha, beta, nu)
    if transferred:
        k_l, c_l = k_in, c_in
    quantities = matching_kernel(q, v, d, k_l, c_l, torque, eta_l, m, sign, eta_form, larger)
    tau_next, W_next, W_tau_next = control_law_kernel(
        q, v, quantities[:n], quantities[n:2 * n], quantities[2 * n:3 * n], tau, W, W_tau,
        centres, c_sq, scale, corner, centres_tau, c_sq_tau, scale_tau, corner_tau, K2, f_bar,
        robust, boundary, gamma_w, theta, gamma_tau, theta_tau, period, use_nn, use_dz, learning)
    eta_next = eta_step_kernel(eta_l, quantities[5 * n:6 * n], quantities[6 * n:7 * n],
                               period_ref)
    applied = tau_next
    if deadzone_on:
        applied = deadzone_kernel(tau_next, b_l, b_r, smooth, sharpness)
    return np.concatenate((tau_next, applied, eta_next, W_next.ravel(), W_tau_next.ravel()))


def fused_constants(muscles: MuscleSetParams, activation: ActivationParams,
                    impedance: JointImpedanceParams, reference: ReferenceModelParams,
                    controller: AdaptiveControllerParams, deadzone: DeadzoneParams | None,
                    transferred: bool) -> tuple:
    """``fused_update_kernel``'s arguments after the state x, for ``FusedUpperLimbController``'s
    parameters."""
    basis, basis_tau = controller_bases(controller)
    dz = deadzone if deadzone is not None else DeadzoneParams()
    return (*impedance_estimate_constants(activation, muscles, impedance), bool(transferred),
            *matching_constants(reference), float(reference.period_s),
            *law_constants(controller, basis, basis_tau), deadzone is not None,
            *deadzone_constants(dz))


def applied_at_rest(deadzone: DeadzoneParams | None, n: int = 2) -> np.ndarray:
    """The held applied torque before the first sample: D(0), the deadzone's output of a zero
    command (zeros without a deadzone)."""
    if deadzone is None:
        return np.zeros(n)
    return deadzone_kernel(np.zeros(n), *deadzone_constants(deadzone))


def check_fusable(reference: ReferenceModelParams, controller: AdaptiveControllerParams):
    """The fused update needs the reference model sampled with the controller."""
    if reference.period_s != controller.period_s:
        raise ValueError(f"reference.period_s={reference.period_s!r} must equal "
                         f"controller.period_s={controller.period_s!r} for the fused controller "
                         f"(build the modular diagram otherwise)")


@TemplateSystem.define("FusedUpperLimbController_")
def FusedUpperLimbController_(T):
    class Impl(LeafSystem_[T]):
        """Eqs (1)-(12), (23)-(29), (45)-(47) and (20) sampled as one update (module docstring).

        Inputs (n = 2 each unless said): ``joint_angle`` x1 (measured, rad),
        ``velocity_estimate`` x2_hat (rad/s), ``desired_state`` [q_d, q_d', q_d''] (3n),
        ``semg_envelope`` u (n_muscles), ``muscle_joint_angle`` (the angles the muscle model
        reads, rad); with ``transferred=True`` also ``stiffness`` (N m/rad) and ``viscosity``
        (N m s/rad), which the reference model then uses instead of eqs (11)-(12).
        Outputs: ``torque_command`` tau and ``applied_torque`` D(tau) (N m, held; tau itself
        when ``deadzone`` is None), ``weight_norms``, ``z2_estimate``, ``lambda``, and eqs (1),
        (9)-(12) of the envelope: ``activation``, ``joint_torque``, ``sti``, ``eq11_stiffness``,
        ``eq11_viscosity``.
        Discrete state groups: tau, D(tau), eta_l, [W, W_tau] (row-major).
        """

        def _construct(self, muscles: MuscleSetParams = MuscleSetParams(),
                       activation: ActivationParams = ActivationParams(),
                       impedance: JointImpedanceParams = JointImpedanceParams(),
                       reference: ReferenceModelParams = ReferenceModelParams(),
                       controller: AdaptiveControllerParams = AdaptiveControllerParams(),
                       deadzone: DeadzoneParams | None = DeadzoneParams(),
                       transferred: bool = False, converter=None):
            check_fusable(reference, controller)
            if deadzone is not None:
                enforce_assumption3(deadzone, stacklevel=4)
            Impl._init(self, (muscles, activation, impedance, reference, controller, deadzone,
                              transferred), converter)

        def _init(self, args, converter):
            LeafSystem_[T].__init__(self, converter)
            self.args = args
            muscles, activation, impedance, reference, controller, deadzone, transferred = args
            n, m = controller.n, len(muscles.names)
            self._n = n
            basis, basis_tau = controller_bases(controller)
            self._nodes = (basis.size, basis_tau.size)
            self._human = impedance_estimate_constants(activation, muscles, impedance)
            self._matching = matching_constants(reference)
            self._constants = fused_constants(*args)
            self._step = fused_update_kernel.for_scalar(T)
            self._estimate = impedance_estimate_kernel.for_scalar(T)
            self._match = matching_kernel.for_scalar(T)
            ports = ["joint_angle", "velocity_estimate", "desired_state", "semg_envelope",
                     "muscle_joint_angle"] + (["stiffness", "viscosity"] if transferred else [])
            sizes = {"desired_state": 3 * n, "semg_envelope": m}
            self._in = {name: self.DeclareVectorInputPort(name, sizes.get(name, n))
                        for name in ports}
            self._tau = self.DeclareDiscreteState(n)
            self._applied = self.DeclareDiscreteState(applied_at_rest(deadzone, n))
            self._eta = self.DeclareDiscreteState(n)
            self._weights = self.DeclareDiscreteState(n * sum(self._nodes))
            self._groups = (self._tau, self._applied, self._eta, self._weights)
            self.DeclarePeriodicDiscreteUpdateEvent(controller.period_s, 0.0, self._update)
            self.DeclareStateOutputPort("torque_command", self._tau)
            self.DeclareStateOutputPort("applied_torque", self._applied)
            w_size = self._nodes[0] * n          # [W, W_tau]: the norms need no reshaping
            self.DeclareVectorOutputPort(
                "weight_norms", 2, lambda c, o: o.SetFromVector(weight_norms(*np.split(
                    c.get_discrete_state(self._weights).CopyToVector(), [w_size]))),
                prerequisites_of_calc={self.discrete_state_ticket(self._weights)})
            envelope_ticket = {self._in["semg_envelope"].ticket(),
                               self._in["muscle_joint_angle"].ticket()}
            estimate = self.DeclareVectorOutputPort("impedance_estimate", m + 4 * n,
                                                    self._calc_estimate,
                                                    prerequisites_of_calc=envelope_ticket)
            self._estimate_port = estimate
            ticket = {estimate.cache_entry().ticket()}
            for name, (lo, size) in {"activation": (0, m), "joint_torque": (m, n),
                                     "sti": (m + n, n), "eq11_stiffness": (m + 2 * n, n),
                                     "eq11_viscosity": (m + 3 * n, n)}.items():
                self.DeclareVectorOutputPort(name, size, self._slice(estimate, lo, size),
                                             prerequisites_of_calc=ticket)
            quantities = self.DeclareVectorOutputPort(
                "matching_quantities", 7 * n, self._calc_matching,
                prerequisites_of_calc={self.all_input_ports_ticket(),
                                       self.discrete_state_ticket(self._eta)})
            ticket = {quantities.cache_entry().ticket()}
            for name, k in (("z2_estimate", 3), ("lambda", 4)):
                self.DeclareVectorOutputPort(name, n, self._slice(quantities, k * n, n),
                                             prerequisites_of_calc=ticket)

        def _construct_copy(self, other, converter=None):
            Impl._init(self, other.args, converter)

        @staticmethod
        def _slice(port, lo, size):
            def calc(context, output):
                output.SetFromVector(port.Eval(context)[lo:lo + size])
            return calc

        def _external(self, context):
            """(K, C) for the reference model's inputs when transferred, else placeholders."""
            if "stiffness" in self._in:
                return self._in["stiffness"].Eval(context), self._in["viscosity"].Eval(context)
            zero = np.zeros(self._n)
            return zero, zero

        def _calc_estimate(self, context, output):
            output.SetFromVector(np.concatenate(self._estimate(
                self._in["semg_envelope"].Eval(context),
                self._in["muscle_joint_angle"].Eval(context), *self._human)))

        def _calc_matching(self, context, output):
            n = self._n
            est = self._estimate_port.Eval(context)[-4 * n:]
            k_l, c_l = ((est[2 * n:3 * n], est[3 * n:]) if "stiffness" not in self._in
                        else self._external(context))
            ins = self._in
            output.SetFromVector(self._match(
                ins["joint_angle"].Eval(context), ins["velocity_estimate"].Eval(context),
                ins["desired_state"].Eval(context), k_l, c_l, est[:n],
                context.get_discrete_state(self._eta).CopyToVector(), *self._matching))

        def _update(self, context, discrete_state):
            ins, n = self._in, self._n
            x = self._step(
                ins["joint_angle"].Eval(context), ins["velocity_estimate"].Eval(context),
                ins["desired_state"].Eval(context), ins["semg_envelope"].Eval(context),
                ins["muscle_joint_angle"].Eval(context), *self._external(context),
                np.concatenate([context.get_discrete_state(g).CopyToVector()
                                for g in self._groups]), *self._constants)
            for g, lo, hi in zip(self._groups, (0, n, 2 * n, 3 * n), (n, 2 * n, 3 * n, None)):
                discrete_state.set_value(g, x[lo:hi])

    return Impl


FusedUpperLimbController = FusedUpperLimbController_[None]
