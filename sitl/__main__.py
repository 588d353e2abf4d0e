"""``python -m sitl``: same as ``pendulum-sitl``."""

import sys

from .cli import main

sys.exit(main())
