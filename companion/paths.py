"""Where the project's data files live (``params/`` beside the package, editable install)."""

from pathlib import Path

PARAMS_DIR = Path(__file__).resolve().parent.parent / "params"
MODEL_DIR = PARAMS_DIR / "model"
GAINS_DIR = PARAMS_DIR / "gains"
TUNING_DIR = PARAMS_DIR / "tuning"
