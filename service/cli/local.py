"""The ``costate`` commands that need no server: problems, show, validate, solve."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from problems import SpecError, library
from problems.options import resolve

from .common import EXIT_INVALID, EXIT_OK, EXIT_UNSOLVED, load_problem, parse_assignments, print_issues
from .progress_bar import ProgressBar


def cmd_problems(args: argparse.Namespace) -> int:
    for name in library.names():
        spec = library.get(name)
        print(f"{name:24s} {spec.metadata.title}")
    return EXIT_OK


def cmd_show(args: argparse.Namespace) -> int:
    if args.name not in library.names():
        print(f"error: unknown problem '{args.name}'", file=sys.stderr)
        return EXIT_INVALID
    if args.format == "json":
        print(json.dumps(library.get(args.name).model_dump(mode="json", by_alias=True, exclude_none=True),
                         indent=2))
    else:
        print(library.text(args.name), end="")
    return EXIT_OK


def cmd_validate(args: argparse.Namespace) -> int:
    try:
        load_problem(args.file)
    except SpecError as err:
        for issue in err.issues:  # on stdout: what was asked for
            print(str(issue))
        return EXIT_INVALID
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    print(f"{args.file}: valid")
    return EXIT_OK


def cmd_solve(args: argparse.Namespace) -> int:
    try:
        spec = load_problem(args.problem)
        parameters = parse_assignments(args.set, "--set")
        options = resolve(spec, parse_assignments(args.option, "--option"))
    except SpecError as err:
        return print_issues(err)
    except Exception as err:  # ValueError (a malformed --set), FileNotFoundError
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID

    from solvers import solve  # here: CasADi takes a second to load, and only a solve needs it

    bar = ProgressBar(enabled=not args.quiet)
    try:
        solution = solve(spec, parameters=parameters, options=options, progress=bar.update)
    except SpecError as err:
        bar.close()
        return print_issues(err)
    bar.close(solved=solution.solved)
    text = solution.model_dump_json(indent=1 if args.out else None)
    if args.out:
        Path(args.out).write_text(text)
    else:
        sys.stdout.write(text + "\n")
    summary = f"{solution.status}: objective {solution.objective!r}"
    if solution.message:
        summary += f" ({solution.message})"
    print(summary, file=sys.stderr)
    for note in solution.notes():
        print(f"note: {note}", file=sys.stderr)
    return EXIT_OK if solution.solved else EXIT_UNSOLVED


def register(sub: Any) -> None:
    """Add the local commands to ``costate``'s subparsers."""
    p = sub.add_parser("problems", help="list the reference library")
    p.set_defaults(func=cmd_problems)

    p = sub.add_parser("show", help="print a library problem's spec")
    p.add_argument("name")
    p.add_argument("--format", choices=["yaml", "json"], default="yaml")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("validate", help="check a spec file; exit 2 with every error found")
    p.add_argument("file")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("solve", help="solve in this process and print the solution document")
    p.add_argument("problem", help="library name or spec file")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="problem parameter")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="solver option, dotted (mesh.tolerance=1e-7)")
    p.add_argument("--out", help="write the solution document here instead of stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_solve)
