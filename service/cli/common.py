"""What the ``costate`` commands share: exit codes, reading a problem and ``NAME=VALUE``
assignments from the command line, printing a spec's issues, and reaching a service
(``--server`` defaults to ``$COSTATE_SERVER`` or http://127.0.0.1:8000, ``--api-key`` to
``$COSTATE_API_KEY``)."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

from problems import Spec, SpecError, library, load_document, validate
from problems.options import parse_scalar

from .table_files import inline_table_files

if TYPE_CHECKING:
    from ..client import Client

EXIT_OK, EXIT_UNSOLVED, EXIT_INVALID = 0, 1, 2


def load_problem(name_or_file: str) -> Spec:
    """A library name or a spec file (JSON/YAML) to a validated Spec."""
    if name_or_file in library.names():
        return library.get(name_or_file)
    path = Path(name_or_file)
    if not path.is_file():
        raise FileNotFoundError(
            f"'{name_or_file}' is neither a library problem ({', '.join(library.names())}) nor a file")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise FileNotFoundError(f"cannot read '{name_or_file}': {err.strerror}") from None
    return validate(inline_table_files(load_document(data, path.name), path.parent))


def parse_assignments(items: Sequence[str], what: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{what} '{item}' must look like NAME=VALUE")
        out[key.strip()] = parse_scalar(value)
    return out


def print_issues(err: SpecError) -> int:
    """Every issue on stderr, one a line; the exit status of invalid input."""
    for issue in err.issues:
        print(str(issue), file=sys.stderr)
    return EXIT_INVALID


def read_request(args: Any, extra: Callable[[], Any] | None = None,
                 cases: bool = False) -> tuple[Any, ...] | None:
    """(problem or spec document, parameters, options[, extra()]) from the command line, or None
    after printing what is wrong (the caller exits 2).  With ``cases``, a closed-loop case's name
    is a target too (returned as the name)."""
    try:
        more = (extra(),) if extra is not None else ()
        parameters = parse_assignments(args.set, "--set")
        options = parse_assignments(args.option, "--option")
        if args.problem in library.names() or (cases and args.problem in library.closed_loop_cases()):
            target: Any = args.problem
        else:
            path = Path(args.problem)
            if not path.is_file():
                raise FileNotFoundError(f"'{args.problem}' is neither a library problem nor a file"
                                        + (" (nor a closed-loop case)" if cases else ""))
            target = inline_table_files(load_document(path.read_bytes(), path.name), path.parent)
    except SpecError as err:
        print_issues(err)
        return None
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return None
    return (target, parameters, options, *more)




def client(args: Any) -> "Client":
    # Imported here: httpx loads rich, a third of a second the local commands do without.
    from ..client import Client

    key = args.api_key
    if key is not None:
        print("warning: --api-key is readable by every local user (ps); use COSTATE_API_KEY or --api-key-file",
              file=sys.stderr)
    elif args.api_key_file:
        try:
            lines = [line.strip() for line in Path(args.api_key_file).read_text(encoding="utf-8").splitlines()]
        except OSError as err:
            print(f"error: --api-key-file {args.api_key_file}: {err.strerror or err}", file=sys.stderr)
            raise SystemExit(EXIT_INVALID) from None
        key = next((line for line in lines if line and not line.startswith("#")), None)
    else:
        key = os.environ.get("COSTATE_API_KEY")
    return Client(args.server, api_key=key)


def fail(err: Exception) -> int:
    """Say what went wrong with a request; its exit status (2 for what the service refused as
    invalid or unknown, else 1)."""
    from ..client import ApiError  # loaded already: only a request fails

    if isinstance(err, ApiError):
        print(f"error: {err.describe()}", file=sys.stderr)
        return EXIT_INVALID if err.status in (404, 413, 422) else EXIT_UNSOLVED
    print(f"error: {err}", file=sys.stderr)
    return EXIT_UNSOLVED
