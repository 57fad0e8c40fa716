import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder

from exo_drake.robot.plants import (
    add_plant,
    coriolis_vector,
    gravity_torque,
    lower_limb_params,
    mass_matrix,
    model_path,
    two_link_urdf,
    upper_limb_params,
)

PARAMS = [upper_limb_params(), lower_limb_params()]


@pytest.mark.parametrize("p", PARAMS, ids=lambda p: p.name)
def test_committed_urdf_matches_parameters(p):
    assert model_path(p).read_text() == two_link_urdf(p)


@pytest.mark.parametrize("p", PARAMS, ids=lambda p: p.name)
def test_plant_dynamics_match_closed_form(p):
    builder = DiagramBuilder()
    plant, _ = add_plant(builder, p, with_scene_graph=False)
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, v = rng.uniform(-1.2, 1.2, 2), rng.uniform(-3, 3, 2)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        np.testing.assert_allclose(plant.CalcMassMatrix(ctx), mass_matrix(p, q), rtol=1e-9)
        np.testing.assert_allclose(plant.CalcBiasTerm(ctx), coriolis_vector(p, q, v), atol=1e-9)
        # Drake's generalized gravity force is the force gravity applies: -G(q).
        np.testing.assert_allclose(plant.CalcGravityGeneralizedForces(ctx),
                                   -gravity_torque(p, q), atol=1e-9)


def test_gravity_is_zero_hanging_and_largest_horizontal():
    p = upper_limb_params()
    np.testing.assert_allclose(gravity_torque(p, [0.0, 0.0]), 0.0, atol=1e-12)
    horizontal = gravity_torque(p, [np.pi / 2, 0.0])
    m1, m2 = p.mass
    assert horizontal[0] == pytest.approx(9.81 * (m1 * p.com[0] + m2 * (p.length[0] + p.com[1])))


def test_mass_matrix_is_positive_definite_and_reflects_rotor_inertia():
    p = upper_limb_params()
    M = mass_matrix(p, [0.3, 1.0])
    assert np.all(np.linalg.eigvalsh(M) > 0)
    no_motor = mass_matrix(p.__class__(**{**p.__dict__, "rotor_inertia": (0.0, 0.0)}), [0.3, 1.0])
    np.testing.assert_allclose(np.diag(M - no_motor), p.reflected_inertia)


def test_scaled_and_bad_parameters():
    p = upper_limb_params().scaled((1.2, 0.8))
    assert p.mass[0] == pytest.approx(upper_limb_params().mass[0] * 1.2)
    builder = DiagramBuilder()
    plant, _ = add_plant(builder, p, with_scene_graph=False)   # generated, not the file
    assert plant.num_positions() == 2
    with pytest.raises(ValueError, match="mass"):
        upper_limb_params().scaled((-1.0, 1.0))


def test_plant_converts_scalar_type():
    builder = DiagramBuilder()
    plant, _ = add_plant(builder, upper_limb_params(), with_scene_graph=False)
    plant.ToAutoDiffXd()
    plant.ToSymbolic()


def test_planar_jacobian_of_eq18_is_the_plants_endpoint_jacobian():
    from pydrake.multibody.tree import JacobianWrtVariable

    from exo_drake.human.stiffness_transfer import planar_two_link_jacobian
    p = upper_limb_params()
    builder = DiagramBuilder()
    plant, _ = add_plant(builder, p, with_scene_graph=False)
    ctx = plant.CreateDefaultContext()
    q = np.array([0.4, 0.9])
    plant.SetPositions(ctx, q)
    J = plant.CalcJacobianTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, plant.GetBodyByName("link2").body_frame(),
        [0.0, 0.0, -p.length[1]], plant.world_frame(), plant.world_frame())
    np.testing.assert_allclose(J, planar_two_link_jacobian(q, *p.length), atol=1e-12)


@pytest.mark.parametrize("p", PARAMS, ids=lambda p: p.name)
def test_closed_form_acceleration_inverts_the_inverse_dynamics(p):
    from pydrake.autodiffutils import AutoDiffXd, ExtractValue, InitializeAutoDiff

    from exo_drake.robot.plants import (
        inverse_dynamics,
        two_link_acceleration_kernel,
        two_link_coefficients,
    )
    rng = np.random.default_rng(5)
    c = two_link_coefficients(p)
    for _ in range(10):
        q, v, tau = rng.uniform(-1.2, 1.2, 2), rng.uniform(-3, 3, 2), rng.uniform(-20, 20, 2)
        acc = two_link_acceleration_kernel(q, v, tau, *c)
        np.testing.assert_allclose(inverse_dynamics(p, q, v, acc), tau, atol=1e-9)
        q_ad = np.asarray(InitializeAutoDiff(q).ravel(), dtype=AutoDiffXd)   # generic path
        np.testing.assert_allclose(ExtractValue(two_link_acceleration_kernel(
            q_ad, v.astype(AutoDiffXd), tau.astype(AutoDiffXd), *c)).ravel(), acc, rtol=1e-12)


def test_inverse_dynamics_of_many_instants_equals_one_at_a_time():
    """Columns (2, N) at once, as the motor control's feed-forward table uses it."""
    from exo_drake.robot.plants import human_arm_params, inverse_dynamics, mass_matrix
    p = human_arm_params()
    rng = np.random.default_rng(8)
    q, v, a = (rng.uniform(-2.0, 2.0, (2, 7)) for _ in range(3))
    batch = inverse_dynamics(p, q, v, a)
    assert batch.shape == (2, 7) and mass_matrix(p, q).shape == (2, 2, 7)
    for k in range(7):
        np.testing.assert_allclose(batch[:, k], inverse_dynamics(p, q[:, k], v[:, k], a[:, k]),
                                   rtol=1e-14, atol=1e-12)
