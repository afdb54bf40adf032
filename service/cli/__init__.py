"""The ``costate`` command line: every command and option, defined here once with click.

Local commands (``problems``, ``show``, ``validate``, ``solve``, ``closed-loop``) work without a
server (their bodies in :mod:`.local`, :mod:`.closed_loop`); the others talk to a service
(:mod:`.remote`: ``serve``, ``submit``, ``watch``, ``status``, ``fetch``, ``cancel``;
:mod:`.sweep`).  What they share is in :mod:`.common`.  A command's module is imported when the
command runs (the problems package, httpx or uvicorn are not needed for ``costate --help``).
Exit codes: 0 done, 1 the solver (or the job) ended without a solution, 2 invalid input (a
usage error too).
"""

from __future__ import annotations

import importlib
import os
import sys
from types import SimpleNamespace
from typing import Any, Callable, Sequence

import click

EPILOG = "Exit codes: 0 done, 1 the solver (or the job) ended without a solution, 2 invalid input."
CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


def _runs(module: str, function: str) -> Callable[..., int]:
    """A click callback that hands the parsed options, as attributes, to ``module.function``."""
    def run(**options: Any) -> int:
        body = getattr(importlib.import_module(f"{__name__}.{module}"), function)
        return int(body(SimpleNamespace(**options)) or 0)
    return run


def _assignments(what: str, example: str) -> Callable[[Callable], Callable]:
    """``--set NAME=VALUE`` and ``--option KEY=VALUE``, repeatable."""
    def add(f: Callable) -> Callable:
        f = click.option("--option", multiple=True, metavar="KEY=VALUE",
                         help=f"solver option, dotted ({example}); repeatable")(f)
        return click.option("--set", "set", multiple=True, metavar="NAME=VALUE", help=f"{what}; repeatable")(f)
    return add


def _remote(f: Callable) -> Callable:
    """``--server``, ``--api-key`` and ``--api-key-file`` of the commands that talk to a service."""
    f = click.option("--api-key-file", metavar="FILE", help="a file whose first line is the API key")(f)
    f = click.option("--api-key", default=None, help="API key (default $COSTATE_API_KEY; on the command line it is "
                     "readable by every local user: prefer the variable or --api-key-file)")(f)
    return click.option("--server", envvar="COSTATE_SERVER", default="http://127.0.0.1:8000", show_default=True,
                        help="service URL (or $COSTATE_SERVER)")(f)


_quiet = click.option("--quiet", is_flag=True, help="no progress bar")


class _Group(click.Group):
    """The commands listed in the order they are defined here (local ones first), not sorted."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(self.commands)


@click.group(cls=_Group, context_settings=CONTEXT, epilog=EPILOG,
             help="Optimal control: solve problem specs here or through a costate service.")
def cli() -> None:
    pass


# ------------------------------------------------------------------ local
cli.command("problems", help="List the reference library.")(_runs("local", "cmd_problems"))

cli.command("show", help="Print a library problem's spec.")(
    click.argument("name")(
        click.option("--format", type=click.Choice(["yaml", "json"]), default="yaml", show_default=True)(
            _runs("local", "cmd_show"))))

cli.command("validate", short_help="Check a spec file; exit 2 with every error found.",
            help="Check a spec file (or a library name); exit 2 with every error found.")(
    click.argument("file")(_runs("local", "cmd_validate")))


@cli.command("solve", help="Solve in this process and print the solution document.")
@click.argument("problem", metavar="NAME_OR_FILE")
@_assignments("problem parameter", "mesh.tolerance=1e-7")
@click.option("--out", metavar="FILE", help="write the solution document here instead of stdout")
@_quiet
def _solve(**options: Any) -> int:
    return _runs("local", "cmd_solve")(**options)


@cli.command("closed-loop", short_help="Fly a closed-loop case (MPC, re-planning) in this process.", help="Fly a closed-loop case (MPC, re-planning) in this process: a library case "
             "or a case file (YAML/JSON: problem, parameters, options, closed_loop). A bar of the steps on "
             "stderr, a summary on stdout.")
@click.argument("case")
@_assignments("problem parameter", "nlp.tolerance=1e-7")
@click.option("--json", metavar="FILE", help="write the closed-loop document here")
@_quiet
def _closed_loop(**options: Any) -> int:
    return _runs("closed_loop", "cmd_closed_loop")(**options)


# ----------------------------------------------------------------- remote
@cli.command("serve", help="Run the service: API and worker pool.")
@click.option("--host", help="address to bind (default 127.0.0.1)")
@click.option("--port", type=int, help="port (default 8000)")
@click.option("--workers", type=int, help="worker processes (default: the number of cores)")
@click.option("--database", help="SQLAlchemy URL (default sqlite:///DATA_DIR/costate.sqlite)")
@click.option("--executor", help="where solves run: local (default) or dask://HOST:PORT (a Dask scheduler)")
@click.option("--data-dir", help="data directory (default ./data)")
@click.option("--settings", "settings_file", metavar="FILE", help="settings file (TOML, YAML or JSON)")
@click.option("--insecure", is_flag=True, help="allow a non-loopback address without API keys")
@click.option("--api-key", multiple=True, metavar="[TENANT=]KEY", help="an accepted API key (repeatable)")
@click.option("--admin-key", multiple=True, metavar="[NAME=]KEY",
              help="an operator's key, the one kind that reads /metrics once keys are set (repeatable)")
@click.option("--api-key-file", metavar="FILE",
              help="API keys, one [TENANT=]KEY a line (not visible in ps, unlike --api-key)")
@click.option("--admin-key-file", metavar="FILE", help="admin keys, one [NAME=]KEY a line")
@click.option("--log-level", type=click.Choice(["debug", "info", "warning", "error"]))
def _serve(**options: Any) -> int:
    return _runs("remote", "cmd_serve")(**options)


@cli.command("submit", help="Submit a job to a service; its id on stdout.")
@click.argument("problem", metavar="NAME_OR_FILE")
@click.option("--closed-loop", metavar="FILE",
              help="run as a closed loop: the closed_loop object (JSON or YAML; on a case, merged onto the case's)")
@_assignments("problem parameter", "mesh.tolerance=1e-7")
@click.option("--priority", type=int, default=0, show_default=True, help="higher runs first")
@click.option("--idempotency-key", help="repeat a submission safely")
@click.option("--warm-start", metavar="JOB_ID",
              help="start from the solution of an earlier job of yours (the same problem with other parameters)")
@click.option("--wait", is_flag=True, help="follow the job's progress until it ends")
@click.option("--open", is_flag=True, help="open the job's 3D viewer in a web browser")
@_quiet
@_remote
def _submit(**options: Any) -> int:
    return _runs("remote", "cmd_submit")(**options)


@cli.command("watch", help="Follow a job's progress until it ends.")
@click.argument("id")
@_quiet
@_remote
def _watch(**options: Any) -> int:
    return _runs("remote", "cmd_watch")(**options)


@cli.command("status", help="A job's state and progress (JSON).")
@click.argument("id")
@_remote
def _status(**options: Any) -> int:
    return _runs("remote", "cmd_status")(**options)


@cli.command("fetch", help="A job's solution document (or CSV, or samples).")
@click.argument("id")
@click.option("--format", type=click.Choice(["json", "csv"]), default="json", show_default=True)
@click.option("--t", help="sample times: 0,0.5,1 or start:stop:count")
@click.option("--phase", help="only this phase")
@click.option("--layout", type=click.Choice(["table", "blocks"]), default="table", show_default=True,
              help="CSV: one table with a phase column, or a table per phase")
@click.option("--partial", is_flag=True, help="the latest mesh's document of a running job")
@click.option("--out", metavar="FILE", help="write here instead of stdout")
@_remote
def _fetch(**options: Any) -> int:
    return _runs("remote", "cmd_fetch")(**options)


@cli.command("cancel", help="Cancel a queued or running job.")
@click.argument("id")
@_remote
def _cancel(**options: Any) -> int:
    return _runs("remote", "cmd_cancel")(**options)


@cli.command("sweep", short_help="Submit a parameter sweep to a service.", help="Submit a parameter sweep to a service (members by continuation). Without --wait "
             "its id; with it, the members' states as they change, then the summary table.")
@click.argument("problem", metavar="NAME_OR_FILE")
@click.option("--grid", multiple=True, required=True, metavar="NAME=V1,V2,...",
              help="a swept parameter and its values (repeatable)")
@click.option("--zip", is_flag=True, help="zip the lists (equal lengths) instead of every combination")
@click.option("--output", multiple=True, metavar="EXPR",
              help="summary column: objective, PHASE.t0|tf|duration, max(PHASE.EXPR), min(PHASE.EXPR)")
@_assignments("a fixed problem parameter", "mesh.tolerance=1e-7")
@click.option("--priority", type=int, default=0, show_default=True)
@click.option("--wait", is_flag=True, help="follow the sweep until it ends, then print the table")
@click.option("--format", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
              help="with --wait")
@click.option("--quiet", is_flag=True, help="no member states while waiting")
@_remote
def _sweep(**options: Any) -> int:
    return _runs("sweep", "cmd_sweep")(**options)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``costate`` with ``argv`` (default the process's); the exit status."""
    try:
        return int(cli.main(args=list(argv) if argv is not None else None, prog_name="costate",
                            standalone_mode=False) or 0)
    except click.ClickException as err:  # a usage error (2), a missing file
        err.show()
        return err.exit_code
    except click.exceptions.Abort:  # Ctrl-C at a prompt
        click.echo("Aborted!", err=True)
        return 1
    except BrokenPipeError:
        # the reader went away (`costate status ID | head`): not a failure to report with a traceback.
        # stdout goes to /dev/null so that the interpreter's last flush does not raise again (Python's
        # documented way: https://docs.python.org/3/library/signal.html#note-on-sigpipe)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


__all__ = ["cli", "main"]
