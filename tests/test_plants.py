import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    Demultiplexer,
    LogVectorOutput,
    Sine,
)

from exo_drake.block import closed_form
from exo_drake.compiler import compile_diagram
from exo_drake.robot.plants import (
    add_coupled_plant,
    add_plant,
    coriolis_vector,
    coupled_instance_states_kernel,
    gravity_torque,
    human_arm_params,
    human_leg_params,
    lower_limb_exo_params,
    lower_limb_params,
    mass_matrix,
    model_path,
    two_link_urdf,
    upper_limb_exo_params,
    upper_limb_params,
)
from exo_drake.robot.straps import add_straps
from exo_drake.simulation import simulate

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


COUPLED = [(upper_limb_exo_params(), human_arm_params()),
           (lower_limb_exo_params(), human_leg_params())]


@pytest.mark.parametrize("chains", COUPLED, ids=lambda c: c[0].name)
def test_coupled_closed_form_is_the_multibody_plant(chains):
    """The closed form registered for ``add_coupled_plant`` gives the MultibodyPlant's
    derivatives at random states and torques (beyond both chains' effort limits too), and serves
    the plant's three state outputs from one state x = [q_e, q_h, v_e, v_h]."""
    plant, _, exo_i, human_i = add_coupled_plant(DiagramBuilder(), *chains,
                                                 with_scene_graph=False)
    form = closed_form(plant)
    block, call = form.block, form.block.state.derivative
    assert form.inputs == (plant.get_actuation_input_port(exo_i).get_index(),
                           plant.get_actuation_input_port(human_i).get_index())
    ports = {plant.get_output_port(k).get_name(): block.outputs[j].name
             for k, j in form.outputs.items()}
    assert ports == {"state": "state", f"{chains[0].name}_state": "exo_state",
                     f"{chains[1].name}_state": "human_state"}
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(11)
    limits = [np.asarray(p.effort_limit) for p in chains]
    for k in range(20):
        x = np.concatenate([rng.uniform(-1.5, 1.5, 4), rng.uniform(-4.0, 4.0, 4)])
        scale = 1.6 if k % 2 else 0.6           # every other draw beyond the effort limits
        tau_e, tau_h = (rng.uniform(-scale, scale, 2) * lim for lim in limits)
        plant.SetPositionsAndVelocities(context, x)
        plant.get_actuation_input_port(exo_i).FixValue(context, tau_e)
        plant.get_actuation_input_port(human_i).FixValue(context, tau_h)
        expected = plant.EvalTimeDerivatives(context).CopyToVector()
        got = call.kernel(tau_e, tau_h, x, *call.constants)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
        states = coupled_instance_states_kernel(x)
        np.testing.assert_array_equal(states[:4], plant.get_state_output_port(exo_i).Eval(context))
        np.testing.assert_array_equal(states[4:], plant.get_state_output_port(human_i).Eval(
            context))


def test_coupled_closed_form_only_for_the_plant_it_describes():
    """Not for another gravity; with a scene graph the plant has ports the closed form does not
    serve, which the compiler names."""
    moon, *_ = add_coupled_plant(DiagramBuilder(), *COUPLED[0], with_scene_graph=False)
    moon.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -1.62])
    assert closed_form(moon) is None
    builder = DiagramBuilder()
    plant, scene_graph, exo_i, human_i = add_coupled_plant(builder, *COUPLED[0])
    assert scene_graph is not None and closed_form(plant) is not None
    diagram, _ = _coupled_loop(builder, plant, exo_i, human_i)
    entry = next(e for e in compile_diagram(diagram).report.entries
                 if e.system.endswith(plant.get_name()))
    assert entry.disposition == "kept"
    for port in ("geometry_query", "geometry_pose", "deformable_body_configuration"):
        assert port in entry.reason


def _coupled_loop(builder, plant, exo_i, human_i):
    """The coupled arms cuffed (``add_straps``), the exoskeleton held by the user's discrete PD
    plus a constant 45 N m (beyond its 40 N m effort limit), the human pushed by a sine; logs
    of the plant's state and of each chain's state."""
    from test_compiler import DiscretePD

    exo_state, human_state = (plant.get_state_output_port(i) for i in (exo_i, human_i))
    cuff, reaction = add_straps(builder, exo_state, human_state)
    split = builder.AddNamedSystem("exo_split", Demultiplexer([2, 2]))
    builder.Connect(exo_state, split.get_input_port())
    pd = builder.AddNamedSystem("pd", DiscretePD())
    builder.Connect(split.get_output_port(0), pd.GetInputPort("error"))
    builder.Connect(split.get_output_port(1), pd.GetInputPort("error_rate"))
    push = builder.AddNamedSystem("push", ConstantVectorSource([45.0, -10.0]))
    exo_total = builder.AddNamedSystem("exo_total", Adder(3, 2))
    for k, port in enumerate((pd.GetOutputPort("torque"), cuff, push.get_output_port())):
        builder.Connect(port, exo_total.get_input_port(k))
    builder.Connect(exo_total.get_output_port(), plant.get_actuation_input_port(exo_i))
    sine = builder.AddNamedSystem("human_torque", Sine([6.0, 3.0], [4.0, 7.0], [0.0, 1.0], 2))
    human_total = builder.AddNamedSystem("human_total", Adder(2, 2))
    builder.Connect(sine.get_output_port(0), human_total.get_input_port(0))
    builder.Connect(reaction, human_total.get_input_port(1))
    builder.Connect(human_total.get_output_port(), plant.get_actuation_input_port(human_i))
    names = {"log_x": plant.get_state_output_port(), "log_exo": exo_state,
             "log_human": human_state}
    for name, port in names.items():
        LogVectorOutput(port, builder, 0.01).set_name(name)
    return builder.Build(), list(names)


def _logs(diagram, names, duration_s=1.0, context=None):
    result = simulate(diagram, duration_s, context=context)
    assert result.ok, result.status
    find = {s.get_name(): s for s in diagram.GetSystems()}
    return {n: find[n].FindLog(result.context).data() for n in names}


def test_coupled_plant_compiles_inside_the_loop():
    """In a loop with a discrete block, the coupled plant is integrated inside the compiled step
    (its closed form) and the logs of all three of its state outputs equal the modular loop's
    within 1e-9 rad over 1 s, the exoskeleton's actuation clamped at its effort limit; the
    start x = [q_e, q_h, v_e, v_h] set in the compiled group as in the plant."""
    builder = DiagramBuilder()
    plant, _, exo_i, human_i = add_coupled_plant(builder, *COUPLED[0], with_scene_graph=False)
    diagram, names = _coupled_loop(builder, plant, exo_i, human_i)
    compiled = compile_diagram(diagram, block_s=0.01)
    dispositions = {e.system.rsplit("::", 1)[-1]: e.disposition for e in compiled.report.entries}
    assert compiled.report.integrates and dispositions[plant.get_name()] == "fused"
    assert {n for n, d in dispositions.items() if d != "fused"} == set(names)
    x0 = np.array([0.3, 0.5, 0.35, 0.45, 0.1, -0.2, 0.0, 0.3])
    context, compiled_context = (d.CreateDefaultContext() for d in (diagram, compiled.diagram))
    plant.SetPositionsAndVelocities(plant.GetMyMutableContextFromRoot(context), x0)
    compiled.group.set_member_state(compiled.group.GetMyMutableContextFromRoot(compiled_context),
                                    plant.get_name(), x0)
    modular = _logs(diagram, names, context=context)
    fused = _logs(compiled.diagram, names, context=compiled_context)
    np.testing.assert_array_equal(fused["log_x"][:, 0], x0)
    assert np.ptp(modular["log_x"][0]) > 0.5         # the arms moved
    for name in names:
        np.testing.assert_allclose(fused[name], modular[name], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(modular["log_x"][[0, 1, 4, 5]], modular["log_exo"])
    np.testing.assert_array_equal(modular["log_x"][[2, 3, 6, 7]], modular["log_human"])


def test_coupled_plant_with_sources_only_stays_a_drake_system():
    """Without a discrete block nothing gives a compiled group its events: the plant driven by
    a constant and a sine stays the MultibodyPlant, and the results are unchanged."""
    builder = DiagramBuilder()
    plant, _, exo_i, human_i = add_coupled_plant(builder, *COUPLED[0], with_scene_graph=False)
    exo = builder.AddNamedSystem("exo_torque", ConstantVectorSource([2.0, -1.0]))
    human = builder.AddNamedSystem("human_torque", Sine([3.0, 1.0], [4.0, 7.0], [0.0, 1.0], 2))
    builder.Connect(exo.get_output_port(), plant.get_actuation_input_port(exo_i))
    builder.Connect(human.get_output_port(0), plant.get_actuation_input_port(human_i))
    LogVectorOutput(plant.get_state_output_port(), builder, 0.01).set_name("log_x")
    diagram = builder.Build()
    compiled = compile_diagram(diagram)
    entry = next(e for e in compiled.report.entries if e.system.endswith(plant.get_name()))
    assert entry.disposition == "kept" and compiled.group is None
    np.testing.assert_array_equal(_logs(compiled.diagram, ["log_x"], 0.3)["log_x"],
                                  _logs(diagram, ["log_x"], 0.3)["log_x"])
