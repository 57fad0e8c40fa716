"""exo-drake: Drake systems for human-exoskeleton interaction control.

Blocks of Li et al. 2017 (upper limb, sEMG-driven adaptive impedance) and Zhang et al. 2022
(lower limb, fuzzy radial-based impedance) as Drake ``LeafSystem``s, plus builders for the papers'
closed loops and analysis tools that work on any diagram built from them.
"""

__version__ = "0.1.0"
