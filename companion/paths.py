"""Where the project's data files live: ``params/`` (models, gain sets, tuning objectives).

Looked up in this order:

1. ``$PENDULUM_PARAMS_DIR``, if set;
2. ``params/`` beside the package: a source tree or the editable install that ``make`` does;
3. ``<prefix>/share/pendulum-companion/params``: a wheel install (``pip install .``) puts the files
   there (``[tool.setuptools.data-files]`` in ``pyproject.toml``), for the interpreter's prefix or
   the prefix the package itself was installed under (``--user``, ``--prefix``).
"""

import os
import sys
from pathlib import Path

_SHARE = Path("share") / "pendulum-companion" / "params"


def _candidates():
    env = os.environ.get("PENDULUM_PARAMS_DIR")
    if env:
        yield Path(env)
    here = Path(__file__).resolve().parent
    yield here.parent / "params"
    yield Path(sys.prefix) / _SHARE
    # <prefix>/lib/pythonX.Y/site-packages/companion -> <prefix>
    if len(here.parents) > 3:
        yield here.parents[3] / _SHARE


def find_params_dir() -> Path:
    """The first candidate that holds ``model/``; the source-tree location if none does."""
    candidates = list(_candidates())
    for c in candidates:
        if (c / "model").is_dir():
            return c
    return candidates[1] if not os.environ.get("PENDULUM_PARAMS_DIR") else candidates[0]


PARAMS_DIR = find_params_dir()
MODEL_DIR = PARAMS_DIR / "model"
GAINS_DIR = PARAMS_DIR / "gains"
TUNING_DIR = PARAMS_DIR / "tuning"
