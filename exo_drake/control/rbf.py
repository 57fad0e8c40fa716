"""Gaussian radial basis functions, shared by both papers' networks.

S_j(Z) = exp(-||Z - c_j||^2 / (2 b^2)), j = 1..N (Li et al. 2017 Section IV; Zhang et al. 2022
eq (16)). One matrix product evaluates all nodes: ||Z - c_j||^2 = ||Z||^2 - 2 c_j.Z + ||c_j||^2.
"""

from __future__ import annotations

import itertools

import numpy as np

from exo_drake.params import check_finite, check_positive
from exo_drake.kernels import as_array, kernel
from exo_drake.scalar import positive_part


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

    @property
    def size(self) -> int:
        return self.centres.shape[0]

    @property
    def dim(self) -> int:
        return self.centres.shape[1]

    @property
    def kernel_arguments(self) -> tuple:
        """(centres, ||c_j||^2, -1 / (2 b^2)): ``basis_kernel``'s arguments after z."""
        return self.centres, self._c_sq, self._scale

    def __call__(self, z) -> np.ndarray:
        """S(z) for one input vector z (d,), any Drake scalar type; returns (N,)."""
        return basis_kernel(as_array(z), *self.kernel_arguments)


@kernel
def basis_kernel(z, centres, c_sq, scale):
    """All nodes exp(scale ||z - c_j||^2) with the distance expanded as z.z - 2 c_j.z + c_j.c_j
    (module docstring; floored at zero against rounding)."""
    return np.exp(scale * positive_part(z @ z - 2.0 * (centres @ z) + c_sq))
