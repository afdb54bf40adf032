"""``costate closed-loop``: fly a closed-loop case in this process.

    costate closed-loop flight-level-gust [--set NAME=VALUE] [--option KEY=VALUE] [--json out.json]

CASE is a library case (``problems/library/closed_loop/``) or a case file (YAML/JSON:
``{problem, parameters, options, closed_loop}``).  ``--set`` overrides the problem's
parameters, ``--option`` the solver options of the open-loop solve and the re-solves.
A progress bar of the steps goes to stderr, a summary to stdout, the whole document
(a solution document with its ``closed_loop`` field) to ``--json``.  Exit codes as for
``costate solve``: 0 the flight met its constraints, 1 it did not, 2 invalid input.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from problems import SpecError, library, load_document
from problems.closed_loop import validate_case

from .common import EXIT_INVALID, EXIT_OK, EXIT_UNSOLVED, parse_assignments, print_issues
from .progress_bar import ProgressBar


def load_case(name_or_file: str) -> dict[str, Any]:
    if name_or_file in library.closed_loop_cases():
        return library.closed_loop_case(name_or_file)
    path = Path(name_or_file)
    if not path.is_file():
        raise FileNotFoundError(f"'{name_or_file}' is neither a closed-loop case "
                                f"({', '.join(library.closed_loop_cases())}) nor a file")
    return load_document(path.read_bytes(), path.name)


def summary(solution: Any) -> str:
    cl = solution.closed_loop
    steps = cl["steps"]
    lines = [f"status      {solution.status}" + (f" ({solution.message})" if solution.message else ""),
             f"controller  {cl['controller']}, period {cl['period']:g} s, {len(steps)} steps"]
    if steps:
        times = sorted(s["solve_seconds"] for s in steps)
        lines.append(f"solve time  median {times[len(times) // 2]:.4g} s, max {times[-1]:.4g} s; "
                     f"real-time factor {cl['real_time_factor']:.3g}" if cl.get("real_time_factor") else "")
    if solution.objective is not None:
        lines.append(f"objective   flown {solution.objective:.6g}, open-loop plan {cl['open_loop']['objective']:.6g}")
    if cl.get("tracking"):
        lines.append("tracking    " + ", ".join(f"{k} {v:.3g}" for k, v in cl["tracking"].items()) + " (rms)")
    figures = {k: v for k, v in (cl.get("metrics") or {}).items()
               if isinstance(v, (int, float)) and k not in ("real_time_factor", "rms_speed_error")}
    if figures:  # (a controller's own figures: a STACV flight's energy, load ratio, fan speed)
        lines.append("figures     " + ", ".join(f"{k} {v:.4g}" for k, v in figures.items()))
    if (cl.get("metrics") or {}).get("bounds_violated"):
        lines.append("bounds      violated: " + ", ".join(cl["metrics"]["bounds_violated"]))
    aux = set(cl.get("auxiliary_constraints", []))
    worst = {k: v for k, v in cl.get("violations", {}).items() if v > 0}
    if worst:
        lines.append("violations  " + ", ".join(f"{k} {v:.3g}" + (" (on a slack control, not the flight's)"
                                                                  if k in aux else "") for k, v in worst.items()))
    return "\n".join(line for line in lines if line)


def cmd_closed_loop(args: Any) -> int:
    try:
        doc = load_case(args.case)
        doc = dict(doc)
        doc["parameters"] = {**doc.get("parameters", {}), **parse_assignments(args.set, "--set")}
        doc["options"] = {**doc.get("options", {}), **parse_assignments(args.option, "--option")}
        case, spec, loop = validate_case(doc)
    except SpecError as err:
        return print_issues(err)
    except Exception as err:  # FileNotFoundError, ValueError (a bad --set), a document error
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID

    from solvers import run_closed_loop  # here: CasADi takes a second to load, and only a flight needs it

    bar = ProgressBar(enabled=not args.quiet)
    try:
        solution = run_closed_loop(spec, loop, case.parameters, case.options, progress=bar.update)
    except BaseException:
        bar.close()  # the terminal gets its cursor back
        raise
    bar.close(solved=solution.status == "optimal")
    if args.json:
        Path(args.json).write_text(solution.model_dump_json(indent=1))
    print(summary(solution))
    return EXIT_OK if solution.status == "optimal" else EXIT_UNSOLVED
