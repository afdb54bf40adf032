"""Fixtures of the reliability suite: the service tests' live servers (``tests/service/svc_helpers.py``)
and, for the faults that run on both stores, a fresh PostgreSQL database per test.

Every test here starts its own ``costate serve`` subprocess on a loopback port and kills
its process group at the end; loads are bounded (``COSTATE_LOAD_JOBS``, see README "Reliability").
Without PostgreSQL on 127.0.0.1:5432 its variants are skipped, except under CI (``CI=true``),
where they fail.
"""

from __future__ import annotations

import os
import sys
import uuid
from pathlib import Path
from typing import Any, Iterator

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))

from svc_helpers import Server  # noqa: E402


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "solve: runs real solves through the service (solvers.solve)")


@pytest.fixture
def make_server(tmp_path: Path) -> Iterator[Any]:
    servers: list[Server] = []

    def make(**kw: Any) -> Server:
        s = Server(kw.pop("data_dir", tmp_path / "data"), **kw)
        servers.append(s)
        return s

    yield make
    from rel_helpers import stop_loads

    stop_loads()
    for s in servers:
        try:
            s.stop(timeout=20)
        except Exception:
            pass
        s.kill()


PG_ADMIN = "host=127.0.0.1 port=5432 user=postgres dbname=postgres connect_timeout=3"


def _unavailable(reason: str) -> None:
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI=true but PostgreSQL is not usable: {reason}")
    pytest.skip(reason)


@pytest.fixture(params=["sqlite", "postgresql"])
def database(request: pytest.FixtureRequest) -> Iterator[str | None]:
    """The store under test: ``None`` (SQLite in the server's data directory) or the URL of a
    PostgreSQL database made for this test and dropped after it."""
    if request.param == "sqlite":
        yield None
        return
    try:
        import psycopg
    except ImportError:
        _unavailable("psycopg is not installed (pip install -e '.[postgres]')")
    try:
        psycopg.connect(PG_ADMIN, autocommit=True).close()
    except Exception as err:
        _unavailable(f"no PostgreSQL on 127.0.0.1:5432 ({err})")
    db = f"costate_rel_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as c:
        c.execute(f'CREATE DATABASE "{db}"')
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:5432/{db}"
    finally:
        with psycopg.connect(PG_ADMIN, autocommit=True) as c:
            c.execute(f'DROP DATABASE "{db}" WITH (FORCE)')
