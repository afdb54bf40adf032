"""The ``costate`` commands that run or talk to a service: serve, submit, watch, status, fetch,
cancel.  Exit codes as in :mod:`service.cli`: 0 done, 1 the job failed or ended without a
solution, 2 invalid input (or an unknown job).
"""

from __future__ import annotations

import contextlib
import faulthandler
import logging
import os
import sys
import webbrowser
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable
from urllib.parse import urljoin

from problems import library, load_document

from ..settings import Settings
from ..status import RUNNING, SUCCEEDED
from .common import EXIT_INVALID, EXIT_OK, EXIT_UNSOLVED, client, fail, read_request
from .progress_bar import ProgressBar

if TYPE_CHECKING:
    from ..client import Client

# ---------------------------------------------------------------------- serve
def cmd_serve(args: Any) -> int:
    given = {k: getattr(args, k) for k in ("host", "port", "workers", "data_dir", "settings_file", "log_level",
                                           "executor") if getattr(args, k, None) is not None}
    if args.database is not None:
        given["database"] = args.database
    if args.insecure:
        given["insecure"] = True
    if args.api_key:
        given["api_keys"] = list(args.api_key)
    if args.admin_key:
        given["admin_keys"] = list(args.admin_key)
    if args.api_key or args.admin_key:
        print("warning: keys given on the command line are readable by every local user (ps); use "
              "--api-key-file / --admin-key-file or COSTATE_API_KEYS / COSTATE_ADMIN_KEYS", file=sys.stderr)
    if args.api_key_file:
        given["api_keys_file"] = args.api_key_file
    if args.admin_key_file:
        given["admin_keys_file"] = args.admin_key_file
    try:
        settings = Settings(**given)
        settings.check_exposure()
    except PermissionError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    except Exception as err:  # pydantic.ValidationError, a missing settings file
        print(f"error: invalid settings: {err}", file=sys.stderr)
        return EXIT_INVALID

    import uvicorn  # here: the server's stack is loaded by this command alone

    from ..api.app import create_app

    logging.basicConfig(level=settings.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
    # A fatal signal (SIGBUS from a store that cannot be written, SIGSEGV) leaves a traceback in the log.
    faulthandler.enable()
    app = create_app(settings)
    url = f"http://{settings.host}:{settings.port}"
    print(f"costate serving on {url} (data in {settings.data_dir}, "
          f"{settings.workers} workers{', API keys required' if settings.auth_enabled else ''})\n"
          f"  open {url}/ for the jobs and their 3D viewers, {url}/docs for the API; Ctrl-C stops",
          file=sys.stderr)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level=settings.log_level,
                            timeout_graceful_shutdown=settings.http_shutdown_seconds or None, access_log=False)
    server = _server_class()(config)
    server.run()
    if getattr(app.state, "fatal", None):
        print(f"error: {app.state.fatal}", file=sys.stderr)
        sys.stderr.flush()
        logging.shutdown()
        # Not through the interpreter's finalisation: it would close the store's connections, which
        # writes to files that cannot be written (SQLite's mapped -shm: SIGBUS).
        os._exit(EXIT_STORE)
    return EXIT_OK if server.started else EXIT_UNSOLVED


EXIT_STORE = 3  # the store stopped taking writes: a supervisor restarts the service


def _server_class():
    """uvicorn's Server, except that after a graceful stop (SIGTERM, Ctrl-C) the process exits 0:
    uvicorn itself re-raises the signal once it has shut down."""
    import uvicorn

    class Server(uvicorn.Server):
        @contextlib.contextmanager
        def capture_signals(self):
            with super().capture_signals():
                yield
                self._captured_signals.clear()

    return Server


# --------------------------------------------------------------------- submit
def open_viewer(server: str, path: str) -> None:
    """The viewer in the user's browser (``webbrowser``: $BROWSER, or the desktop's default);
    its address on stderr either way, for a machine without one."""
    url = urljoin(server.rstrip("/") + "/", path.lstrip("/"))
    opened = webbrowser.open(url)
    print(f"viewer: {url}" + ("" if opened else " (no browser found: open it yourself)"), file=sys.stderr)


def read_closed_loop(path: str | None) -> dict[str, Any] | None:
    """The ``closed_loop`` object of ``--closed-loop FILE`` (JSON or YAML)."""
    if path is None:
        return None
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"--closed-loop: no file '{path}'")
    return load_document(file.read_bytes(), file.name)


def cmd_submit(args: Any) -> int:
    request = read_request(args, extra=lambda: read_closed_loop(args.closed_loop), cases=True)
    if request is None:
        return EXIT_INVALID
    target, parameters, options, closed_loop = request
    is_case = isinstance(target, str) and target not in library.names()

    with client(args) as api:
        try:
            job = api.submit(None if is_case else target, case=target if is_case else None,
                             closed_loop=closed_loop, parameters=parameters, options=options,
                             priority=args.priority, idempotency_key=args.idempotency_key,
                             warm_start=args.warm_start)
        except Exception as err:  # refused (ApiError), or no connection
            return fail(err)
        print(job.id)
        if args.open:
            open_viewer(args.server, job.links.viewer)
        if not args.wait:
            return EXIT_OK
        return _follow(api, job.id, args.quiet)


def _follow(api: Any, job_id: str, quiet: bool) -> int:
    """The job's progress bar until it ends, then its outcome (the exit status)."""
    bar = ProgressBar(enabled=not quiet)
    try:
        final = api.wait(job_id, on_event=lambda ev: bar.update({"kind": ev.kind, **ev.data}))
    except KeyboardInterrupt:
        bar.close()
        print(f"still running: costate cancel {job_id}", file=sys.stderr)
        return EXIT_UNSOLVED
    except Exception as err:
        bar.close()
        return fail(err)
    bar.close(solved=final.status == SUCCEEDED)
    return _report(final)


def cmd_watch(args: Any) -> int:
    with client(args) as api:
        return _follow(api, args.id, args.quiet)


def _report(job: Any) -> int:
    line = f"{job.id}: {job.status}"
    if job.result is not None:
        line += f", {job.result.status}, objective {job.result.objective!r}"
        if job.result.message:
            line += f" ({job.result.message})"
    if job.error is not None:
        line += f": {job.error.message}"
    print(line, file=sys.stderr)
    solved = job.status == SUCCEEDED and job.result is not None and job.result.status in ("optimal", "acceptable")
    return EXIT_OK if solved else EXIT_UNSOLVED


# --------------------------------------------------------------- status/fetch
def _ask(args: Any, call: Callable[[Client], Any]) -> tuple[Any, int]:
    """``(call(client), EXIT_OK)``, or ``(None, exit status)`` when the request failed."""
    with client(args) as api:
        try:
            return call(api), EXIT_OK
        except Exception as err:
            return None, fail(err)


def cmd_status(args: Any) -> int:
    job, code = _ask(args, lambda api: api.get(args.id))
    if job is not None:
        print(job.model_dump_json(indent=2))
    return code


def cmd_fetch(args: Any) -> int:
    text, code = _ask(args, lambda api: api.solution_text(args.id, format=args.format, t=args.t or None,
                                                          phase=args.phase, partial=args.partial,
                                                          layout=args.layout))
    if text is None:
        return code
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text if text.endswith("\n") else text + "\n")
    return EXIT_OK


def cmd_cancel(args: Any) -> int:
    job, code = _ask(args, lambda api: api.cancel(args.id))
    if job is not None:
        print(f"{job.id}: {job.status}{' (cancel requested)' if job.status == RUNNING else ''}", file=sys.stderr)
    return code
