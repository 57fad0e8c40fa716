"""Gaussian radial basis functions, shared by both papers' networks.

S_j(Z) = exp(-||Z - c_j||^2 / (2 b^2)), j = 1..N (Li et al. 2017 Section IV; Zhang et al. 2022
eq (16)). One matrix product evaluates all nodes: ||Z - c_j||^2 = ||Z||^2 - 2 c_j.Z + ||c_j||^2.
When the centres are the corners of a cube (``corner_centres``, Li et al.'s choice) the basis is a
tensor product, S_j(Z) = prod_i exp(-(Z_i - c_ji)^2 / (2 b^2)) with c_ji = +-value: 2d
exponentials instead of 2^d, and 2^(d+1) products (``corner_basis_kernel``).

Zhang et al. 2022's trained networks (Section 3.3.2, eqs (13)-(22); the readings are in
``exo_drake.control.variable_impedance``, item 4) give each node its own scalar input
(``gaussian_per_node``): ``RbfNetwork`` packs one network's parameters, ``rbf_network_kernel``
evaluates it with the gradient of its cost, and ``rbf_layer_kernel`` steps both joints'
stiffness and damping networks by eqs (20)-(22).
"""

from __future__ import annotations

import itertools

import numpy as np

from exo_drake.params import check_finite, check_positive
from exo_drake.kernels import as_array, kernel
from exo_drake.scalar import matvec, positive_part, result_array

N_NODES = 5
"""Nodes per network of Zhang et al. (Section 4.1)."""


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


class RbfNetwork:
    """One network of Zhang et al.'s Section 3.3.2 with ``n_out`` outputs, from the controller's
    parameters ``p`` (``LegControllerParams``: ``rbf_centres``, ``rbf_width``,
    ``rbf_input_weight``): parameters packed [c (5), b (5), w (5 x n_out)]; the input weights
    w_ij are fixed (``exo_drake.control.variable_impedance``, item 4)."""

    n_nodes = N_NODES

    def __init__(self, p, n_out: int):
        self.p, self.n_out = p, n_out
        self.input_weights = np.full((self.n_nodes, 2), p.rbf_input_weight)

    @property
    def size(self) -> int:
        return self.n_nodes * (2 + self.n_out)

    def initial(self) -> np.ndarray:
        return np.concatenate([np.asarray(self.p.rbf_centres, float),
                               np.full(self.n_nodes, self.p.rbf_width),
                               np.zeros(self.n_nodes * self.n_out)])

    def bounds(self):
        """(low, high) of the packed parameters: centres within twice the outermost initial
        centre, widths in [0.05, 5], output weights within +-1 (the documented
        saturation of ``exo_drake.control.variable_impedance``, item 4)."""
        n, c = self.n_nodes, 2.0 * float(np.max(np.abs(self.p.rbf_centres)))
        low = np.concatenate([np.full(n, -c), np.full(n, 0.05), np.full(n * self.n_out, -1.0)])
        high = np.concatenate([np.full(n, c), np.full(n, 5.0), np.full(n * self.n_out, 1.0)])
        return low, high

    def output(self, theta, inputs):
        """Eq (18): y_m = w^T d(x), with eqs (13)-(16)'s node inputs x_j = w_j . inputs."""
        return rbf_network_kernel(theta, np.asarray(inputs, float), self.input_weights, 0.0,
                                  np.zeros(self.n_out))[:self.n_out]


@kernel
def rbf_network_kernel(theta, inputs, input_weights, s, g):
    """One network (``RbfNetwork``; 5 nodes, n_out = len(g) outputs, theta packed [c (5), b (5),
    w (5 x n_out) row-major]) at ``inputs``: [y (n_out), gradient of
    E = 1/2 (s + g.(y(theta) - y(theta_now)))^2 at theta_now (packed like theta)].

    Eqs (13)-(18): node inputs x_j = w_j . inputs, activations d_j = exp(-(x_j - c_j)^2 /
    (2 b_j^2)), y = w^T d; dE/dy = s g, so dE/dw_jk = d_j s g_k, dE/dc_j = (w_j . s g) d_j
    (x_j - c_j) / b_j^2 and dE/db_j = (w_j . s g) d_j (x_j - c_j)^2 / b_j^3."""
    n, n_out = N_NODES, g.shape[0]
    c, b = theta[:n], theta[n:2 * n]
    d, diff = gaussian_per_node(matvec(input_weights, inputs), c, b)
    out = np.zeros(n_out + theta.shape[0])
    for j in range(n):
        de_dd = 0.0
        for k in range(n_out):
            w = theta[2 * n + j * n_out + k]
            out[k] += w * d[j]
            de_dd += w * (s * g[k])
            out[n_out + 2 * n + j * n_out + k] = d[j] * (s * g[k])
        out[n_out + j] = de_dd * d[j] * diff[j] / (b[j] * b[j])
        out[n_out + n + j] = de_dd * d[j] * diff[j] * diff[j] / (b[j] ** 3)
    return out


def rbf_gradients(net: RbfNetwork, theta, inputs, s: float, g) -> np.ndarray:
    """Gradient of E = 1/2 (s + g.(y(theta) - y(theta_now)))^2 at theta_now (packed like theta)."""
    return rbf_network_kernel(np.asarray(theta, float), np.asarray(inputs, float),
                              net.input_weights, float(s), np.asarray(g, float))[net.n_out:]


@kernel
def rbf_layer_kernel(now, before, f_n, e_n, ec_n, s, g, input_weights, low, high, rate,
                     momentum):
    """Both joints' stiffness and damping networks, one step of eqs (20)-(22) (Zhang et al.'s
    RBF-FVI, ``exo_drake.control.variable_impedance`` item 4): [parameters after the step
    (2 x n_net, row-major), outputs (2 x 3: y_K, y_B, y_f)].

    Per joint j: ``now`` / ``before`` (2 x n_net) the packed parameters [stiffness network (inputs
    force error ``f_n``, position error ``e_n``; outputs y_K, y_f), damping network (``f_n``,
    velocity error ``ec_n``; y_B)], ``s`` the filtered error, ``g`` (2 x 3) the sensitivities of
    s to [y_K, y_B, y_f]; new = now - rate grad + momentum (now - before), clipped to
    [low, high]."""
    n_k = N_NODES * (2 + 2)                # the stiffness network's parameters
    out = np.zeros(2 * now.shape[1] + 6)
    for j in range(2):
        k = rbf_network_kernel(now[j, :n_k], np.array([f_n[j], e_n[j]]), input_weights, s[j],
                               np.array([g[j, 0], g[j, 2]]))
        b = rbf_network_kernel(now[j, n_k:], np.array([f_n[j], ec_n[j]]), input_weights, s[j],
                               np.array([g[j, 1]]))
        for m in range(now.shape[1]):          # grad = [k[2:], b[1:]], a loop (no temporaries)
            grad = k[2 + m] if m < n_k else b[1 + m - n_k]
            step = now[j, m] - rate * grad + momentum * (now[j, m] - before[j, m])
            out[j * now.shape[1] + m] = np.minimum(np.maximum(step, low[m]), high[m])
        base = 2 * now.shape[1] + 3 * j
        out[base], out[base + 1], out[base + 2] = k[0], b[0], k[1]
    return out
