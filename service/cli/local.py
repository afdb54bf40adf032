"""The ``costate`` commands that need no server: problems, show, validate, solve."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from problems import SpecError, library
from problems.options import resolve

from .common import EXIT_INVALID, EXIT_OK, EXIT_UNSOLVED, load_problem, parse_assignments, print_issues
from .progress_bar import ProgressBar


def cmd_problems(args: Any) -> int:
    for name in library.names():
        spec = library.get(name)
        print(f"{name:24s} {spec.metadata.title}")
    return EXIT_OK


def cmd_show(args: Any) -> int:
    if args.name not in library.names():
        print(f"error: unknown problem '{args.name}'", file=sys.stderr)
        return EXIT_INVALID
    if args.format == "json":
        print(json.dumps(library.get(args.name).model_dump(mode="json", by_alias=True, exclude_none=True),
                         indent=2))
    else:
        print(library.text(args.name), end="")
    return EXIT_OK


def cmd_validate(args: Any) -> int:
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


def cmd_solve(args: Any) -> int:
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
    except BaseException as err:
        bar.close()  # (on any exception: the terminal gets its cursor back)
        if isinstance(err, SpecError):
            return print_issues(err)
        raise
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
