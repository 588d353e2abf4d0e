"""Suite-wide test policy.

Real-time end-to-end tests (marker ``e2e``: SITL stub, companion and client as separate processes on
the wall clock) run on a machine whose virtual CPUs are descheduled now and then for up to ~150 ms
(measured by ``bench/bench_sitl.py``'s concurrent probe process and by a plain busy loop), which is
close to the Table IV loop's 0.18 s delay margin.  Such a test is repeated up to twice after a
failure; a genuine fault fails all three runs.  Pure and in-process tests are never repeated.
"""

import pytest

E2E_RERUNS = 2


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("e2e") and not item.get_closest_marker("flaky"):
            item.add_marker(pytest.mark.flaky(reruns=E2E_RERUNS, reruns_delay=1))
