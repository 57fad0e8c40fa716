"""Gaussian radial basis functions, shared by both papers' networks.

S_j(Z) = exp(-||Z - c_j||^2 / (2 b^2)), j = 1..N (Li et al. 2017 Section IV; Zhang et al. 2022
eq (16)). One matrix product evaluates all nodes: ||Z - c_j||^2 = ||Z||^2 - 2 c_j.Z + ||c_j||^2.
"""

from __future__ import annotations

import itertools

import numpy as np

from exo_drake.params import check_finite, check_positive
from exo_drake.scalar import is_float_array


def corner_centres(dim: int, value: float = 0.5) -> np.ndarray:
    """The 2^dim corners of the cube [-value, value]^dim, one per row (Li et al. 2017 Sec. V)."""
    if dim < 1:
        raise ValueError(f"dim={dim} must be at least 1")
    return np.array(list(itertools.product((-value, value), repeat=dim)), dtype=float)


def grid_centres(levels, dim: int) -> np.ndarray:
    """Every combination of ``levels`` in ``dim`` dimensions (len(levels)^dim rows)."""
    return np.array(list(itertools.product(levels, repeat=dim)), dtype=float)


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

    def __call__(self, z) -> np.ndarray:
        """S(z) for one input vector z (d,), any Drake scalar type; returns (N,)."""
        z = np.asarray(z)
        if is_float_array(z):
            d2 = z @ z - 2.0 * (self.centres @ z) + self._c_sq
            return np.exp(self._scale * np.maximum(d2, 0.0))
        diff = z[None, :] - self.centres
        return np.exp(self._scale * np.sum(diff * diff, axis=1))

    def gradient_wrt_centres(self, z) -> np.ndarray:
        """dS_j/dc_j (N x d) for float z: S_j (z - c_j) / b^2."""
        s = self(z)
        return s[:, None] * (np.asarray(z)[None, :] - self.centres) / self.width ** 2
