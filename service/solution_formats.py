"""A solution document in the forms the API serves: a CSV table, dense samples at requested
times (as JSON or CSV).  No HTTP framework in here."""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Any, Iterator, Mapping

from problems import Solution

from .errors import InvalidRequest
from .jsonsafe import finite

MAX_SAMPLES = 100_000


def parse_times(text: str) -> list[float]:
    """``"0,1,2"`` or ``"start:stop:count"`` (count points, both ends included)."""
    text = text.strip()
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
            if not (math.isfinite(start) and math.isfinite(stop)) or count < 1:
                raise ValueError
            if count > MAX_SAMPLES:
                raise OverflowError
            if count == 1:
                return [start]
            step = (stop - start) / (count - 1)
            return [start + k * step for k in range(count)]
        values = [float(v) for v in text.split(",")]
    except OverflowError:
        raise InvalidRequest(f"at most {MAX_SAMPLES} sample times", errors=[
            {"path": "query.t", "message": f"at most {MAX_SAMPLES} sample times"}]) from None
    except ValueError:
        raise InvalidRequest("t must be a comma-separated list of times or start:stop:count", errors=[
            {"path": "query.t", "message": "expected '0,0.5,1' or 'start:stop:count' (count >= 1)"}]) from None
    if len(values) > MAX_SAMPLES or not all(math.isfinite(v) for v in values):
        raise InvalidRequest("t must hold at most 100000 finite times", errors=[
            {"path": "query.t", "message": f"at most {MAX_SAMPLES} finite times"}])
    return values


def samples(document: str, times: list[float], phase: str | None = None,
            max_values: int | None = None) -> dict[str, Any]:
    """States and controls at ``times``; at most ``max_values`` numbers (times x states and
    controls), else 422 at ``query.t`` with the limit (checked before anything is sampled)."""
    sol = Solution.model_validate_json(document)
    if phase is not None and phase not in [p.name for p in sol.phases]:
        raise InvalidRequest(f"the solution has no phase '{phase}'", errors=[
            {"path": "query.phase", "message": f"no phase '{phase}' (phases: {[p.name for p in sol.phases]})"}])
    if not sol.phases:
        raise InvalidRequest("the solution has no trajectory to sample",
                             errors=[{"path": "query.t", "message": "no phases in this solution"}])
    if max_values is not None:
        phases = [p for p in sol.phases if phase is None or p.name == phase]
        columns = len({n for p in phases for n in p.states} | {f"u:{n}" for p in phases for n in p.controls})
        values = len(times) * max(1, columns)
        if values > max_values:
            fits = max(1, max_values // max(1, columns))
            message = (f"{len(times)} times x {columns} states and controls = {values} values, more than the "
                       f"{max_values} one request may ask for (max_sample_values): at most {fits} times here")
            raise InvalidRequest(message, errors=[{"path": "query.t", "message": message}])
    return finite(sol.sample(times, phase))


def samples_body(document: str, times: list[float], phase: str | None, max_values: int | None,
                 format: str) -> tuple[str, str]:
    """The samples as the response's text and media type (JSON as the Samples schema, or CSV): one
    call, for the check processes (service.checks), so the sampling's CPU stays out of the API."""
    data = samples(document, times, phase, max_values=max_values)
    if format == "csv":
        return samples_csv(data), "text/csv; charset=utf-8"
    return json.dumps(data, separators=(",", ":"), allow_nan=False), "application/json"


def cell(v: Any) -> str:
    """A value in a CSV table: floats as repr (all digits), nothing for None or a non-finite one."""
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


ROWS_PER_CHUNK = 500


#: ``layout`` of :func:`solution_csv`: one tidy table (the default), or a table per phase.
LAYOUTS = ("table", "blocks")


def solution_csv(document: str, phase: str | None = None, layout: str = "table") -> str:
    """The solution's nodes as CSV: by default one tidy table (``phase``, ``time``, then every
    state, control and costate ``lambda_NAME`` of any phase; one header, one row per node, a cell
    empty where its phase has no such column), which a spreadsheet or ``pandas.read_csv`` reads as
    it is.  ``layout="blocks"``: one table per phase, each after a ``# phase: NAME`` line,
    separated by a blank line (the older form)."""
    return "".join(solution_csv_chunks(document, phase, layout))


def solution_csv_chunks(document: str, phase: str | None = None, layout: str = "table") -> Iterator[str]:
    """:func:`solution_csv` a few hundred rows at a time (for a streamed response).  An unknown
    phase raises before the first chunk."""
    doc = json.loads(document)
    phases = [p for p in doc.get("phases", []) if phase is None or p.get("name") == phase]
    if phase is not None and not phases:
        raise InvalidRequest(f"the solution has no phase '{phase}'",
                             errors=[{"path": "query.phase", "message": f"no phase '{phase}'"}])
    if layout not in LAYOUTS:
        raise InvalidRequest(f"layout is one of {', '.join(LAYOUTS)}",
                             errors=[{"path": "query.layout", "message": f"one of {', '.join(LAYOUTS)}"}])
    return _blocks(phases) if layout == "blocks" else _table(phases)


def _columns(ph: Mapping[str, Any]) -> list[tuple[str, list[Any]]]:
    """A phase's columns after ``time``: its states, controls and costates (``lambda_NAME``)."""
    cols: list[tuple[str, list[Any]]] = []
    for group, prefix in (("states", ""), ("controls", ""), ("costates", "lambda_")):
        for name, values in (ph.get(group) or {}).items():
            cols.append((f"{prefix}{name}", values))
    return cols


def _table(phases: list[Mapping[str, Any]]) -> Iterator[str]:
    names: list[str] = []
    for ph in phases:
        names += [c for c, _ in _columns(ph) if c not in names]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["phase", "time", *names])
    rows = 0
    for ph in phases:
        time = ph.get("time", [])
        cols = dict(_columns(ph))
        for i in range(len(time)):
            w.writerow([ph.get("name"), cell(time[i]),
                        *(cell(cols[c][i]) if c in cols and i < len(cols[c]) else "" for c in names)])
            rows += 1
            if rows % ROWS_PER_CHUNK == 0:
                yield _take(out)
    yield _take(out)


def _blocks(phases: list[Mapping[str, Any]]) -> Iterator[str]:
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    for k, ph in enumerate(phases):
        if k:
            out.write("\n")
        out.write(f"# phase: {ph.get('name')}\n")
        cols: list[tuple[str, list[Any]]] = [("time", ph.get("time", [])), *_columns(ph)]
        w.writerow([c for c, _ in cols])
        for i in range(len(ph.get("time", []))):
            w.writerow([cell(vals[i]) if i < len(vals) else "" for _, vals in cols])
            if i % ROWS_PER_CHUNK == ROWS_PER_CHUNK - 1:
                yield _take(out)
    yield _take(out)


def samples_csv(s: Mapping[str, Any]) -> str:
    return "".join(samples_csv_chunks(s))


def samples_csv_chunks(s: Mapping[str, Any]) -> Iterator[str]:
    """The samples as one CSV table (time, phase, states, controls), a few hundred rows at a time."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    names_s, names_c = list(s["states"]), list(s["controls"])
    w.writerow(["time", "phase", *names_s, *names_c])
    for i, t in enumerate(s["time"]):
        w.writerow([cell(t), s["phase"][i], *(cell(s["states"][n][i]) for n in names_s),
                    *(cell(s["controls"][n][i]) for n in names_c)])
        if i % ROWS_PER_CHUNK == ROWS_PER_CHUNK - 1:
            yield _take(out)
    yield _take(out)


def _take(out: io.StringIO) -> str:
    text = out.getvalue()
    out.seek(0)
    out.truncate()
    return text
