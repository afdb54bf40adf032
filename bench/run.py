"""Issue 3's speed targets, measured side by side in one run: ``python bench/run.py [--quick]``.

Every tool runs in a subprocess per measurement batch (``bench/peers/*.py``), so imports
and caches never leak from one tool or batch into another; inside a batch each case is
cold (costate: ``solvers.cache.clear()``; the peers build everything anew) after one
untimed warm-up case.  Repetitions are interleaved (rep 1 of every tool, then rep 2, with
the tool order rotated), and figures are medians with their min-max range; ratios are
taken within a repetition (tools measured minutes apart on the same loaded machine) and
then their median and range are reported.

Sections:
  (a) fixed grids, build + solve: costate, the hand-written CasADi baseline, rockit, pycollo
  (b) mesh refinement: costate's hp refinement vs pycollo's, F-8 relaxed and Goddard
  (c) the bunt base case refined to mesh tolerance 1e-5, cold
  (d) a second solve of the same structure with other parameters (warm-started from the first, and cold) vs the first

Writes the ``## Solver`` section of BENCHMARKS.md (the rest of the file is left as it is)
and prints the same markdown.  Benchmarks measure; tests assert correctness.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PEERS = HERE / "peers"
sys.path.insert(0, str(PEERS))
import protocol  # noqa: E402
from sections import write_section  # noqa: E402

F8_X0 = 0.46600291028248597
STD = [("brachistochrone", 10), ("goddard", 50), ("f8", 50)]
LARGE = [("brachistochrone", 100), ("goddard", 200), ("f8", 200)]
WARMUP = {"problem": "brachistochrone", "K": 4}
TOOLS = ["baseline", "costate", "rockit", "pycollo"]
SCRIPTS = {"baseline": "casadi_lgr.py", "costate": "costate_peer.py", "rockit": "rockit_peer.py",
           "pycollo": "pycollo_peer.py"}
REFINE = ["f8", "goddard"]
SECOND = [("bunt", "W 0.5 -> 0.75", [{"W": 0.5}, {"W": 0.75}]),
          ("bunt", "W 0.5 -> 0.55", [{"W": 0.5}, {"W": 0.55}]),
          ("f8", "x1(0) 26.7 deg -> 0.4655 (relaxed)", [{"x1_0": F8_X0}, {"x1_0": 0.4655}]),
          ("goddard-param", "Tc 3.5 -> 3.4", [{"Tc": 3.5}, {"Tc": 3.4}])]
BATCH_TIMEOUT = 900.0
#: where costate's problems/ and solvers/ are imported from (see --tree)
COSTATE_ROOT = ROOT


def snapshot(rev: str) -> tuple[Path, str]:
    """problems/ and solvers/ of a commit, extracted under /tmp, so edits to the work tree during a
    run (the machine is shared) cannot change the code being measured between repetitions."""
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev], capture_output=True,
                            text=True, check=True).stdout.strip()
    dest = Path(f"/tmp/costate-bench-{commit}")
    if not (dest / "solvers").exists():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", commit, "problems", "solvers"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest, commit


# --------------------------------------------------------------------------- running
def pycollo_python() -> str | None:
    py = os.environ.get("PYCOLLO_PYTHON", "/tmp/pycollo-venv/bin/python")
    return py if Path(py).exists() else None


def python_for(tool: str) -> str | None:
    return pycollo_python() if tool == "pycollo" else sys.executable


def run_batch(tool: str, cases: list[dict[str, Any]], log: list[str]) -> list[dict[str, Any]]:
    """One subprocess: warm-up, then the cases; a failed process yields error results."""
    py = python_for(tool)
    if py is None:
        return [{"case": c, "error": "pycollo venv missing: run bash bench/setup_pycollo.sh "
                 "(or set PYCOLLO_PYTHON)"} for c in cases]
    arg = json.dumps({"warmup": WARMUP, "cases": cases})
    env = dict(os.environ, COSTATE_ROOT=str(COSTATE_ROOT))
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([py, str(PEERS / SCRIPTS[tool]), arg], capture_output=True, text=True,
                              timeout=BATCH_TIMEOUT, env=env, cwd=str(ROOT))
        out, err, rc = proc.stdout, proc.stderr, proc.returncode
    except subprocess.TimeoutExpired as e:
        out = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        err, rc = f"timeout after {BATCH_TIMEOUT:.0f} s", -1
    results = protocol.parse(out)
    done = {json.dumps(r["case"], sort_keys=True) for r in results}
    for c in cases:
        if json.dumps(c, sort_keys=True) not in done:
            results.append({"case": c, "error": f"exit {rc}: {err.strip().splitlines()[-1] if err.strip() else ''}"})
    log.append(f"{tool}: {len(cases)} case(s) in {time.perf_counter() - t0:.1f} s, exit {rc}")
    print(f"  {log[-1]}", file=sys.stderr, flush=True)
    return results


def key(case: dict[str, Any]) -> str:
    return json.dumps(case, sort_keys=True)


# --------------------------------------------------------------------------- statistics
def med(xs: list[float]) -> float | None:
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def fmt_s(xs: list[float], digits: int = 3) -> str:
    xs = [x for x in xs if x is not None]
    if not xs:
        return "-"
    m = statistics.median(xs)
    if len(xs) == 1:
        return _g(m, digits)
    return f"{_g(m, digits)} ({_g(min(xs), digits)}-{_g(max(xs), digits)})"


def _g(x: float, digits: int = 3) -> str:
    return f"{x:.0f}" if abs(x) >= 10 ** digits else f"{x:.{digits}g}"


def fmt_ratio(xs: list[float]) -> str:
    xs = [x for x in xs if x is not None]
    if not xs:
        return "-"
    m = statistics.median(xs)
    return f"{m:.2f}" if len(xs) == 1 else f"{m:.2f} ({min(xs):.2f}-{max(xs):.2f})"


def walls(results: list[list[dict[str, Any]]], field: str = "wall") -> list[float | None]:
    return [r.get(field) if "error" not in r else None for r in results]


# --------------------------------------------------------------------------- machine
def machine() -> dict[str, str]:
    def sh(cmd: str) -> str:
        try:
            return subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=60).stdout.strip()
        except Exception:
            return ""

    model = re.sub(r"^Model name:\s*", "", sh("lscpu | grep 'Model name'"))
    mem_kb = re.search(r"MemTotal:\s*(\d+)", Path("/proc/meminfo").read_text())
    info = {
        "cpu": model or platform.processor(),
        "cores": sh("nproc"),
        "ram": f"{int(mem_kb.group(1)) / 2**20:.1f} GiB" if mem_kb else "?",
        "os": sh(". /etc/os-release && echo $PRETTY_NAME") or platform.platform(),
        "python": platform.python_version(),
        "date": dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        "commit": sh(f"git -C {shlex.quote(str(ROOT))} rev-parse --short HEAD"),
        "load": sh("cut -d' ' -f1-3 /proc/loadavg"),
    }
    probe = ("import casadi, io, os, sys, tempfile\n"
             "x = casadi.SX.sym('x'); s = casadi.nlpsol('s', 'ipopt', {'x': x, 'f': x**2},"
             " {'ipopt': {'print_level': 5, 'max_iter': 1}, 'print_time': False})\n"
             "s(x0=1)\n")
    ipopt = sh(f"{shlex.quote(sys.executable)} -c {shlex.quote(probe)} 2>&1 | grep -o 'Ipopt version [0-9.]*'")
    info["casadi"] = sh(f"{shlex.quote(sys.executable)} -c 'import casadi; print(casadi.__version__)'")
    info["ipopt"] = (ipopt.split()[-1] if ipopt else "?") + " (MUMPS)"
    info["rockit"] = sh(f"{shlex.quote(sys.executable)} -c "
                        "'from importlib.metadata import version; print(version(\"rockit-meco\"))'") or "missing"
    py = pycollo_python()
    info["pycollo"] = (sh(f"{shlex.quote(py)} -c 'from importlib.metadata import version as v; import sys; "
                          "print(v(\"pycollo\"), \"in a venv: python\", sys.version.split()[0], "
                          "\"casadi\", v(\"casadi\"), \"numpy\", v(\"numpy\"), \"sympy\", v(\"sympy\"), "
                          "\"numba\", v(\"numba\"))'") if py else "") or "missing"
    return info


# --------------------------------------------------------------------------- the run
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="standard grids only, 2 repetitions, Goddard only in (b) and (d): for development")
    ap.add_argument("--reps", type=int, help="repetitions (default 5, --quick 2)")
    ap.add_argument("--output", default=str(ROOT / "BENCHMARKS.md"), help="file whose '## Solver' section is written")
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument("--json", help="also dump every raw result to this file")
    ap.add_argument("--from-json", metavar="FILE",
                    help="measure nothing: render the report of an earlier run's --json dump")
    ap.add_argument("--tree", default="HEAD",
                    help="commit whose problems/ and solvers/ are measured (extracted to /tmp), or 'worktree' "
                         "for the files as they are now (default HEAD)")
    args = ap.parse_args()
    if args.from_json:
        d = json.loads(Path(args.from_json).read_text())
        args.quick, args.reps, args.tree = d["quick"], d["reps_arg"], d.get("tree", "HEAD")
    global COSTATE_ROOT
    if args.from_json:
        code = None
    elif args.tree == "worktree":
        COSTATE_ROOT, code = ROOT, "the work tree"
    else:
        COSTATE_ROOT, commit = snapshot(args.tree)
        code = f"commit {commit}"
    reps = args.reps or (2 if args.quick else 5)
    grids = STD if args.quick else STD + LARGE
    refine = ["goddard"] if args.quick else REFINE
    second = [s for s in SECOND if s[0] == "goddard-param"] if args.quick else SECOND
    command = "python bench/run.py" + (" --quick" if args.quick else "") + (f" --reps {args.reps}" if args.reps else "") \
        + (f" --tree {args.tree}" if args.tree != "HEAD" else "")

    fixed_cases = [{"problem": p, "K": K} for p, K in grids]
    refine_cases = [{"problem": p, "refine": True} for p in refine]
    bunt_case = {"problem": "bunt", "refine": True, "options": {"mesh.tolerance": 1e-5}}
    second_cases = [{"problem": p, "second": ps} for p, _, ps in second]

    if args.from_json:
        info, raw, elapsed = d["machine"], d["raw"], d["elapsed"]
    else:
        info = machine()
        info["code"] = code
        raw, elapsed = measure(info, reps, fixed_cases, refine_cases, bunt_case, second_cases, args.quick)
        if args.json:
            Path(args.json).write_text(json.dumps({"machine": info, "raw": raw, "elapsed": elapsed, "reps": reps,
                                                   "reps_arg": args.reps, "quick": args.quick, "tree": args.tree,
                                                   "command": command}, indent=1, default=float))
    md = report(raw, info, reps, command, elapsed, fixed_cases, refine_cases, bunt_case, second_cases, second)
    print(md)
    if not args.no_write:
        write_section(Path(args.output), md)
        print(f"wrote the '## Solver' section of {args.output}", file=sys.stderr)
    return 0


def measure(info, reps, fixed_cases, refine_cases, bunt_case, second_cases, quick):
    """Every batch of every repetition; returns raw[section][tool][case key] -> results, seconds."""
    print(f"bench: {reps} repetition(s) on {info['cpu']}, load {info['load']}", file=sys.stderr)
    raw: dict[str, dict[str, dict[str, list[dict[str, Any]]]]] = {}
    log: list[str] = []

    def record(section: str, tool: str, results: list[dict[str, Any]]) -> None:
        for r in results:
            raw.setdefault(section, {}).setdefault(tool, {}).setdefault(key(r["case"]), []).append(r)

    t_run = time.perf_counter()
    for rep in range(reps):
        print(f"repetition {rep + 1}/{reps}", file=sys.stderr, flush=True)
        order = TOOLS[rep % len(TOOLS):] + TOOLS[:rep % len(TOOLS)]
        for tool in order:
            record("fixed", tool, run_batch(tool, fixed_cases, log))
        for tool in (["costate", "pycollo"] if rep % 2 == 0 else ["pycollo", "costate"]):
            record("refine", tool, run_batch(tool, refine_cases, log))
        record("bunt", "costate", run_batch("costate", [bunt_case], log))
        record("second", "costate", run_batch("costate", second_cases, log))
    elapsed = time.perf_counter() - t_run
    info["load_end"] = " ".join(Path("/proc/loadavg").read_text().split()[:3])
    return raw, elapsed


# --------------------------------------------------------------------------- the report
NAMES = {"brachistochrone": "brachistochrone", "goddard": "Goddard", "f8": "F-8 relaxed", "bunt": "bunt",
         "goddard-param": "Goddard (Tc a parameter)"}


def report(raw, info, reps, command, elapsed, fixed_cases, refine_cases, bunt_case, second_cases, second) -> str:
    L: list[str] = []
    L.append("## Solver")
    L.append("")
    L.append(f"Measured by `{command}` in one run ({elapsed / 60:.1f} min), {reps} interleaved repetitions; "
             "each figure is the median with the min-max range over the repetitions in brackets; each ratio is "
             "taken within a repetition, then its median and range are given. The machine is shared "
             "(2 cores, other engineers' tests running): compare ratios, not absolute seconds.")
    L.append("")
    L.append(f"- machine: {info['cpu']}, {info['cores']} cores, {info['ram']} RAM, {info['os']}")
    L.append(f"- Python {info['python']}, casadi {info['casadi']}, IPOPT {info['ipopt']}, rockit-meco "
             f"{info['rockit']}, pycollo {info['pycollo']}")
    L.append(f"- date {info['date']}, costate's problems/ and solvers/ of {info['code']} (HEAD {info['commit']}), load average {info['load']} at the start, "
             f"{info.get('load_end', '?')} at the end")
    L.append("")

    L += summary(raw, fixed_cases, refine_cases, bunt_case, second_cases, second)

    # (a)
    fx = raw.get("fixed", {})
    L.append("### (a) Fixed grids: build + solve")
    L.append("")
    L.append("K intervals x 3 LGR points, IPOPT/MUMPS tol 1e-8, the library's guess. **baseline**: "
             "`bench/peers/casadi_lgr.py`, hand-written CasADi (one interval an SX Function, `map` over the "
             "intervals, MX NLP), the same NLP as costate's (same variables, scaling, guess and IPOPT options). "
             "**costate total**: the wall time of the `solve` call (it includes verification: re-simulation "
             "and between-node checks); **costate NLP**: `timing.build + timing.nlp` of the same call. "
             "Target (issue 3): costate within 1.5x of the baseline, rockit and pycollo at least 5x slower "
             "than costate.")
    L.append("")
    L.append("| problem | grid | baseline [s] | costate total [s] | costate NLP [s] | rockit [s] | pycollo [s] "
             "| costate total / baseline | costate NLP / baseline | rockit / costate | pycollo / costate |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|")
    obj_rows = []
    for c in fixed_cases:
        k = key(c)
        b = fx.get("baseline", {}).get(k, [])
        co = fx.get("costate", {}).get(k, [])
        rk = fx.get("rockit", {}).get(k, [])
        pc = fx.get("pycollo", {}).get(k, [])
        bw, cw, cn = walls(b), walls(co), walls(co, "nlp_only")
        rw, pw = walls(rk), walls(pc)
        L.append(f"| {NAMES[c['problem']]} | {c['K']}x3 | {fmt_s(bw)} | {fmt_s(cw)} | {fmt_s(cn)} | "
                 f"{fmt_s(rw) if rk else '-'} | {fmt_s(pw) if pc else '-'} | {fmt_ratio(_ratios(cw, bw))} | "
                 f"{fmt_ratio(_ratios(cn, bw))} | {fmt_ratio(_ratios(rw, cw))} | {fmt_ratio(_ratios(pw, cw))} |")
        obj_rows.append((c, b, co, rk, pc))
    L.append("")
    L.append("Objectives on the same grid (first repetition), and what the time of costate's call is made of "
             "(medians of `Solution.timing`):")
    L.append("")
    L.append("| problem | grid | baseline | costate - baseline | rockit - baseline | pycollo - baseline | "
             "IPOPT iterations (baseline / costate) | costate build / nlp / mesh / verification [s] |")
    L.append("|---|---|---|---|---|---|---|---|")
    for c, b, co, rk, pc in obj_rows:
        ob = _first(b, "objective")
        tm = [r.get("timing", {}) for r in co if "error" not in r]
        parts = " / ".join(_g(med([t.get(p) for t in tm]) or 0.0) for p in ("build", "nlp", "mesh", "verification"))
        L.append(f"| {NAMES[c['problem']]} | {c['K']}x3 | {_obj(ob)} | {_diff(_first(co, 'objective'), ob)} | "
                 f"{_diff(_first(rk, 'objective'), ob)} | {_diff(_first(pc, 'objective'), ob)} | "
                 f"{_first(b, 'iterations')} / {_iters(_first(co, 'iterations'))} | {parts} |")
    L.append("")
    L.append("rockit (DirectCollocation, Radau, degree 3, same grid, guess, scales and IPOPT options) has one "
             "control value per interval where LGR has one per collocation point, so its NLP and its objective "
             "differ in the digits that the grid decides; pycollo (Radau, 4 nodes per section = 3 collocation "
             "points) solves the same LGR NLP with its own scaling and its own IPOPT options, and computes its "
             "mesh error after the solve.")
    L.append("")
    errors = _errors(fx)
    if errors:
        L.append("Failures: " + "; ".join(errors))
        L.append("")

    # (b)
    rf = raw.get("refine", {})
    L.append("### (b) Mesh refinement: costate vs pycollo")
    L.append("")
    L.append("costate: its default hp refinement (first mesh 10x4, mesh tolerance 1e-6, at most 12 refinements; "
             "F-8 is the continuous relaxation |u| <= 0.05236 through `solve_collocation`). pycollo: its own "
             "refinement from 10 sections of 5 nodes (the same first mesh), mesh tolerance 1e-6, 13 mesh "
             "iterations (1 + 12). **pycollo to costate's J**: pycollo's time until its objective first came "
             "within 1e-6 (relative) of costate's final one, from its per-iteration history. Target: pycollo "
             "at least 10x slower.")
    L.append("")
    L.append("| problem | costate [s] | costate J | costate mesh (points, max error, stop) | pycollo [s] | pycollo J "
             "| pycollo mesh (intervals, max error, tolerance met) | pycollo to costate's J [s] | pycollo / costate "
             "| pycollo to costate's J / costate |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for c in refine_cases:
        k = key(c)
        co = rf.get("costate", {}).get(k, [])
        pc = rf.get("pycollo", {}).get(k, [])
        cw, pw = walls(co), walls(pc)
        cJ = _first(co, "objective")
        reach = [_reach(r, cJ) for r in pc]
        L.append(f"| {NAMES[c['problem']]} | {fmt_s(cw)} | {_obj(cJ)} | {_first(co, 'points')} points, "
                 f"{_e(_first(co, 'max_error'))}, {_first(co, 'message')} | {fmt_s(pw)} | {_obj(_first(pc, 'objective'))} | "
                 f"{_first(pc, 'intervals')} sections, {_e(_first(pc, 'max_error'))}, "
                 f"{_first(pc, 'mesh_tolerance_met')} | {fmt_s(reach)} | {fmt_ratio(_ratios(pw, cw))} | "
                 f"{fmt_ratio(_ratios(reach, cw))} |")
    L.append("")
    errors = _errors(rf)
    if errors:
        L.append("Failures: " + "; ".join(errors))
        L.append("")

    # (c)
    bu = raw.get("bunt", {}).get("costate", {}).get(key(bunt_case), [])
    L.append("### (c) Bunt base case, refined to mesh tolerance 1e-5, cold")
    L.append("")
    L.append("`solve(library.get('bunt'))` (W = 0.5, mesh tolerance 1e-5, the library's default guess) after "
             "`solvers.cache.clear()`, in a fresh process per repetition. Target: under 3 s.")
    L.append("")
    L.append("| wall [s] | build [s] | nlp [s] | mesh [s] | verification [s] | J | mesh iterations | IPOPT iterations | status |")
    L.append("|---|---|---|---|---|---|---|---|---|")
    ok = [r for r in bu if "error" not in r]
    tm = [r.get("timing", {}) for r in ok]
    L.append(f"| {fmt_s(walls(bu))} | " + " | ".join(fmt_s([t.get(p) for t in tm]) for p in
                                                    ("build", "nlp", "mesh", "verification"))
             + f" | {_obj(_first(bu, 'objective'))} | {_first(bu, 'mesh_iterations')} | "
               f"{_iters(_first(bu, 'iterations'))} | {_first(bu, 'status')}: {_first(bu, 'message')} |")
    L.append("")
    if any("error" in r for r in bu):
        L.append("Failures: " + "; ".join(r["error"] for r in bu if "error" in r))
        L.append("")

    # (d)
    sd = raw.get("second", {}).get("costate", {})
    L.append("### (d) Second solve of the same structure with other parameters")
    L.append("")
    L.append("In one process: `cache.clear()`, a first solve, then a second with a changed parameter "
             "**warm-started from the first** (`warm_start=` the first's solution: IPOPT starts from its NLP "
             "point, primal and dual, on its final mesh; the built NLPs are reused). For comparison, the "
             "second **cold** (no warm start: only the built NLPs are reused), measured after "
             "`cache.clear()` and an untimed first solve again. Default options (hp refinement); F-8 as its "
             "continuous relaxation; Goddard with its thrust constant Tc turned into a parameter (the library "
             "spec has none). Target: the second at least 5x faster than the first.")
    L.append("")
    L.append("| problem | change | first [s] | second, warm [s] | first / second (warm) | second, cold [s] | "
             "first / second (cold) | J first, warm second, cold second | warm second: mesh iterations, "
             "IPOPT iterations | warm second: build / nlp / mesh / verification [s] |")
    L.append("|---|---|---|---|---|---|---|---|---|---|")
    for (p, label, ps), c in zip(second, second_cases):
        rs = sd.get(key(c), [])
        ok = [r for r in rs if "error" not in r]
        w1 = [r["first"]["wall"] for r in ok]
        w2 = [r["wall"] for r in ok]
        wc = [r.get("cold", {}).get("wall") for r in ok]
        tm = [r.get("timing", {}) for r in ok]
        parts = " / ".join(_g(med([t.get(q) for t in tm]) or 0.0) for q in ("build", "nlp", "mesh", "verification"))
        j1 = ok[0]["first"].get("objective") if ok else None
        j2 = ok[0].get("objective") if ok else None
        jc = ok[0].get("cold", {}).get("objective") if ok else None
        its = f"{ok[0].get('mesh_iterations')}, {_iters(ok[0].get('iterations'))}" if ok else ""
        L.append(f"| {NAMES[p]} | {label} | {fmt_s(w1)} | {fmt_s(w2)} | {fmt_ratio(_ratios(w1, w2))} | "
                 f"{fmt_s([w for w in wc if w is not None])} | {fmt_ratio(_ratios(w1, wc))} | "
                 f"{_obj(j1)}, {_obj(j2)}, {_obj(jc)} | {its} | {parts} |")
        for r in rs:
            if "error" in r:
                L.append(f"| {NAMES[p]} | failed | {r['error']} | | | | | | | |")
    L.append("")
    L.append("### How the peers were set up")
    L.append("")
    L.append("- rockit-meco 0.6.7 (`pip install -e '.[bench]'`) in costate's environment. Its numeric-matrix "
             "initial guess is broken in `DirectCollocation.set_initial` (NameError `kron`, then `DM` has no "
             "`.value`), so the guess is the same straight line written as an expression in `ocp.t`; rockit "
             "then spends most of its time evaluating it at every collocation point (2/3 of a Goddard 50x3 "
             "run in cProfile): that is part of its figure.")
    L.append("- pycollo 0.1.6 in its own venv (`bash bench/setup_pycollo.sh`: pycollo, pyproprop 0.4.10, numba "
             "0.68.1 with the same casadi 3.8.2, numpy 2.4.6, sympy 1.14.0 as costate; no older pins were "
             "needed), called as a subprocess; its IPOPT prints at its default level (pycollo has no setting "
             "for it).")
    L.append("- Each tool runs in its own subprocess per batch with one untimed warm-up case "
             "(brachistochrone 4x3), so import and first-call costs are in no figure; costate clears "
             "`solvers.cache` before every case.")
    L.append("")
    return "\n".join(L) + "\n"


def summary(raw, fixed_cases, refine_cases, bunt_case, second_cases, second) -> list[str]:
    """Issue 3's targets against the medians of the per-repetition ratios (worst case over problems)."""
    fx, rf = raw.get("fixed", {}), raw.get("refine", {})

    def per_case(section, num_tool, den_tool, cases, num_field="wall", den_field="wall"):
        out = []
        for c in cases:
            k = key(c)
            r = _ratios(walls(section.get(num_tool, {}).get(k, []), num_field),
                        walls(section.get(den_tool, {}).get(k, []), den_field))
            m = med(r)
            out.append((NAMES[c["problem"]] + (f" {c['K']}x3" if "K" in c else ""), m))
        return out

    def worst(pairs, high_is_bad):
        vals = [(n, v) for n, v in pairs if v is not None]
        if not vals:
            return "not measured", None
        n, v = max(vals, key=lambda t: t[1]) if high_is_bad else min(vals, key=lambda t: t[1])
        return f"{v:.2f} ({n})", v

    rows = []
    txt, v = worst(per_case(fx, "costate", "baseline", fixed_cases), True)
    rows.append(("fixed grids: costate total / baseline", "<= 1.5", txt, v is not None and v <= 1.5))
    txt, v = worst(per_case(fx, "costate", "baseline", fixed_cases, "nlp_only"), True)
    rows.append(("fixed grids: costate NLP (build + nlp) / baseline", "<= 1.5", txt, v is not None and v <= 1.5))
    for tool in ("rockit", "pycollo"):
        txt, v = worst(per_case(fx, tool, "costate", fixed_cases), False)
        rows.append((f"fixed grids: {tool} / costate total", ">= 5", txt, v is not None and v >= 5))
    for tool in ("rockit", "pycollo"):
        txt, v = worst(per_case(fx, tool, "costate", fixed_cases, "wall", "nlp_only"), False)
        rows.append((f"(for information) fixed grids: {tool} / costate NLP, i.e. without costate's "
                     "verification", ">= 5", txt, None if v is None else v >= 5))
    txt, v = worst(per_case(rf, "pycollo", "costate", refine_cases), False)
    rows.append(("refinement: pycollo / costate", ">= 10", txt, v is not None and v >= 10))
    bu = walls(raw.get("bunt", {}).get("costate", {}).get(key(bunt_case), []))
    m = med(bu)
    rows.append(("bunt refined to 1e-5, cold", "< 3 s", "not measured" if m is None else f"{m:.2f} s", m is not None and m < 3))
    sd = raw.get("second", {}).get("costate", {})
    pairs = []
    for (p, label, _), c in zip(second, second_cases):
        ok = [r for r in sd.get(key(c), []) if "error" not in r]
        name = NAMES[p] if sum(q == p for q, _, _ in second) == 1 else f"{NAMES[p]} {label}"
        pairs.append((name, med(_ratios([r["first"]["wall"] for r in ok], [r["wall"] for r in ok]))))
    txt, v = worst(pairs, False)
    rows.append(("second solve: first / second (warm-started from the first)", ">= 5", txt, v is not None and v >= 5))
    L = ["### Against issue 3's targets", "", "Worst case over the problems of each row (median of the "
         "per-repetition ratios); details below.", "", "| target | wanted | measured | met |", "|---|---|---|---|"]
    L += [f"| {a} | {b} | {c} | {'yes' if d else '**no**'} |" for a, b, c, d in rows]
    L.append("")
    return L


def _ratios(num: list[float | None], den: list[float | None]) -> list[float | None]:
    return [a / b if a is not None and b else None for a, b in zip(num, den)]


def _first(rs: list[dict[str, Any]], field: str) -> Any:
    for r in rs:
        if "error" not in r:
            return r.get(field)
    return None


def _obj(x: float | None) -> str:
    return "-" if x is None else f"{x:.7g}"


def _e(x: float | None) -> str:
    return "-" if x is None else f"{x:.1e}"


def _diff(a: float | None, b: float | None) -> str:
    if a is None or b is None:
        return "-"
    return f"{a - b:+.1e}"


def _iters(x: Any) -> str:
    if isinstance(x, list):
        return "+".join(str(i) for i in x)
    return str(x)


def _reach(r: dict[str, Any], target: float | None) -> float | None:
    if "error" in r or target is None:
        return None
    for h in r.get("history", []):
        if abs(h["objective"] - target) <= 1e-6 * max(1.0, abs(target)):
            return h["seconds"]
    return None


def _errors(section: dict[str, dict[str, list[dict[str, Any]]]]) -> list[str]:
    out = []
    for tool, cases in section.items():
        for k, rs in cases.items():
            errs = sorted({r["error"].splitlines()[0][:200] for r in rs if "error" in r})
            for e in errs:
                c = json.loads(k)
                out.append(f"{tool} on {NAMES.get(c['problem'], c['problem'])} {c.get('K', '')}: {e}")
    return out


if __name__ == "__main__":
    sys.exit(main())
