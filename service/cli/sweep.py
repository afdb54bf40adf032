"""``costate sweep``: a parameter sweep through a running service (:mod:`service.client`).

    costate sweep bunt --grid W=0,0.25,0.5,0.75,1 [--grid h_max1=150,170] [--zip]
                       [--output EXPR]... [--set NAME=VALUE] [--option KEY=VALUE] [--wait] [--format csv]

Without ``--wait`` it prints the sweep's id; with it, the members' states as they change and
then the summary table (aligned text, or CSV with ``--format csv``; JSON with ``--format json``).
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from ..status import STATUSES, SUCCEEDED
from .common import EXIT_INVALID, EXIT_OK, EXIT_UNSOLVED, client, fail, read_request


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    grid: dict[str, list[float]] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--grid '{item}' must look like NAME=V1,V2,...")
        try:
            nums = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            raise ValueError(f"--grid {name}: values must be numbers separated by commas") from None
        if not nums or not all(math.isfinite(v) for v in nums):
            raise ValueError(f"--grid {name}: at least one finite number")
        grid[name] = nums
    return grid


def _table(sweep: dict[str, Any]) -> str:
    table = sweep.get("summary") or {"columns": [], "rows": []}
    cols = [c for c in table["columns"] if c != "job"]
    keep = [i for i, c in enumerate(table["columns"]) if c != "job"]

    def cell(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.6g}"
        return str(v)

    rows = [[cell(r[i]) for i in keep] for r in table["rows"]]
    widths = [max([len(c)] + [len(r[k]) for r in rows]) for k, c in enumerate(cols)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(cols, widths))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, widths)) for r in rows]
    return "\n".join(lines) + "\n"


def member_summary(members: list[dict[str, Any]]) -> str:
    """How many members are in each state, in the states' own order: ``2 succeeded, 1 running, 2 queued
    of 5``."""
    counts = {status: sum(m["status"] == status for m in members) for status in STATUSES}
    ordered = sorted((s for s in STATUSES if counts[s]), key=lambda s: -STATUSES.index(s))
    return ", ".join(f"{counts[s]} {s}" for s in ordered) + f" of {len(members)}"


def cmd_sweep(args: Any) -> int:
    request = read_request(args, extra=lambda: parse_grid(args.grid))
    if request is None:
        return EXIT_INVALID
    target, parameters, options, grid = request

    with client(args) as api:
        try:
            sweep = api.submit_sweep(target, grid, mode="zip" if args.zip else "factorial",
                                        outputs=args.output or None, parameters=parameters, options=options,
                                        priority=args.priority)
        except Exception as err:
            return fail(err)
        print(sweep["id"], file=sys.stdout if not args.wait else sys.stderr)
        if not args.wait:
            return EXIT_OK

        def show(s: dict[str, Any]) -> None:
            if not args.quiet:
                print(f"{s['status']}: {member_summary(s['members'])}", file=sys.stderr)

        try:
            final = api.wait_sweep(sweep["id"], on_change=show)
            text = api.sweep_csv(sweep["id"]) if args.format == "csv" else None
        except KeyboardInterrupt:
            print(f"still running: {sweep['id']} (POST /sweeps/{sweep['id']}/cancel)", file=sys.stderr)
            return EXIT_UNSOLVED
        except Exception as err:
            return fail(err)
    if args.format == "csv":
        sys.stdout.write(text or "")
    elif args.format == "json":
        print(json.dumps(final, indent=2))
    else:
        sys.stdout.write(_table(final))
    ok = final["status"] == SUCCEEDED and all(m["status"] == SUCCEEDED for m in final["members"])
    return EXIT_OK if ok else EXIT_UNSOLVED
