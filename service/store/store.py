"""The job store: every state change of a job is one short transaction here.

SQLite (the default) runs in WAL mode with a busy timeout; every transaction
that writes starts with ``BEGIN IMMEDIATE`` so that it takes the write lock
before it reads (a deferred transaction that reads and then writes fails at
once with "database is locked").  Claims are written as
``SELECT ... FOR UPDATE SKIP LOCKED`` followed by a conditional ``UPDATE``:
on SQLite the row lock is a no-op and the immediate transaction serialises
claims; on PostgreSQL the same statement lets workers skip each other's rows.

Writes by a worker are fenced by its lease: an update that names a job's
``lease_owner`` does nothing once the job was re-queued or taken over, so a
job finishes exactly once.
"""

from __future__ import annotations

import json
import logging
import os
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from sqlalchemy import Connection, case, create_engine, delete, event, func, insert, select, update
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError, OperationalError
from sqlalchemy.pool import QueuePool

from ..errors import Conflict, NotFound
from ..jsonsafe import dumps
from ..status import CANCELLED, FAILED, QUEUED, RUNNING, STATUSES, SUCCEEDED, TERMINAL
from .rows import SUMMARY, etag_of, job_dict, state_event
from .queue import QueueStore
from .retention import MEMBER_SPEC, RetentionStore
from .sweeps import SweepStore
from .tables import documents, events, jobs, log_chunks

log = logging.getLogger("costate.store")
NLP = "nlp"  # the document kind of a solution's NLP point (its other kinds: 'final', 'live', LISTEN)
#: the row that says someone follows a job (an open event stream, a read of its live document) until
#: its ``updated_at``: its worker relays live documents only then (an empty body, never served)
LISTEN = "listen"
#: how long one mark of a listener holds [s] (renewed while the stream is open)
LISTEN_SECONDS = 10.0
DURATION_BUCKETS = (0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0, 1800.0)

def make_engine(url: str) -> Engine:
    if url.startswith("sqlite"):
        path = url.split("///", 1)[-1]
        if path and path != ":memory:":
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        # One connection per process (see ENGINEERING.md), used by one thread at a time.
        engine = create_engine(url, poolclass=QueuePool, pool_size=1, max_overflow=0, pool_timeout=60,
                               connect_args={"check_same_thread": False, "timeout": 30})

        @event.listens_for(engine, "connect")
        def _connect(dbapi_conn, _record):  # pragma: no cover - exercised through every test
            dbapi_conn.isolation_level = None  # we emit BEGIN ourselves
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.execute("PRAGMA synchronous=FULL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.close()

        @event.listens_for(engine, "begin")
        def _begin(conn):
            mode = conn.get_execution_options().get("costate_begin", "DEFERRED")
            conn.exec_driver_sql(f"BEGIN {mode}")

        return engine
    return create_engine(url, pool_pre_ping=True, pool_size=5, max_overflow=5)


class IdempotencyConflict(Exception):
    """The idempotency key was used before with another request body."""

    def __init__(self, job: dict[str, Any]):
        self.job = job
        super().__init__(job["id"])


class Store(SweepStore, RetentionStore, QueueStore):
    def __init__(self, url: str):
        self.url = url
        self._listen_marks: dict[int, float] = {}  # job seq -> when this process last marked a listener
        self.engine = make_engine(url)
        self.dialect = self.engine.dialect.name

    def close(self) -> None:
        self.engine.dispose()

    # ---------------------------------------------------------- transactions
    #: Why the store is not to be touched just now (its files are not writable: SQLite would die of
    #: SIGBUS on its mapped -shm), set by check_writable; every transaction raises meanwhile.
    broken: str | None = None

    def _usable(self) -> None:
        if self.broken is not None:
            raise OperationalError("store", {}, PermissionError(self.broken))

    @contextmanager
    def read(self) -> Iterator[Connection]:
        self._usable()
        with self.engine.connect() as conn:
            yield conn

    @contextmanager
    def write(self) -> Iterator[Connection]:
        self._usable()
        with self.engine.connect() as conn:
            conn.execution_options(costate_begin="IMMEDIATE")
            with conn.begin():
                yield conn

    def migrate(self, revision: str = "head") -> None:
        """Bring the schema to the newest revision, or to ``revision`` (alembic, scripts inside
        this package; an older revision is how tests make a database of an earlier release)."""
        logging.getLogger("alembic").setLevel(logging.WARNING)

        cfg = Config()
        cfg.set_main_option("script_location", str(Path(__file__).parent / "migrations"))
        with self.write() as conn:
            cfg.attributes["connection"] = conn
            command.upgrade(cfg, revision)

    def revision(self) -> str | None:
        logging.getLogger("alembic").setLevel(logging.WARNING)

        with self.read() as conn:
            return MigrationContext.configure(conn).get_current_revision()

    def ping(self) -> None:
        with self.read() as conn:
            conn.exec_driver_sql("SELECT 1")

    def check_writable(self) -> None:
        """Raise (``PermissionError``, or the driver's error) when the store cannot be written now:
        for SQLite, its file and its ``-wal`` and ``-shm`` files must be writable (an immutable
        ``-shm`` made SQLite's mapped writes kill the process with SIGBUS), else :attr:`broken` is set
        and every transaction refused until they are; then a write transaction is begun and ended."""
        if self.url.startswith("sqlite"):
            path = Path(self.url.split("///", 1)[-1])
            if path.name and str(path) != ":memory:":
                # (not the directory: while its files exist SQLite goes on without creating any)
                for p in (path, path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm")):
                    if p.exists() and not os.access(p, os.W_OK):
                        self.broken = f"{p} is not writable"
                        raise PermissionError(self.broken)
            self.broken = None
        with self.write() as conn:
            conn.exec_driver_sql("SELECT 1")

    # ------------------------------------------------------------- internals
    @staticmethod
    def _event(conn: Connection, seq: int, kind: str, data: Mapping[str, Any], now: float | None = None) -> int:
        res = conn.execute(insert(events).values(job_seq=seq, kind=kind, data=dumps(dict(data)),
                                                 created_at=now or time.time()))
        return int(res.inserted_primary_key[0])

    @staticmethod
    def _get(conn: Connection, seq: int) -> dict[str, Any] | None:
        row = conn.execute(select(*SUMMARY).where(jobs.c.seq == seq)).first()
        return job_dict(row) if row else None

    def job_at(self, seq: int) -> dict[str, Any] | None:
        """A job's summary by its sequence number (any tenant's: the worker side)."""
        with self.read() as conn:
            return self._get(conn, seq)

    @staticmethod
    def _drop_live(conn: Connection, seq: int) -> None:
        """A job's live document ends with its run (or its attempt)."""
        conn.execute(delete(documents).where(documents.c.job_seq == seq, documents.c.kind == "live"))

    # ------------------------------------------------------------- API side
    def create_job(self, *, tenant: str, problem: str, source: str, spec: Mapping[str, Any],
                   parameters: Mapping[str, Any], options: Mapping[str, Any], priority: int = 0,
                   idempotency_key: str | None = None, request_hash: str | None = None,
                   closed_loop: Mapping[str, Any] | None = None,
                   warm_start: str | None = None) -> tuple[dict[str, Any], bool]:
        """Insert a queued job, committed before this returns.  ``(job, created)``;
        with an idempotency key seen before, the earlier job and ``False``.

        ``closed_loop`` makes it a closed-loop job; ``warm_start`` names a job of the same tenant
        whose solution starts this one: checked here, in the transaction that inserts the job
        (:class:`~service.errors.NotFound` when there is no such job for this tenant,
        :class:`~service.errors.Conflict` when it has no solution)."""
        now = time.time()
        try:
            with self.write() as conn:
                if idempotency_key is not None:
                    old = self._by_key(conn, tenant, idempotency_key)
                    if old is not None:
                        return self._replay(old, request_hash), False
                if warm_start is not None:
                    self._check_warm_start(conn, tenant, warm_start)
                res = conn.execute(insert(jobs).values(
                    id=uuid.uuid4().hex, tenant=tenant, problem=problem, source=source, spec=dumps(dict(spec)),
                    parameters=dumps(dict(parameters)), options=dumps(dict(options)), priority=priority,
                    status=QUEUED, created_at=now, updated_at=now, attempts=0, cancel_requested=False,
                    idempotency_key=idempotency_key, request_hash=request_hash,
                    closed_loop=dumps(dict(closed_loop)) if closed_loop is not None else None,
                    warm_start=warm_start))
                seq = int(res.inserted_primary_key[0])
                self._event(conn, seq, "state", {"status": QUEUED}, now)
                job = self._get(conn, seq)
                assert job is not None
                return job, True
        except IntegrityError:
            # Another request with this key won the race (PostgreSQL); that one's job stands.
            with self.read() as conn:
                old = self._by_key(conn, tenant, idempotency_key or "")
            if old is None:
                raise
            return self._replay(old, request_hash), False

    @staticmethod
    def _check_warm_start(conn: Connection, tenant: str, job_id: str) -> None:
        row = conn.execute(select(jobs.c.seq, jobs.c.status).where(jobs.c.id == job_id,
                                                                   jobs.c.tenant == tenant)).first()
        if row is None:  # another tenant's job is as unknown as one that never was
            raise NotFound(f"no job {job_id} to warm start from",
                           errors=[{"path": "warm_start", "message": f"no job '{job_id}'"}])
        has = conn.execute(select(documents.c.job_seq).where(documents.c.job_seq == row.seq,
                                                             documents.c.kind == "final")).first()
        if row.status != SUCCEEDED or has is None:
            why = "it has not finished yet" if row.status in (QUEUED, RUNNING) else f"it ended {row.status}"
            raise Conflict(f"job {job_id} has no solution to warm start from: {why}",
                           errors=[{"path": "warm_start", "message": f"job '{job_id}' has no solution ({why})"}])

    def warm_start_document(self, job: Mapping[str, Any]) -> str | None:
        """The final solution document of the job that warm-starts ``job`` (same tenant), if any,
        with its NLP point (see :meth:`_put_solution`)."""
        if not job.get("warm_start"):
            return None
        with self.read() as conn:
            rows = {r.kind: r.body for r in conn.execute(
                select(documents.c.kind, documents.c.body).select_from(documents.join(jobs))
                .where(jobs.c.id == job["warm_start"], jobs.c.tenant == job["tenant"],
                       documents.c.kind.in_(("final", NLP))))}
        if "final" not in rows:
            return None
        if NLP not in rows:
            return rows["final"]
        doc = json.loads(rows["final"])
        doc["nlp"] = json.loads(rows[NLP])
        return json.dumps(doc, separators=(",", ":"))

    @staticmethod
    def _by_key(conn: Connection, tenant: str, key: str) -> dict[str, Any] | None:
        row = conn.execute(select(*SUMMARY, jobs.c.request_hash)
                           .where(jobs.c.tenant == tenant, jobs.c.idempotency_key == key)).first()
        return job_dict(row) if row else None

    def job_by_key(self, tenant: str, key: str) -> dict[str, Any] | None:
        """The job made with this idempotency key (with its ``request_hash``), if any."""
        with self.read() as conn:
            return self._by_key(conn, tenant, key)

    @staticmethod
    def _replay(old: dict[str, Any], request_hash: str | None) -> dict[str, Any]:
        if old.pop("request_hash", None) != request_hash:
            raise IdempotencyConflict(old)
        return old

    def get_job(self, job_id: str, tenant: str, *, with_spec: bool = False) -> dict[str, Any] | None:
        cols = list(SUMMARY) + ([jobs.c.spec] if with_spec else [])
        with self.read() as conn:
            row = conn.execute(select(*cols).where(jobs.c.id == job_id, jobs.c.tenant == tenant)).first()
            if row is None:
                return None
            if with_spec and row.spec == MEMBER_SPEC and row.sweep_id is not None:  # its sweep's spec
                return job_dict({**row._mapping, "spec": self.member_spec(conn, row.sweep_id) or "{}"})
        return job_dict(row)

    def list_jobs(self, tenant: str, *, status: list[str] | None = None, problem: str | None = None,
                  created_after: float | None = None, created_before: float | None = None,
                  before_seq: int | None = None, limit: int = 50,
                  sweep_units: bool = False) -> tuple[list[dict[str, Any]], int | None]:
        """Newest first; returns the page and the cursor (a seq) of the next page, if any.  Jobs, or
        with ``sweep_units`` the sweeps' units of work (which are never listed as jobs)."""
        units = jobs.c.source == "sweep"
        q = select(*SUMMARY).where(jobs.c.tenant == tenant, units if sweep_units else ~units)
        if status:
            q = q.where(jobs.c.status.in_(status))
        if problem:
            q = q.where(jobs.c.problem == problem)
        if created_after is not None:
            q = q.where(jobs.c.created_at >= created_after)
        if created_before is not None:
            q = q.where(jobs.c.created_at < created_before)
        if before_seq is not None:
            q = q.where(jobs.c.seq < before_seq)
        q = q.order_by(jobs.c.seq.desc()).limit(limit + 1)
        with self.read() as conn:
            rows = [job_dict(r) for r in conn.execute(q)]
        more = len(rows) > limit
        rows = rows[:limit]
        return rows, (rows[-1]["seq"] if more and rows else None)

    def request_cancel(self, job_id: str, tenant: str) -> dict[str, Any] | None:
        """Cancel a queued job at once; flag a running one for its worker.  Returns the job."""
        now = time.time()
        with self.write() as conn:
            row = conn.execute(select(jobs.c.seq, jobs.c.status)
                               .where(jobs.c.id == job_id, jobs.c.tenant == tenant)).first()
            if row is None:
                return None
            if row.status == QUEUED:
                conn.execute(update(jobs).where(jobs.c.seq == row.seq).values(
                    status=CANCELLED, finished_at=now, updated_at=now, cancel_requested=True,
                    error=dumps({"type": "cancelled", "message": "cancelled before it started"})))
                self._event(conn, row.seq, "state", {
                    "status": CANCELLED, "error": {"type": "cancelled", "message": "cancelled before it started"}},
                    now)
            elif row.status == RUNNING:
                conn.execute(update(jobs).where(jobs.c.seq == row.seq).values(cancel_requested=True,
                                                                              updated_at=now))
            return self._get(conn, row.seq)

    def events_after(self, seq: int, after_id: int = 0, limit: int = 500) -> list[dict[str, Any]]:
        with self.read() as conn:
            rows = conn.execute(select(events.c.id, events.c.kind, events.c.data, events.c.created_at)
                                .where(events.c.job_seq == seq, events.c.id > after_id)
                                .order_by(events.c.id).limit(limit)).all()
        return [{"id": r.id, "kind": r.kind, "data": json.loads(r.data), "created_at": r.created_at} for r in rows]

    def mark_listener(self, seq: int, seconds: float = LISTEN_SECONDS) -> None:
        """Someone follows job ``seq`` for the next ``seconds``: its worker relays live documents
        (:meth:`listened`).  Written at most every third of ``seconds`` per job by this process."""
        now = time.monotonic()
        marks = self._listen_marks
        if now - marks.get(seq, -1e9) < seconds / 3:
            return
        marks[seq] = now
        if len(marks) > 10_000:
            marks.clear()
        try:
            with self.write() as conn:
                self._put_document(conn, seq, LISTEN, "", time.time() + seconds)
        except Exception:  # the job is gone, or the store takes no writes now: best effort (readers go on)
            log.debug("could not mark job %s followed", seq, exc_info=True)

    def listened(self, seqs: list[int]) -> bool:
        """Whether anyone follows one of these jobs now (:meth:`mark_listener`) - polled by workers."""
        with self.read() as conn:
            row = conn.execute(select(documents.c.job_seq).where(
                documents.c.job_seq.in_(list(seqs)), documents.c.kind == LISTEN,
                documents.c.updated_at > time.time()).limit(1)).first()
        return row is not None

    def get_document(self, seq: int, kind: str = "final") -> tuple[str, str] | None:
        """(body, etag) of the final or the latest mesh's solution document.  A read of the live
        document marks a listener (:meth:`mark_listener`), so that later ones are relayed."""
        if kind == "live":
            self.mark_listener(seq)
        with self.read() as conn:
            row = conn.execute(select(documents.c.body, documents.c.etag)
                               .where(documents.c.job_seq == seq, documents.c.kind == kind)).first()
        return (row.body, row.etag) if row else None

    def get_log(self, seq: int) -> str:
        with self.read() as conn:
            rows = conn.execute(select(log_chunks.c.attempt, log_chunks.c.body)
                                .where(log_chunks.c.job_seq == seq).order_by(log_chunks.c.id)).all()
        out, attempt = [], None
        for r in rows:
            if r.attempt != attempt:
                out.append(f"=== attempt {r.attempt} ===\n")
                attempt = r.attempt
            out.append(r.body)
        return "".join(out)

    def counts(self) -> dict[str, int]:
        with self.read() as conn:
            rows = conn.execute(select(jobs.c.status, func.count()).group_by(jobs.c.status)).all()
        out = {s: 0 for s in STATUSES}
        out.update({r[0]: int(r[1]) for r in rows})
        return out

    def duration_histogram(self) -> tuple[list[tuple[float, int]], int, float]:
        """Cumulative bucket counts, count and sum of solve durations of finished runs."""
        dur = jobs.c.finished_at - jobs.c.started_at
        cols = [func.sum(case((dur <= b, 1), else_=0)) for b in DURATION_BUCKETS]
        q = select(func.count(), func.sum(dur), *cols).where(
            jobs.c.status.in_((SUCCEEDED, FAILED)), jobs.c.started_at.is_not(None), jobs.c.finished_at.is_not(None))
        with self.read() as conn:
            row = conn.execute(q).first()
        count = int(row[0] or 0)
        return [(b, int(v or 0)) for b, v in zip(DURATION_BUCKETS, row[2:])], count, float(row[1] or 0.0)

    # ---------------------------------------------------------- worker side
    def claim(self, owner: str, lease_seconds: float) -> dict[str, Any] | None:
        """Take the queued job of highest priority, oldest first; ``None`` if there is none."""
        now = time.time()
        with self.write() as conn:
            # A sweep's members are never claimed alone: their sweep's unit of work solves them.
            row = conn.execute(select(jobs.c.seq, jobs.c.attempts).where(jobs.c.status == QUEUED,
                                                                         jobs.c.sweep_index.is_(None))
                               .order_by(jobs.c.priority.desc(), jobs.c.seq).limit(1)
                               .with_for_update(skip_locked=True)).first()
            if row is None:
                return None
            attempt = row.attempts + 1
            res = conn.execute(update(jobs).where(jobs.c.seq == row.seq, jobs.c.status == QUEUED).values(
                status=RUNNING, started_at=now, updated_at=now, attempts=attempt, lease_owner=owner,
                lease_expires=now + lease_seconds, solve_pid=None, progress=None))
            if res.rowcount != 1:
                return None
            self._event(conn, row.seq, "state", {"status": RUNNING, "attempt": attempt}, now)
            full = conn.execute(select(jobs).where(jobs.c.seq == row.seq)).first()
            return job_dict(full)

    def heartbeat(self, seq: int, owner: str, lease_seconds: float, solve_pid: int | None = None) -> bool:
        """Renew the lease; ``False`` when this worker no longer owns the job."""
        now = time.time()
        values: dict[str, Any] = {"lease_expires": now + lease_seconds}
        if solve_pid is not None:
            values["solve_pid"] = solve_pid
        with self.write() as conn:
            res = conn.execute(update(jobs).where(jobs.c.seq == seq, jobs.c.lease_owner == owner,
                                                  jobs.c.status == RUNNING).values(**values))
            return res.rowcount == 1

    def control(self, seq: int, owner: str) -> tuple[bool, bool]:
        """(still owned by ``owner``, cancel requested) - a cheap read, polled by the worker."""
        with self.read() as conn:
            row = conn.execute(select(jobs.c.status, jobs.c.lease_owner, jobs.c.cancel_requested)
                               .where(jobs.c.seq == seq)).first()
        if row is None:
            return False, False
        return row.status == RUNNING and row.lease_owner == owner, bool(row.cancel_requested)

    def record_progress(self, seq: int, owner: str, kind: str, data: Mapping[str, Any],
                        progress: Mapping[str, Any], live_document: str | None = None) -> bool:
        now = time.time()
        with self.write() as conn:
            res = conn.execute(update(jobs).where(jobs.c.seq == seq, jobs.c.lease_owner == owner,
                                                  jobs.c.status == RUNNING)
                               .values(progress=dumps(dict(progress)), updated_at=now))
            if res.rowcount != 1:
                return False
            if live_document is not None:
                self._put_document(conn, seq, "live", live_document, now)
            self._event(conn, seq, kind, data, now)
            return True

    def put_live(self, seq: int, owner: str, live_document: str) -> bool:
        """A running job's latest live document alone (one held back by the worker's rate bound);
        ``False`` without the lease.  Only the latest is kept."""
        now = time.time()
        with self.write() as conn:
            row = conn.execute(select(jobs.c.seq).where(jobs.c.seq == seq, jobs.c.lease_owner == owner,
                                                        jobs.c.status == RUNNING)).first()
            if row is None:
                return False
            self._put_document(conn, seq, "live", live_document, now)
            return True

    @staticmethod
    def _put_solution(conn: Connection, seq: int, document: str, now: float) -> None:
        """A job's final solution document, kept as two: the document clients read (``final``) and
        the solver's NLP point on the final mesh (``nlp``), which only a warm start reads and which
        is half of a bunt document's 210 KB."""
        doc = json.loads(document)
        nlp = doc.pop("nlp", None)
        if nlp is None:
            Store._put_document(conn, seq, "final", document, now)
            conn.execute(delete(documents).where(documents.c.job_seq == seq, documents.c.kind == NLP))
            return
        Store._put_document(conn, seq, "final", json.dumps(doc, separators=(",", ":")), now)
        Store._put_document(conn, seq, NLP, json.dumps(nlp, separators=(",", ":")), now)

    @staticmethod
    def _put_document(conn: Connection, seq: int, kind: str, body: str, now: float) -> None:
        tag = etag_of(body)
        res = conn.execute(update(documents).where(documents.c.job_seq == seq, documents.c.kind == kind)
                           .values(body=body, etag=tag, updated_at=now))
        if res.rowcount == 0:
            conn.execute(insert(documents).values(job_seq=seq, kind=kind, body=body, etag=tag, updated_at=now))

    def append_log(self, seq: int, attempt: int, text: str) -> None:
        if text:
            with self.write() as conn:
                conn.execute(insert(log_chunks).values(job_seq=seq, attempt=attempt, body=text,
                                                       created_at=time.time()))

    def finish(self, seq: int, owner: str, status: str, *, result: Mapping[str, Any] | None = None,
               error: Mapping[str, Any] | None = None, document: str | None = None,
               progress: Mapping[str, Any] | None = None) -> bool:
        """End a run: succeeded, failed or cancelled.  ``False`` (and no change) without the lease."""
        assert status in TERMINAL
        now = time.time()
        values: dict[str, Any] = dict(status=status, finished_at=now, updated_at=now, lease_owner=None,
                                      lease_expires=None, result=dumps(result) if result is not None else None,
                                      error=dumps(error) if error is not None else None)
        if progress is not None:
            values["progress"] = dumps(dict(progress))
        with self.write() as conn:
            if status == CANCELLED and document is None:
                document, result = self._partial(conn, seq, result)
                values["result"] = dumps(result) if result is not None else None
            res = conn.execute(update(jobs).where(jobs.c.seq == seq, jobs.c.lease_owner == owner,
                                                  jobs.c.status == RUNNING).values(**values))
            if res.rowcount != 1:
                return False
            if document is not None:
                self._put_solution(conn, seq, document, now)
            self._drop_live(conn, seq)
            self._event(conn, seq, "state", state_event(status, result, error), now)
            return True

    @staticmethod
    def _partial(conn: Connection, seq: int, result: Mapping[str, Any] | None
                 ) -> tuple[str | None, Mapping[str, Any] | None]:
        """A job cancelled while running keeps its best-so-far solution: the live document of its
        last mesh iteration (a closed loop's: the flight so far) when that iterate solved (status
        optimal or acceptable, so feasible on its mesh), marked ``partial: true``; its result says
        so too.  ``(None, result)`` when there is none."""
        row = conn.execute(select(documents.c.body).where(documents.c.job_seq == seq,
                                                          documents.c.kind == "live")).first()
        if row is None:
            return None, result
        try:
            doc = json.loads(row.body)
        except ValueError:
            return None, result
        if not isinstance(doc, dict) or doc.get("status") not in ("optimal", "acceptable"):
            return None, result
        mesh = conn.execute(select(events.c.data).where(events.c.job_seq == seq, events.c.kind == "mesh")
                            .order_by(events.c.id.desc()).limit(1)).scalar()
        last = json.loads(mesh).get("mesh_iteration") if mesh else None  # (the live document's mesh)
        where = f"mesh iteration {last}" if last is not None else "its last iterate"
        doc["partial"] = True
        doc["message"] = (f"partial: the job was cancelled; this is {where}, the last solved before it stopped "
                          f"(not refined to the mesh tolerance). {doc.get('message') or ''}").strip()
        kept = {**(result or {}), "status": doc["status"], "objective": doc.get("objective"),
                "message": doc["message"], "partial": True}
        return json.dumps(doc, separators=(",", ":")), kept

    def requeue(self, seq: int, owner: str, reason: str, *, count_attempt: bool = False) -> bool:
        """Put a running job back in the queue (shutdown); the attempt is not counted unless asked."""
        now = time.time()
        with self.write() as conn:
            row = conn.execute(select(jobs.c.attempts, jobs.c.cancel_requested)
                               .where(jobs.c.seq == seq, jobs.c.lease_owner == owner,
                                      jobs.c.status == RUNNING)).first()
            if row is None:
                return False
            if row.cancel_requested:
                err = {"type": "cancelled", "message": "cancelled by request"}
                document, result = self._partial(conn, seq, None)
                conn.execute(update(jobs).where(jobs.c.seq == seq).values(
                    status=CANCELLED, finished_at=now, updated_at=now, lease_owner=None, lease_expires=None,
                    error=dumps(err), result=dumps(result) if result is not None else None))
                if document is not None:
                    self._put_solution(conn, seq, document, now)
                self._drop_live(conn, seq)
                self._event(conn, seq, "state", state_event(CANCELLED, result, err), now)
                return True
            attempts = row.attempts if count_attempt else max(0, row.attempts - 1)
            conn.execute(update(jobs).where(jobs.c.seq == seq).values(
                status=QUEUED, updated_at=now, started_at=None, lease_owner=None, lease_expires=None,
                solve_pid=None, attempts=attempts, progress=None))
            self._drop_live(conn, seq)
            self._event(conn, seq, "state", {"status": QUEUED, "reason": reason}, now)
            return True

    def reap(self, max_attempts: int, owner_dead: Callable[[str], bool] = lambda owner: False,
             now: float | None = None) -> list[tuple[str, str]]:
        """Re-queue (or fail, after ``max_attempts`` runs) running jobs whose lease expired or whose
        worker is known dead.  Returns ``(job id, new status)`` pairs."""
        now = now or time.time()
        out = []
        with self.write() as conn:
            rows = conn.execute(select(jobs.c.seq, jobs.c.id, jobs.c.attempts, jobs.c.lease_owner,
                                       jobs.c.lease_expires, jobs.c.cancel_requested)
                                .where(jobs.c.status == RUNNING)).all()
            for r in rows:
                expired = r.lease_expires is None or r.lease_expires < now
                dead = r.lease_owner is not None and owner_dead(r.lease_owner)
                if not (expired or dead):
                    continue
                why = "its worker stopped" if dead else "its lease expired"
                fence = update(jobs).where(jobs.c.seq == r.seq, jobs.c.status == RUNNING)
                fence = fence.where(jobs.c.lease_owner == r.lease_owner) if r.lease_owner is not None \
                    else fence.where(jobs.c.lease_owner.is_(None))
                if r.cancel_requested:
                    status, err = CANCELLED, {"type": "cancelled", "message": "cancelled by request"}
                elif r.attempts >= max_attempts:
                    status, err = FAILED, {"type": "orphaned",
                                           "message": f"{why} during attempt {r.attempts} of {max_attempts}; "
                                                      "not retried"}
                else:
                    status, err = QUEUED, None
                if status == QUEUED:
                    res = conn.execute(fence.values(status=QUEUED, updated_at=now, started_at=None,
                                                    lease_owner=None, lease_expires=None, solve_pid=None,
                                                    progress=None))
                    data: dict[str, Any] = {"status": QUEUED, "reason": f"re-queued: {why}"}
                else:
                    document, result = self._partial(conn, r.seq, None) if status == CANCELLED else (None, None)
                    kept = {"result": dumps(result)} if result is not None else {}
                    res = conn.execute(fence.values(status=status, updated_at=now, finished_at=now,
                                                    lease_owner=None, lease_expires=None, error=dumps(err), **kept))
                    data = state_event(status, result, err)
                    if res.rowcount == 1 and document is not None:
                        self._put_solution(conn, r.seq, document, now)
                if res.rowcount == 1:
                    self._drop_live(conn, r.seq)
                    self._event(conn, r.seq, "state", data, now)
                    out.append((r.id, status))
        return out

    def solve_pid(self, job_id: str) -> int | None:
        """The OS process of a running job's solve (operators and tests)."""
        with self.read() as conn:
            return conn.execute(select(jobs.c.solve_pid).where(jobs.c.id == job_id)).scalar_one_or_none()
