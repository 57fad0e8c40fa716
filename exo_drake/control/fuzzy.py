"""Fuzzy inference for Zhang et al. 2022: seven sets NB..PB, rule tables, vectorised Mamdani.

Inputs e (position error) and ec (its rate) are each covered by seven triangular sets NB, NM, NS,
ZO, PS, PM, PB evenly spaced over their range (Table II: e in (-1.5, 1.5) rad, ec in (-0.5, 0.5)
rad/s; inputs beyond the range saturate at its ends, where the outer sets are shouldered). Each
output has seven triangular sets on [-1, 1] (normalised; a controller scales it to its range).
Inference: rule strength = min of the two memberships, aggregation = max of the clipped output sets,
defuzzification = centroid over ``resolution`` points of the output universe (Mamdani), compiled
(``mamdani_kernel``).

Rule tables are indexed [ec][e] (rows: the rate of error, columns: the error), as Table I prints.

Table I (K_p) reconstruction: the OCR kept six of the seven entries of every row; the column lost
is the first (e = NB). The six surviving entries of rows NB, NM, NS and PS are exactly the standard
fuzzy-PID adjustment table of the Chinese control textbooks (e.g. Liu Jinkun, *Advanced PID
Control and MATLAB Simulation*), whose first column is NB, NB, NB, NM, NM, ZO, ZO; that column is
restored, and every row of the result is non-decreasing in e. K_i and K_d are not given; the
tables below are designed and documented here:
- K_i: integral action only near the target (|e| small), none far from it, so the integral does
  not wind up during large excursions (ZO ... PB with the peak at e = ZO, ec = ZO).
- K_d: the standard table's pattern: more damping when e and ec have the same sign (the error is
  growing), less when they have opposite signs (it is already shrinking).
The variable-impedance adjustments reuse these patterns: Delta K follows K_p (stiffer when the
error is large), Delta B follows K_d, Delta M follows K_i (documented choice; the paper gives none).
"""

from __future__ import annotations

import numpy as np

from exo_drake.kernels import kernel
from exo_drake.params import check_range

LABELS = ("NB", "NM", "NS", "ZO", "PS", "PM", "PB")
_I = {name: i for i, name in enumerate(LABELS)}


def _table(rows: str) -> np.ndarray:
    t = np.array([[_I[x] for x in row.split()] for row in rows.strip().splitlines()])
    assert t.shape == (7, 7)
    return t


KP_RULES = _table("""
    NB NB NM NM NS ZO ZO
    NB NB NM NS NS ZO ZO
    NB NM NS NS ZO PS PS
    NM NM NS ZO PS PS PM
    NM NS ZO PS PS PM PB
    ZO ZO ZO PS PM PB PB
    ZO ZO ZO PS PM PB PB
""")
"""Table I with the lost e = NB column restored (module docstring)."""

KI_RULES = _table("""
    ZO ZO ZO ZO ZO ZO ZO
    ZO ZO PS PS PS ZO ZO
    ZO PS PM PM PM PS ZO
    ZO PS PM PB PM PS ZO
    ZO PS PM PM PM PS ZO
    ZO ZO PS PS PS ZO ZO
    ZO ZO ZO ZO ZO ZO ZO
""")
"""Designed: integral gain peaks at zero error and zero rate (no wind-up far from target)."""

KD_RULES = _table("""
    PB PM PS ZO NS NM NB
    PM PM PS ZO NS NM NM
    PS PS PS ZO NS NS NS
    ZO ZO ZO ZO ZO ZO ZO
    NS NS NS ZO PS PS PS
    NM NM NS ZO PS PM PM
    NB NM NS ZO PS PM PB
""")
"""Designed: damping up when e and ec share a sign (error growing), down when they oppose."""


def triangle_sets(low: float, high: float, n: int = 7):
    """Centres and half-width of n evenly spaced triangular sets covering [low, high]."""
    if not high > low:
        raise ValueError(f"range ({low}, {high}) must have low < high")
    centres = np.linspace(low, high, n)
    return centres, centres[1] - centres[0]


def memberships(x, low: float, high: float):
    """Membership of x (k,) in the seven sets over [low, high], shouldered at the ends: (k, 7)."""
    return _memberships(np.asarray(x, dtype=float), low, high, *triangle_sets(low, high))


class FuzzyInference:
    """Mamdani inference of several rule tables that share the inputs (e, ec).

    ``tables``: list of 7 x 7 index arrays (rows ec, columns e) into the output sets. Calling it
    with e, ec of shape (k,) returns (k, n_tables) outputs in [-1, 1] (``mamdani_kernel``).
    """

    def __init__(self, tables, e_range=(-1.5, 1.5), ec_range=(-0.5, 0.5), resolution: int = 201):
        check_range("resolution", resolution, 11)
        self.e_range, self.ec_range = tuple(e_range), tuple(ec_range)
        self._e_sets, self._ec_sets = triangle_sets(*self.e_range), triangle_sets(*self.ec_range)
        self.tables = np.asarray(tables)
        if self.tables.ndim != 3 or self.tables.shape[1:] != (7, 7):
            raise ValueError(f"tables must be a list of 7 x 7 rule tables, got shape "
                             f"{self.tables.shape}")
        if np.any((self.tables < 0) | (self.tables > 6)) or np.any(
                self.tables != np.round(self.tables)):
            bad = np.argwhere((self.tables < 0) | (self.tables > 6)
                              | (self.tables != np.round(self.tables)))[0]
            raise ValueError(f"tables[{bad[0]}][{bad[1]}][{bad[2]}]="
                             f"{self.tables[tuple(bad)]!r} is not a set index 0..6 (NB..PB)")
        self.tables = np.ascontiguousarray(self.tables.astype(np.int64))
        self.universe = np.linspace(-1.0, 1.0, resolution)
        self.output_mf = np.ascontiguousarray(memberships(self.universe, -1.0, 1.0).T)  # (7, R)

    @property
    def kernel_arguments(self) -> tuple:
        """``fuzzy_kernel``'s arguments after e and ec: the input sets of e and of ec, each
        ``_memberships``' (low, high, centres, half), then the tables, the output sets and the
        universe."""
        return ((float(self.e_range[0]), float(self.e_range[1]), *self._e_sets),
                (float(self.ec_range[0]), float(self.ec_range[1]), *self._ec_sets), self.tables,
                self.output_mf, self.universe)

    def __call__(self, e, ec) -> np.ndarray:
        e, ec = np.atleast_1d(np.asarray(e, float)), np.atleast_1d(np.asarray(ec, float))
        return fuzzy_kernel(e, ec, *self.kernel_arguments)


@kernel
def _memberships(x, low, high, centres, half):
    """(k, 7) memberships of x (k,) clipped to [low, high] in the triangles at ``centres``."""
    out = np.zeros((x.shape[0], centres.shape[0]))
    for n in range(x.shape[0]):
        xn = min(max(x[n], low), high)
        for i in range(centres.shape[0]):
            out[n, i] = max(0.0, 1.0 - abs(xn - centres[i]) / half)
    return out


@kernel
def fuzzy_kernel(e, ec, e_sets, ec_sets, tables, output_mf, universe):
    """``FuzzyInference`` of e, ec (k,): (k, n_tables) (``FuzzyInference.kernel_arguments``);
    ``e_sets``, ``ec_sets``: each input's range and seven triangular sets, ``_memberships``'
    (low, high, centres, half) after x."""
    return mamdani_kernel(_memberships(e, *e_sets), _memberships(ec, *ec_sets), tables,
                          output_mf, universe)


@kernel
def mamdani_kernel(mu_e, mu_ec, tables, output_mf, universe):
    """Mamdani inference on memberships mu_e, mu_ec (k, 7): rule strength = min of the two
    memberships, per output set the strongest rule concluding it, aggregation = max of the
    clipped output sets, centroid over the discrete universe (0 where nothing fires). Returns
    (k, n_tables). Written as loops: compiled, they skip the (k, tables, 7, R) temporaries the
    array form needs (float only; the fuzzy controllers run in double). Memberships and output
    sets are never negative, so a rule of membership 0 and an output set of strength 0 change no
    maximum: the loops skip them (a few of the 49 rules fire and of the 7 sets are active; the
    centroid over the universe, the cost, then runs over the active sets only)."""
    k, n_tables, n_points = mu_e.shape[0], tables.shape[0], universe.shape[0]
    out = np.zeros((k, n_tables))
    strength = np.zeros(7)
    active = np.zeros(7, dtype=np.int64)
    for n in range(k):
        for t in range(n_tables):
            strength[:] = 0.0
            for i in range(7):
                if mu_ec[n, i] > 0.0:
                    for j in range(7):
                        w = min(mu_ec[n, i], mu_e[n, j])
                        s = tables[t, i, j]
                        if w > strength[s]:
                            strength[s] = w
            n_active = 0
            for s in range(7):
                if strength[s] > 0.0:
                    active[n_active] = s
                    n_active += 1
            num, den = 0.0, 0.0
            for r in range(n_points):
                aggregate = 0.0
                for a in range(n_active):
                    clipped = min(strength[active[a]], output_mf[active[a], r])
                    if clipped > aggregate:
                        aggregate = clipped
                num += aggregate * universe[r]
                den += aggregate
            out[n, t] = num / den if den > 0.0 else 0.0
    return out


def scikit_fuzzy_equivalent(tables, e_range=(-1.5, 1.5), ec_range=(-0.5, 0.5),
                            resolution: int = 201):
    """The same rule base in scikit-fuzzy (an independent implementation, for cross-checks).

    Returns a ``ControlSystemSimulation`` with inputs ``e``, ``ec`` and outputs ``out0``,
    ``out1``, ... (one per table). Needs the test extra (scikit-fuzzy, networkx). It takes
    milliseconds per evaluation, against microseconds for ``FuzzyInference`` (benchmarks/run.py).
    """
    import skfuzzy
    from skfuzzy import control

    def sets(var, low, high):
        centres = np.linspace(low, high, 7)
        half = centres[1] - centres[0]
        for k, name in enumerate(LABELS):
            var[name] = skfuzzy.trimf(var.universe, [centres[k] - half, centres[k],
                                                     centres[k] + half])

    e = control.Antecedent(np.linspace(*e_range, 301), "e")
    ec = control.Antecedent(np.linspace(*ec_range, 301), "ec")
    sets(e, *e_range)
    sets(ec, *ec_range)
    rules = []
    for t, table in enumerate(tables):
        out = control.Consequent(np.linspace(-1.0, 1.0, resolution), f"out{t}",
                                 defuzzify_method="centroid")
        sets(out, -1.0, 1.0)
        rules += [control.Rule(ec[LABELS[i]] & e[LABELS[j]], out[LABELS[table[i][j]]])
                  for i in range(7) for j in range(7)]
    return control.ControlSystemSimulation(control.ControlSystem(rules))
