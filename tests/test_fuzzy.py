import numpy as np
import pytest

from exo_drake.control.fuzzy import (
    KD_RULES,
    KI_RULES,
    KP_RULES,
    LABELS,
    FuzzyInference,
    memberships,
    scikit_fuzzy_equivalent,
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
    pytest.importorskip("skfuzzy")
    tables = [KP_RULES, KI_RULES, KD_RULES]
    sim = scikit_fuzzy_equivalent(tables)
    ours = FuzzyInference(tables)
    rng = np.random.default_rng(7)
    points = np.column_stack([rng.uniform(-1.5, 1.5, 40), rng.uniform(-0.5, 0.5, 40)])
    points = np.vstack([points, [[0.0, 0.0], [1.5, 0.5], [-1.5, -0.5], [0.5, 0.0]]])
    mine = ours(points[:, 0], points[:, 1])
    for (pe, pec), row in zip(points, mine):
        sim.input["e"] = pe
        sim.input["ec"] = pec
        sim.compute()
        np.testing.assert_allclose(row, [sim.output[f"out{t}"] for t in range(3)], atol=5e-3)


def test_compiled_inference_equals_the_array_form():
    # The same Mamdani inference written as whole-array operations (the form this module used
    # before the compiled loops): an independent second implementation.
    tables = [KP_RULES, KI_RULES, KD_RULES, KP_RULES, KD_RULES, KI_RULES]
    f = FuzzyInference(tables)
    rng = np.random.default_rng(11)
    e, ec = rng.uniform(-1.7, 1.7, 200), rng.uniform(-0.6, 0.6, 200)
    mu_e, mu_ec = memberships(e, -1.5, 1.5), memberships(ec, -0.5, 0.5)
    flat = np.asarray(tables).reshape(len(tables), 49)
    one_hot = (flat[:, :, None] == np.arange(7)[None, None, :]).astype(float)
    firing = np.minimum(mu_ec[:, :, None], mu_e[:, None, :]).reshape(len(e), 49)
    strength = np.max(firing[:, None, :, None] * one_hot[None], axis=2)
    aggregate = np.minimum(strength[..., None], f.output_mf[None, None]).max(axis=2)
    total = aggregate.sum(axis=-1)
    expected = (aggregate * f.universe).sum(axis=-1) / np.where(total > 0, total, 1.0)
    np.testing.assert_allclose(f(e, ec), expected, rtol=0, atol=1e-14)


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
