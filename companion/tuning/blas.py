"""Keep the bundled OpenBLAS libraries single-threaded while tuning.

The tuner's linear algebra is tiny (4x4 Riccati solves, 4x4 frequency
responses), and on a busy machine OpenBLAS's worker threads cost far more
than they give: measured here, one Table II ABC run took 10.5 s with the
default threads and 2.8 s with one (``bench/bench_tuning.py`` prints both).
``OPENBLAS_NUM_THREADS=1`` does the same but must be set before numpy loads;
this sets it afterwards, in this process only, through OpenBLAS's own
``*_set_num_threads`` entry point.
"""

from __future__ import annotations

import ctypes

__all__ = ["limit_blas_threads"]

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")


def limit_blas_threads(n: int = 1) -> list[str]:
    """Set the thread count of every OpenBLAS loaded in this process; best effort.

    Returns the paths of the libraries changed (empty where none is found, e.g.
    another BLAS or no ``/proc``).  Import numpy and scipy.linalg first.
    """
    try:
        with open("/proc/self/maps") as fh:
            maps = fh.read()
    except OSError:
        return []
    paths = sorted({ln.split()[-1] for ln in maps.splitlines()
                    if "openblas" in ln.lower() and ln.split()[-1].startswith("/")})
    changed = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(lib, name, None)
            if setter is not None:
                setter(ctypes.c_int(int(n)))
                changed.append(path)
                break
    return changed
