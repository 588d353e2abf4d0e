"""Tuning the LQR weights: the ABC optimizer of the paper, its PSO baseline, and objectives.

* :func:`abc_minimize`, :func:`pso_minimize` -- box-bounded minimizers in the
  style of :func:`scipy.optimize.differential_evolution`, returning a
  :class:`TuneResult`.
* :mod:`companion.tuning.objectives` -- the ``paper``, ``settle`` and
  ``robust`` costs over LQR weights, loaded from ``params/tuning/*.yaml``.

Everything here is pure computation (no sockets; files only through the
explicit loaders of :mod:`companion.tuning.objectives`).
"""

from .abc import abc_minimize, fitness_of_cost
from .pso import pso_minimize
from .result import TuneResult

__all__ = ["abc_minimize", "pso_minimize", "fitness_of_cost", "TuneResult"]
