"""Gaussian radial basis functions, shared by both papers' networks.

S_j(Z) = exp(-||Z - c_j||^2 / (2 b^2)), j = 1..N (Li et al. 2017 Section IV; Zhang et al. 2022
eq (16)). One matrix product evaluates all nodes: ||Z - c_j||^2 = ||Z||^2 - 2 c_j.Z + ||c_j||^2.
When the centres are the corners of a cube (``corner_centres``, Li et al.'s choice) the basis is a
tensor product, S_j(Z) = prod_i exp(-(Z_i - c_ji)^2 / (2 b^2)) with c_ji = +-value: 2d
exponentials instead of 2^d, and 2^(d+1) products (``corner_basis_kernel``).
"""

from __future__ import annotations

import itertools

import numpy as np

from exo_drake.params import check_finite, check_positive
from exo_drake.kernels import as_array, kernel
from exo_drake.scalar import matvec, positive_part, result_array


def corner_centres(dim: int, value: float = 0.5) -> np.ndarray:
    """The 2^dim corners of the cube [-value, value]^dim, one per row (Li et al. 2017 Sec. V)."""
    if dim < 1:
        raise ValueError(f"dim={dim} must be at least 1")
    return np.array(list(itertools.product((-value, value), repeat=dim)), dtype=float)


def gaussian(z, centres, widths):
    """exp(-||z - c_j||^2 / (2 b_j^2)) for every node j, and the differences z - c_j.

    ``widths`` is one width per node or a common one; any Drake scalar type. Returns
    (activations (N,), diff (N x d)).
    """
    diff = np.asarray(z)[None, :] - centres
    return np.exp(-np.sum(diff * diff, axis=1) / (2.0 * widths * widths)), diff


@kernel
def gaussian_per_node(x, centres, widths):
    """exp(-(x_j - c_j)^2 / (2 b_j^2)) where node j has its own scalar input x_j (Zhang et al.
    eqs (13)-(16)); returns (activations (N,), differences x - c (N,))."""
    diff = x - centres
    return np.exp(-(diff * diff) / (2.0 * widths * widths)), diff


class GaussianBasis:
    """A fixed set of Gaussian nodes with centres (N x d) and a common width b."""

    def __init__(self, centres, width: float):
        self.centres = check_finite("centres", np.atleast_2d(centres))
        check_positive("width", width)
        self.width = float(width)
        self._c_sq = np.sum(self.centres ** 2, axis=1)
        self._scale = -0.5 / self.width ** 2
        dim, value = self.centres.shape[1], abs(float(self.centres[0, 0]))
        corners = (value > 0.0 and self.centres.shape[0] == 2 ** dim
                   and np.array_equal(self.centres, corner_centres(dim, value)))
        self._corner = value if corners else 0.0

    @property
    def size(self) -> int:
        return self.centres.shape[0]

    @property
    def dim(self) -> int:
        return self.centres.shape[1]

    @property
    def kernel_arguments(self) -> tuple:
        """(centres, ||c_j||^2, -1 / (2 b^2), the cube's half side when the centres are
        ``corner_centres`` (else 0)): ``basis_kernel``'s arguments after z."""
        return self.centres, self._c_sq, self._scale, self._corner

    def __call__(self, z) -> np.ndarray:
        """S(z) for one input vector z (d,), any Drake scalar type; returns (N,)."""
        return basis_kernel(as_array(z), *self.kernel_arguments)


@kernel
def corner_basis_kernel(z, value, scale):
    """exp(scale ||z - c_j||^2) at the 2^d corners c_j of [-value, value]^d in
    ``corner_centres``' order (the first coordinate varies slowest), as the product over the
    coordinates of exp(scale (z_i + value)^2) or exp(scale (z_i - value)^2) (module docstring):
    each pass appends one coordinate as the fastest-varying one."""
    low, high = result_array(z.shape[0], z), result_array(z.shape[0], z)
    for i in range(z.shape[0]):
        low[i], high[i] = np.exp(scale * (z[i] + value) ** 2), np.exp(scale * (z[i] - value) ** 2)
    out = result_array(2 ** z.shape[0], z)
    out[0] = 1.0 + 0.0 * z[0]
    size = 1
    for i in range(z.shape[0]):
        for j in range(size - 1, -1, -1):       # from the end: out[j] is read before overwritten
            out[2 * j + 1] = out[j] * high[i]
            out[2 * j] = out[j] * low[i]
        size *= 2
    return out


@kernel
def basis_kernel(z, centres, c_sq, scale, corner):
    """All nodes exp(scale ||z - c_j||^2): ``corner_basis_kernel`` when ``corner`` (the cube's
    half side) is positive, else with the distance expanded as z.z - 2 c_j.z + c_j.c_j (module
    docstring; floored at zero against rounding)."""
    if corner > 0.0:
        return corner_basis_kernel(z, corner, scale)
    return np.exp(scale * positive_part(np.sum(z * z) - 2.0 * matvec(centres, z) + c_sq))
