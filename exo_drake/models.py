"""Where the package's data files live: URDF models, muscle parameters, the normative gait table,
the scenario YAMLs, their variants and the Monte Carlo specs.

In the repository they are the top-level folders ``models/``, ``diagrams/`` (scenarios),
``diagrams/variants/`` and ``analysis/`` (study specs). A wheel carries the same files as the
resources of ``exo_drake/data/`` (``pyproject.toml`` maps the folders there), found through
``importlib.resources``; a source checkout (editable install, or the package on ``PYTHONPATH``)
has no ``exo_drake/data/`` and reads the repository's folders, so an edit there is seen at once.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path


def _data_root() -> Path:
    packaged = Path(str(importlib.resources.files("exo_drake"))) / "data"
    if (packaged / "models").is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent


DATA_ROOT = _data_root()
MODELS_DIR = DATA_ROOT / "models"
"""URDFs, ``upper_limb_muscles.yaml``, ``normative_gait_schwartz2008.csv``."""
SCENARIOS_DIR = DATA_ROOT / "diagrams"
"""The shipped scenario YAMLs (``upper_limb.yaml``, ``lower_limb.yaml``, ...)."""
VARIANTS_DIR = SCENARIOS_DIR / "variants"
"""The papers' readings "as printed", one YAML each."""
STUDIES_DIR = DATA_ROOT / "analysis"
"""The Monte Carlo specs (``monte_carlo_<scenario>.yaml``)."""


def packaged_configs() -> dict[str, Path]:
    """Every shipped scenario and variant by its short name (the file name without ``.yaml``):
    ``{"upper_limb": .../upper_limb.yaml, "upper_limb_eq19": .../variants/upper_limb_eq19.yaml,
    ...}``."""
    found = {}
    for folder in (SCENARIOS_DIR, VARIANTS_DIR):
        for path in sorted(folder.glob("*.yaml")):
            found[path.stem] = path
    return found


def resolve_config(value: str | Path) -> Path:
    """A ``--config`` value as a file: an existing path as given, else a shipped scenario or
    variant by short name (``upper_limb_eq19``, or ``eq19`` when one name ends that way)."""
    path = Path(value)
    if path.exists() or path.suffix in (".yaml", ".yml") or len(path.parts) > 1:
        return path
    configs = packaged_configs()
    if str(value) in configs:
        return configs[str(value)]
    matches = [name for name in configs if name.endswith("_" + str(value))]
    if len(matches) == 1:
        return configs[matches[0]]
    allowed = ", ".join(configs)
    raise ValueError(f"--config={str(value)!r} is neither a file nor one shipped scenario; "
                     f"shipped: {allowed}" + (f" (ambiguous: {', '.join(matches)})"
                                             if matches else ""))
