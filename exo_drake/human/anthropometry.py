"""Human body-segment parameters (Winter's anthropometric table).

D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley 2009, Table 4.1:
segment mass as a fraction of body mass, centre of mass and radius of gyration as fractions of
segment length.
"""

from __future__ import annotations

import dataclasses

from exo_drake.params import check_range


@dataclasses.dataclass(frozen=True)
class Segment:
    """A human segment from Winter's anthropometric table (fractions of body mass / length)."""

    mass_fraction: float
    com_fraction: float
    """Centre of mass from the proximal joint, fraction of segment length."""
    gyration_fraction: float
    """Radius of gyration about the centre of mass, fraction of segment length."""

    def __post_init__(self):
        check_range("mass_fraction", self.mass_fraction, 0.0, 1.0, low_open=True)
        check_range("com_fraction", self.com_fraction, 0.0, 1.0)
        check_range("gyration_fraction", self.gyration_fraction, 0.0, 1.0, low_open=True)


# D. A. Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Wiley 2009, Table 4.1.
WINTER_UPPER_ARM = Segment(0.028, 0.436, 0.322)
WINTER_FOREARM_HAND = Segment(0.022, 0.682, 0.468)
WINTER_THIGH = Segment(0.100, 0.433, 0.323)
WINTER_LEG_FOOT = Segment(0.061, 0.606, 0.416)


def segment_properties(segment: Segment, body_mass: float, length: float):
    """(mass kg, centre of mass from the proximal joint m, inertia about the centre kg m^2)."""
    m = segment.mass_fraction * body_mass
    return m, segment.com_fraction * length, m * (segment.gyration_fraction * length) ** 2
