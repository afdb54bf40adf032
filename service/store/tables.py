"""The store's tables (SQLAlchemy Core).  Portable SQL only: SQLite now, PostgreSQL later.

Times are UNIX seconds (double precision); JSON travels as text so that both
backends store it the same way.  Changing a table here needs a new migration
in ``migrations/versions``.
"""

from __future__ import annotations

from sqlalchemy import (Boolean, false, Column, Float, ForeignKey, Index, Integer, MetaData, String, Table, Text,
                        UniqueConstraint)

metadata = MetaData()

jobs = Table(
    "jobs", metadata,
    Column("seq", Integer, primary_key=True, autoincrement=True),
    Column("id", String(32), nullable=False, unique=True),
    Column("tenant", String(128), nullable=False, server_default=""),
    Column("problem", String(64), nullable=False),
    Column("source", String(16), nullable=False),
    Column("spec", Text, nullable=False),
    Column("parameters", Text, nullable=False),
    Column("options", Text, nullable=False),
    Column("priority", Integer, nullable=False, server_default="0"),
    Column("status", String(16), nullable=False),
    Column("created_at", Float, nullable=False),
    Column("updated_at", Float, nullable=False),
    Column("started_at", Float),
    Column("finished_at", Float),
    Column("attempts", Integer, nullable=False, server_default="0"),
    Column("lease_owner", String(200)),
    Column("lease_expires", Float),
    Column("solve_pid", Integer),
    Column("cancel_requested", Boolean, nullable=False, server_default=false()),
    Column("progress", Text),
    Column("result", Text),
    Column("error", Text),
    Column("idempotency_key", String(255)),
    Column("request_hash", String(64)),
    # Sweeps (0002): a sweep's unit of work (source 'sweep') and its members carry the sweep's id;
    # members also their index in the sweep, and are never claimed on their own.
    Column("sweep_id", String(32)),
    Column("sweep_index", Integer),
    # Closed loops and warm starts (0003): a closed-loop job's validated loop (JSON; NULL for a
    # plain solve) and the id of the job whose solution warm-starts this one.
    Column("closed_loop", Text),
    Column("warm_start", String(32)),
    UniqueConstraint("tenant", "idempotency_key", name="uq_jobs_tenant_idempotency_key"),
    Index("ix_jobs_queue", "status", "priority", "seq"),
    Index("ix_jobs_tenant_seq", "tenant", "seq"),
    Index("ix_jobs_sweep", "sweep_id", "sweep_index"),
)

events = Table(
    "events", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("job_seq", Integer, ForeignKey("jobs.seq", ondelete="CASCADE"), nullable=False),
    Column("kind", String(16), nullable=False),
    Column("data", Text, nullable=False),
    Column("created_at", Float, nullable=False),
    Index("ix_events_job", "job_seq", "id"),
)

documents = Table(
    "documents", metadata,
    Column("job_seq", Integer, ForeignKey("jobs.seq", ondelete="CASCADE"), primary_key=True),
    Column("kind", String(8), primary_key=True),  # 'final', 'nlp' (its NLP point) or 'live' (latest mesh)
    Column("body", Text, nullable=False),
    Column("etag", String(64), nullable=False),
    Column("updated_at", Float, nullable=False),
)

log_chunks = Table(
    "log_chunks", metadata,
    Column("id", Integer, primary_key=True, autoincrement=True),
    Column("job_seq", Integer, ForeignKey("jobs.seq", ondelete="CASCADE"), nullable=False),
    Column("attempt", Integer, nullable=False),
    Column("body", Text, nullable=False),
    Column("created_at", Float, nullable=False),
    Index("ix_log_chunks_job", "job_seq", "id"),
)

sweeps = Table(
    "sweeps", metadata,
    Column("seq", Integer, primary_key=True, autoincrement=True),
    Column("id", String(32), nullable=False, unique=True),
    Column("tenant", String(128), nullable=False, server_default=""),
    Column("unit_seq", Integer, ForeignKey("jobs.seq", ondelete="CASCADE"), nullable=False),
    Column("problem", String(64), nullable=False),
    Column("grid", Text, nullable=False),
    Column("mode", String(16), nullable=False),
    Column("points", Text, nullable=False),
    Column("outputs", Text, nullable=False),
    Column("created_at", Float, nullable=False),
    Index("ix_sweeps_tenant_seq", "tenant", "seq"),
)
