import numpy as np
import pytest

from exo_drake.fuzzy import (
    KD_RULES,
    KI_RULES,
    KP_RULES,
    LABELS,
    FuzzyInference,
    memberships,
    scaled,
)


def test_table_i_reconstruction_keeps_the_printed_entries():
    printed = """NB NM NM NS ZO ZO
                 NB NM NS NS ZO ZO
                 NM NS NS ZO PS PS
                 NM NS ZO PS PS PM
                 NS ZO PS PS PM PB
                 ZO ZO PS PM PB PB
                 ZO ZO PS PM PB PB"""
    for row, text in zip(KP_RULES, printed.splitlines()):
        assert [LABELS[i] for i in row[1:]] == text.split()
    assert np.all(np.diff(KP_RULES, axis=1) >= 0)   # non-decreasing in e, row by row


def test_memberships_partition_of_unity_and_saturation():
    x = np.linspace(-2.0, 2.0, 101)
    mu = memberships(x, -1.5, 1.5)
    np.testing.assert_allclose(mu.sum(axis=1), 1.0)
    np.testing.assert_allclose(mu[0], [1, 0, 0, 0, 0, 0, 0])
    assert memberships([0.25], -1.5, 1.5)[0, 3] == pytest.approx(0.5)


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_agrees_with_scikit_fuzzy():
    skfuzzy = pytest.importorskip("skfuzzy")
    from skfuzzy import control as ctrl

    e_u = np.linspace(-1.5, 1.5, 301)
    ec_u = np.linspace(-0.5, 0.5, 301)
    out_u = np.linspace(-1.0, 1.0, 201)
    e = ctrl.Antecedent(e_u, "e")
    ec = ctrl.Antecedent(ec_u, "ec")
    outputs = {name: ctrl.Consequent(out_u, name, defuzzify_method="centroid")
               for name in ("kp", "ki", "kd")}
    for var, (lo, hi) in ((e, (-1.5, 1.5)), (ec, (-0.5, 0.5))):
        centres = np.linspace(lo, hi, 7)
        h = centres[1] - centres[0]
        for k, name in enumerate(LABELS):
            var[name] = skfuzzy.trimf(var.universe, [centres[k] - h, centres[k], centres[k] + h])
    for out in outputs.values():
        centres = np.linspace(-1, 1, 7)
        h = centres[1] - centres[0]
        for k, name in enumerate(LABELS):
            out[name] = skfuzzy.trimf(out.universe, [centres[k] - h, centres[k], centres[k] + h])
    rules = []
    for name, table in (("kp", KP_RULES), ("ki", KI_RULES), ("kd", KD_RULES)):
        for i in range(7):
            for j in range(7):
                rules.append(ctrl.Rule(ec[LABELS[i]] & e[LABELS[j]],
                                       outputs[name][LABELS[table[i, j]]]))
    sim = ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules))
    ours = FuzzyInference([KP_RULES, KI_RULES, KD_RULES])
    rng = np.random.default_rng(7)
    points = np.column_stack([rng.uniform(-1.5, 1.5, 40), rng.uniform(-0.5, 0.5, 40)])
    points = np.vstack([points, [[0.0, 0.0], [1.5, 0.5], [-1.5, -0.5], [0.5, 0.0]]])
    mine = ours(points[:, 0], points[:, 1])
    for (pe, pec), row in zip(points, mine):
        sim.input["e"] = pe
        sim.input["ec"] = pec
        sim.compute()
        np.testing.assert_allclose(row, [sim.output[n] for n in ("kp", "ki", "kd")], atol=5e-3)


def test_vectorised_over_samples():
    f = FuzzyInference([KP_RULES])
    batch = f([0.1, -0.7, 1.2], [0.0, 0.2, -0.4])
    single = np.vstack([f([a], [b]) for a, b in [(0.1, 0.0), (-0.7, 0.2), (1.2, -0.4)]])
    np.testing.assert_allclose(batch, single)


def test_bad_input():
    with pytest.raises(ValueError, match="range"):
        FuzzyInference([KP_RULES], e_range=(1.0, -1.0))
    with pytest.raises(ValueError, match="7 x 7"):
        FuzzyInference([KP_RULES[:6]])
    assert scaled(0.0, -150, 150) == 0.0
