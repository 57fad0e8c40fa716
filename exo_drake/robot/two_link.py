"""The two-link chain's rigid-body dynamics in closed form, any scalar type.

The chains of ``exo_drake.robot.plants`` (two revolute joints about -y, angles from the
downward vertical, joint 2 relative to link 1). With m_i, c_i (joint to centre of mass),
I_i (about the centre of mass), l1 (link 1 length), J_i (reflected rotor inertia), g = 9.81:

  M11 = I1 + m1 c1^2 + I2 + m2 (l1^2 + c2^2 + 2 l1 c2 cos q2) + J1
  M12 = I2 + m2 (c2^2 + l1 c2 cos q2),       M22 = I2 + m2 c2^2 + J2
  C(q, v) v = [-h (2 v1 v2 + v2^2), h v1^2],  h = m2 l1 c2 sin q2
  G = [(m1 c1 + m2 l1) g sin q1 + m2 c2 g sin(q1 + q2), m2 c2 g sin(q1 + q2)]

Corrections to Zhang et al. 2022 eq (3) (OCR and typesetting): the term "l_h theta1''" is
I_eh theta1''; "m_k" is m_ek; the cross term is m_ek l_h l_ck (2 theta1'' + theta2'') cos theta2
- m_ek l_h l_ck (2 theta1' theta2' + theta2'^2) sin theta2 (the printed 2 m_k ... and
m_ek ... (theta2'' cos - theta2'^2 sin) are this split in two); m_ek l_h^2 theta1'' belongs to
tau_1; the two "m_ek l_ck^2 theta''" terms are one. Eq (4) as printed is right up to its
Coriolis term, which simplifies to m_ek l_h l_ck theta1'^2 sin theta2. Paper 2 measures theta2 as
the angle between calf and thigh with counterclockwise positive, the same convention as here; knee
*flexion* in gait data is therefore -theta2 (``exo_drake.human.gait``).

``add_plant``'s chain and ``add_coupled_plant``'s two chains register these as their closed
forms (``two_link_state_derivative_kernel``, ``coupled_two_link_state_derivative_kernel``);
``tests/test_plants.py`` checks them against Drake's MultibodyPlant.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

from exo_drake.kernels import kernel
from exo_drake.scalar import clip, result_array

if TYPE_CHECKING:
    from exo_drake.robot.plants import TwoLinkParams

GRAVITY = 9.81


def mass_matrix(p: TwoLinkParams, q) -> np.ndarray:
    """Closed-form M(q) (module docstring), any scalar type; with q of shape (2, N), M of shape
    (2, 2, N)."""
    m1, m2 = p.mass
    c1, c2 = p.com
    i1, i2 = p.inertia
    l1 = p.length[0]
    j1, j2 = p.reflected_inertia
    cq2 = np.cos(q[1])
    m12 = i2 + m2 * (c2 * c2 + l1 * c2 * cq2)
    return np.array([[i1 + m1 * c1 * c1 + i2 + m2 * (l1 * l1 + c2 * c2 + 2 * l1 * c2 * cq2) + j1,
                      m12], [m12, i2 + m2 * c2 * c2 + j2 + 0.0 * cq2]])


def coriolis_vector(p: TwoLinkParams, q, v) -> np.ndarray:
    """Closed-form C(q, v) v (module docstring)."""
    h = p.mass[1] * p.length[0] * p.com[1] * np.sin(q[1])
    return np.array([-h * (2 * v[0] * v[1] + v[1] * v[1]), h * v[0] * v[0]])


def gravity_torque(p: TwoLinkParams, q) -> np.ndarray:
    """Closed-form G(q) (module docstring): the torque gravity demands, M v' + C v + G = tau."""
    s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
    m1, m2 = p.mass
    c1, c2 = p.com
    return GRAVITY * np.array([(m1 * c1 + m2 * p.length[0]) * s1 + m2 * c2 * s12, m2 * c2 * s12])


def inverse_dynamics(p: TwoLinkParams, q, v, vdot) -> np.ndarray:
    """tau = M(q) vdot + C(q, v) v + G(q): a controller's (possibly wrong) model of the limb;
    q, v, vdot of shape (2,) or (2, N) (N instants at once), any scalar type
    (``two_link_inverse_dynamics_kernel``)."""
    if np.ndim(q) == 2:       # N instants: the same equations on rows of N (NumPy, not compiled)
        return two_link_inverse_dynamics_kernel.generic(q, v, vdot, *two_link_coefficients(p))
    return two_link_inverse_dynamics_kernel(q, v, vdot, *two_link_coefficients(p))


@functools.lru_cache(maxsize=64)
def two_link_coefficients(p: TwoLinkParams) -> tuple:
    """``two_link_acceleration_kernel``'s constants (a11, a12, a22, b, g1, g2) of the closed form
    (module docstring): M = [[a11 + 2 b cos q2, a12 + b cos q2], [a12 + b cos q2, a22]],
    C v = b sin q2 [-(2 v1 v2 + v2^2), v1^2], G = [g1 sin q1 + g2 sin(q1 + q2), g2 sin(q1 + q2)]."""
    m1, m2 = p.mass
    c1, c2 = p.com
    i1, i2 = p.inertia
    l1 = p.length[0]
    j1, j2 = p.reflected_inertia
    return (float(i1 + m1 * c1 * c1 + i2 + m2 * (l1 * l1 + c2 * c2) + j1),
            float(i2 + m2 * c2 * c2), float(i2 + m2 * c2 * c2 + j2), float(m2 * l1 * c2),
            float(GRAVITY * (m1 * c1 + m2 * l1)), float(GRAVITY * m2 * c2))


@kernel
def two_link_inverse_dynamics_kernel(q, v, vdot, a11, a12, a22, b, g1, g2):
    """tau = M(q) vdot + C(q, v) v + G(q) in closed form (constants from
    ``two_link_coefficients``), any scalar type."""
    cq, h = np.cos(q[1]), b * np.sin(q[1])
    m12, s12 = a12 + b * cq, np.sin(q[0] + q[1])
    return np.array([(a11 + 2.0 * b * cq) * vdot[0] + m12 * vdot[1]
                     - h * (2.0 * v[0] * v[1] + v[1] * v[1]) + g1 * np.sin(q[0]) + g2 * s12,
                     m12 * vdot[0] + a22 * vdot[1] + h * v[0] * v[0] + g2 * s12])


@kernel
def two_link_acceleration_point(q1, q2, v1, v2, tau1, tau2, a11, a12, a22, b, g1, g2):
    """``two_link_acceleration_kernel`` on single scalars: (v1', v2'). The kernels below write
    it into their own results: compiled, each small array built on the way (the acceleration,
    the clamped actuation, the slices joined) would be an allocation at every stage."""
    cq, sq = np.cos(q2), np.sin(q2)
    m11, m12, h = a11 + 2.0 * b * cq, a12 + b * cq, b * sq
    s1, s12 = np.sin(q1), np.sin(q1 + q2)
    r1 = tau1 + h * (2.0 * v1 * v2 + v2 * v2) - g1 * s1 - g2 * s12
    r2 = tau2 - h * v1 * v1 - g2 * s12
    det = m11 * a22 - m12 * m12
    return (a22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@kernel
def two_link_acceleration_kernel(q, v, tau, a11, a12, a22, b, g1, g2):
    """The forward dynamics v' = M(q)^-1 (tau - C(q, v) v - G(q)) in closed form (2 x 2
    inverse; constants from ``two_link_coefficients``), any scalar type."""
    a1, a2 = two_link_acceleration_point(q[0], q[1], v[0], v[1], tau[0], tau[1], a11, a12,
                                         a22, b, g1, g2)
    return np.array([a1, a2])     # compiled, faster than two stores into np.empty(2)


@kernel
def two_link_state_derivative_kernel(tau, x, limit, a11, a12, a22, b, g1, g2):
    """d/dt [q, v] of the limb in closed form with the actuation ``tau`` clamped to
    [-limit, limit], as the continuous MultibodyPlant clamps it to its effort limits."""
    out = result_array(4, tau, x)
    out[0], out[1] = x[2], x[3]
    out[2], out[3] = two_link_acceleration_point(
        x[0], x[1], x[2], x[3], clip(tau[0], -limit[0], limit[0]),
        clip(tau[1], -limit[1], limit[1]), a11, a12, a22, b, g1, g2)
    return out


@kernel
def coupled_two_link_state_derivative_kernel(tau_exo, tau_human, x, exo_limit, human_limit,
                                             exo, human):
    """d/dt x of the plant of ``add_coupled_plant``, x = [q_e, q_h, v_e, v_h] (rad, rad/s):
    each chain's closed form (``two_link_state_derivative_kernel``) with its own actuation
    (N m) clamped to its effort limits; ``exo`` and ``human`` are the chains'
    ``two_link_coefficients`` as arrays of 6. Nothing couples the chains inside the plant."""
    out = result_array(8, tau_exo, tau_human, x)
    for i in range(4):
        out[i] = x[4 + i]
    out[4], out[5] = two_link_acceleration_point(
        x[0], x[1], x[4], x[5], clip(tau_exo[0], -exo_limit[0], exo_limit[0]),
        clip(tau_exo[1], -exo_limit[1], exo_limit[1]),
        exo[0], exo[1], exo[2], exo[3], exo[4], exo[5])
    out[6], out[7] = two_link_acceleration_point(
        x[2], x[3], x[6], x[7], clip(tau_human[0], -human_limit[0], human_limit[0]),
        clip(tau_human[1], -human_limit[1], human_limit[1]),
        human[0], human[1], human[2], human[3], human[4], human[5])
    return out


@kernel
def coupled_instance_states_kernel(x):
    """[q_e, v_e, q_h, v_h] of x = [q_e, q_h, v_e, v_h]: the two model instances' state
    outputs, one after the other."""
    return np.concatenate((x[0:2], x[4:6], x[2:4], x[6:8]))
