"""Markers shared by the suites below, and the line between the quick run and the full one.

``bash scripts/test.sh -m "not slow"`` is the quick run; CI runs everything.  What is slow is
named here, by module, in one place (:data:`SLOW`), with why: the modules whose tests solve for
minutes (the reference targets, the MINLP searches, Table 3 row by row), drive a browser through
real solves, or put a service under load or faults.  A single test elsewhere may still carry
``@pytest.mark.slow`` itself.
"""

from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent

#: module (or folder) below tests/ -> why its tests are left out of the quick run
SLOW = {
    "reliability": "load, faults, fuzzing and isolation of a live service: minutes of real solving",
    "container": "builds the Dockerfile",
    "web/test_web_viewer.py": "a browser through real solves",
    "web/test_web_closed_loop.py": "a browser through closed-loop flights",
    "web/test_web_access.py": "a browser through real solves, with keys",
    "service/test_search_api.py": "Table 3 row by row through POST /jobs",
    "service/test_sweeps.py": "Table 3 as sweeps through the service",
    "service/test_closed_loop_api.py": "closed-loop flights through the service",
    "service/test_dask.py": "a Dask cluster solving",
    "service/test_service_schemathesis.py": "schema fuzzing of every endpoint",
    "service/test_service_robustness.py": "crashes and restarts under solves",
    "service/test_warm_start_api.py": "warm-started bunt solves through the service",
    "service/test_minlp_groups_api.py": "Egerstedt's MINLP through the service",
    "solvers/test_minlp.py": "F-8, Lotka-Volterra and the other MINLP targets",
    "solvers/test_minlp_bonmin.py": "Bonmin's branch and bound",
    "solvers/test_minlp_groups.py": "Egerstedt's MINLP in both forms",
    "solvers/test_minlp_parallel.py": "F-8 serially and in parallel",
    "solvers/test_closed_loop.py": "closed-loop flights",
    "solvers/test_closed_loop_cli.py": "closed-loop flights through the CLI",
    "solvers/test_stacv.py": "the two STACV experiments under three controllers (about a minute)",
    "solvers/test_search.py": "Table 3 row by row and the search's failure classes",
    "solvers/test_sweep.py": "bunt sweeps",
    "solvers/test_reference_targets.py": "the library's published values",
}


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "solve: runs real solves through the service (solvers.solve)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        where = Path(str(item.fspath)).resolve().relative_to(HERE).as_posix()
        if any(where == slow or where.startswith(slow + "/") for slow in SLOW):
            item.add_marker(pytest.mark.slow)
