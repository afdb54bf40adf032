"""Markers shared by the suites below (tests/service and tests/reliability run real solves)."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "solve: runs real solves through the service (solvers.solve)")
