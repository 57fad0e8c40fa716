import numpy as np
import pytest
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff

from exo_drake.control.rbf import GaussianBasis, basis_kernel, corner_centres, gaussian


def test_corner_centres():
    c = corner_centres(8)
    assert c.shape == (256, 8)
    assert set(np.unique(c)) == {-0.5, 0.5}
    assert len({tuple(r) for r in c}) == 256


def test_basis_matches_definition_and_loop():
    basis = GaussianBasis(corner_centres(3), width=0.7)
    z = np.array([0.1, -0.3, 0.45])
    loop = [np.exp(-np.sum((z - c) ** 2) / (2 * 0.7 ** 2)) for c in basis.centres]
    np.testing.assert_allclose(basis(z), loop, rtol=1e-12)
    assert basis(basis.centres[2])[2] == pytest.approx(1.0)


def test_basis_autodiff_gradient():
    basis = GaussianBasis(corner_centres(2), width=0.5)
    z = np.array([0.2, -0.1])
    s_ad = basis(InitializeAutoDiff(z).reshape(-1))
    grad = ExtractGradient(s_ad)
    expected = -(z[None, :] - basis.centres) / 0.25 * basis(z)[:, None]
    np.testing.assert_allclose(grad, expected, rtol=1e-10)
    # the per-node form (paper 2's trained widths) agrees with the common-width basis
    np.testing.assert_allclose(gaussian(z, basis.centres, np.full(4, 0.5))[0], basis(z))


def test_bad_width():
    with pytest.raises(ValueError, match="width"):
        GaussianBasis(corner_centres(2), 0.0)


@pytest.mark.parametrize("dim", [1, 3, 8])
def test_corner_product_equals_the_expanded_distance(dim):
    """The tensor-product form for cube corners against the expanded-distance form on the same
    centres, compiled and plain; other centres take the expanded form."""
    basis = GaussianBasis(corner_centres(dim, 0.7), width=0.9)
    centres, c_sq, scale, corner = basis.kernel_arguments
    assert corner == 0.7
    rng = np.random.default_rng(dim)
    for z in rng.uniform(-1.5, 1.5, (20, dim)):
        expanded = basis_kernel(z, centres, c_sq, scale, 0.0)
        np.testing.assert_allclose(basis(z), expanded, rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(basis_kernel.generic(z, *basis.kernel_arguments), expanded,
                                   rtol=1e-12, atol=1e-300)
    shuffled = GaussianBasis(corner_centres(dim, 0.7)[::-1], width=0.9)
    assert dim == 1 or shuffled.kernel_arguments[3] == 0.0
    mixed = GaussianBasis(np.vstack([corner_centres(dim, 0.7)[:-1], np.full(dim, 0.1)]), 0.9)
    assert mixed.kernel_arguments[3] == 0.0
