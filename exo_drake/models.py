"""Where the repository's model files live (URDFs, muscle parameters, data tables)."""

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
