"""The robust search around a continuous solve (``options.search.strategy = robust``, the default).

A local NLP solver returns the optimum whose basin its start lies in, and for an optimal control
problem which basin that is depends on the guess and on the parameters: from the library's guess
the bunt at W = 0.75 lands in the short-cruise optimum of W = 0, 26 % above the published one.
So every continuous solve is a small search with a bounded budget:

1. **Screening.**  Starts are solved on the first mesh only.  They share that mesh's NLP (one
   structure, one mesh: built once), so a start costs its IPOPT iterations alone (the bunt's first
   mesh: 0.1-0.2 s, against 1.2-1.7 s for the whole solve).  The starts: the spec's guess, then the
   diversified starts of :mod:`.starts`.  A first round of a few is screened; the rest only when
   that round disagrees (or a continuation is at work), so the budget goes where the starts
   disagree.  A start whose iterate heads into an optimum already found is stopped there (the
   watching callback of :mod:`.transcription`).
2. **Refined candidates.**  Where the requested parameters are not the defaults, **continuation**:
   the default parameters' solution (solved once per spec and options in a process, cached), stepped
   to the requested values by warm-started solves as a sweep steps between neighbours, in this
   process (its progress reaches the caller) while the second round of starts is screened beside
   it (it is the longest start).  A caller's warm start (a sweep's
   neighbour, an earlier job) is refined too, and replaces the continuation (it is one already).
   Then the distinct first-mesh optima are refined (the whole hp mesh loop, warm from their
   first-mesh point, then verified) from the best down, while they are within REFINE_MARGIN of the
   best refined one (a coarse objective ranks optima only roughly) and fly another trajectory.
3. **The answer** is the best verified optimum.  Every distinct optimum met, and every start with
   the optimum it reached, is listed in the document's ``search`` block: whether the returned one was
   reached from more than one start says how much to trust "best".

The answer's own defects are then repaired where they can be (:mod:`.repairs`): a singular arc that
rings is re-solved with control regularization, and a control held on the bound of a periodic angle
is re-solved across that bound.
"""

from __future__ import annotations

import json
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from problems import radau
from problems.options import Options
from problems.solution import SearchOptimum, SearchReport, SearchStart, SingularArc, Solution, sample_phase
from problems.spec import Spec
from problems.environment import constant_environment, resolve_value

from . import cache, guess as guesses, parallel, ringing, sensitivity, verify
from .bounds import Bounds, numeric_bounds
from .collocation import FAR, _dual_infeasibility, initial_meshes, ipopt_options, nlp_state, solve_collocation
from .document import document
from .model import parameter_vector
from .packing import pack
from .scaling import default_scales
from .sensitivity import periodic_controls
from .starts import Start, diversified
from .transcription import NLPResult

Progress = Callable[[dict[str, Any]], None]

#: first-mesh optima whose objectives differ by less than this (relative) are one optimum
SAME_OBJECTIVE = 1e-6
#: a distinct optimum is refined while its first-mesh objective is within this (relative) of the best
#: refined objective (the bunt's first mesh is 2e-4 off its final objective)
REFINE_MARGIN = 0.02
#: at most this many first-mesh optima are refined
MAX_REFINED = 3
#: diversified starts in the first round (besides the guess)
FIRST_ROUND = 2
#: IPOPT iterations a start may take on the first mesh (from the spec's guess the library's take 11-50, the
#: bunt's diversified starts 18-90; an infeasible one ran to 367, an unbounded problem's would take
#: nlp.max_iterations each): one that needs more fails its screening
SCREEN_ITERATIONS = 200
#: continuation: the smallest step (a fraction of the way) before it gives up, and the most steps (each a solve)
MIN_STEP, MAX_STEPS = 1 / 8, 6
SOLVED = ("optimal", "acceptable")


@dataclass
class Screened:
    """A start solved on the first mesh."""

    name: str
    how: str
    res: NLPResult | None
    objective: float | None
    seconds: float
    optimum: int | None = None

    @property
    def solved(self) -> bool:
        return self.res is not None and (self.res.status in SOLVED or self.res.near_known is not None)

    def record(self) -> SearchStart:
        r = self.res
        return SearchStart(name=self.name, how=self.how, status="failed" if r is None else (
            "stopped" if r.near_known is not None else r.status), objective=self.objective,
            iterations=0 if r is None else r.iterations, seconds=self.seconds, optimum=self.optimum,
            stopped_early=r is not None and r.near_known is not None)


class FirstMesh:
    """The first mesh's NLP of a spec at the requested parameters, solved from many starts.

    Every start uses the same scale factors (those of the spec's guess), so the NLP points of
    different starts compare (the watching callback stops a start near one found before)."""

    def __init__(self, spec: Spec, parameters: dict[str, float], opts: Options, deadline: float):
        self.spec, self.opts, self.deadline = spec, opts, deadline
        self.model = cache.model(spec, "convexified")
        self.P, self.env = parameter_vector(spec, parameters)
        self.bounds = numeric_bounds(spec, self.model, self.env)
        self.meshes = initial_meshes(spec, opts)
        self.base = guesses.from_spec(spec, self.model, self.bounds, self.meshes)
        self.scales = default_scales(spec, self.model, self.bounds, self.base, self.P)
        self.tr = cache.transcription(self.model, [m.points for m in self.meshes], opts.nlp.control_regularization)
        self.sign = -1.0 if spec.objective.sense == "maximize" else 1.0
        #: (scaled point, scaled objective) of the optima found so far: a watched solve stops near one
        self.known: list[tuple[np.ndarray, float]] = []

    def _ipopt(self, start: str) -> dict[str, Any]:
        return {**ipopt_options(self.opts, start), "max_iter": min(self.opts.nlp.max_iterations, SCREEN_ITERATIONS)}

    def prepare(self) -> None:
        """Build the IPOPT instances most screenings use (cold, and from a point: a relaxed start's
        tightening), so that forked processes inherit them; the rarer ones are built on demand."""
        for start in ("cold", "dual"):
            self.tr.prepare(self._ipopt(start), watch=True)

    def solve(self, guess: list[guesses.PhaseGuess] | None = None, point: NLPResult | None = None,
              bounds: Bounds | None = None, watch: bool = True) -> NLPResult:
        """The first mesh solved from ``guess`` (or the spec's), or from ``point`` (the primal and dual
        values of another solve on this NLP), with ``bounds`` (default: the spec's); ``watch``: stopped
        heading into a known optimum."""
        tr = self.tr
        bounds = self.bounds if bounds is None else bounds
        w0, lbw, ubw, lbg, ubg = pack(tr, self.model, bounds, guess or self.base, self.scales)
        p = tr.parameters(self.P, self.meshes, self.scales)
        known = self.known if watch else []
        duals = None
        if point is not None:
            w0, duals = np.clip(point.w, lbw, ubw), (point.lam_w, point.lam_g)
            tr.prepare(self._ipopt("dual"), watch=True)
            if _dual_infeasibility(tr.solver, w0, *duals, p) > FAR:
                tr.prepare(self._ipopt("moved"), watch=True)
        else:
            tr.prepare(self._ipopt("cold"), watch=True)
        res = tr.solve(w0, lbw, ubw, lbg, ubg, p, self.scales.J, self.sign, self.deadline, duals=duals, known=known)
        if point is not None and res.status not in SOLVED and res.near_known is None:
            tr.prepare(self._ipopt("warm"), watch=True)  # the multipliers misled IPOPT: primal alone
            first = res
            res = tr.solve(w0, lbw, ubw, lbg, ubg, p, self.scales.J, self.sign, self.deadline, known=known)
            res.iterations += first.iterations
            res.seconds += first.seconds
        if not np.all(np.isfinite(res.w)):
            res.status = "failed"
        return res

    def objective(self, res: NLPResult) -> float | None:
        return float(self.sign * res.f * self.scales.J) if np.isfinite(res.f) else None

    def learn(self, res: NLPResult) -> None:
        self.known.append((res.w.copy(), float(res.f)))

    def document(self, res: NLPResult) -> Solution:
        """A first-mesh optimum as a solution with its NLP point: the warm start of its refinement."""
        sol = document(self.spec, self.model, self.tr, res, self.meshes, self.scales, self.P, self.env, self.bounds)
        sol.nlp = nlp_state(self.spec, "convexified", self.tr, res, self.meshes, self.scales)
        return sol


# ------------------------------------------------------------------ the starts
#: the default parameters' solutions, by spec and options: later solves of the spec in this process
#: continue from them (bounded: a long-lived process solves many specs)
_DEFAULT_SOLUTIONS: OrderedDict[str, Solution] = OrderedDict()
MAX_DEFAULT_SOLUTIONS = 8
#: the keys of the default solutions this process solved itself (not inherited from a fork server)
_SOLVED_HERE: set[str] = set()


def _remember_default(key: str, sol: Solution) -> None:
    _DEFAULT_SOLUTIONS.pop(key, None)
    _DEFAULT_SOLUTIONS[key] = sol
    while len(_DEFAULT_SOLUTIONS) > MAX_DEFAULT_SOLUTIONS:
        _SOLVED_HERE.discard(_DEFAULT_SOLUTIONS.popitem(last=False)[0])


def default_solution_recipes() -> list[dict[str, Any]]:
    """The default parameters' solutions this process solved (not those it inherited), as plain data
    that :func:`learn_default_solution` takes in another process: a fork server keeps them, so that
    a later job of the spec with other parameters continues from one instead of solving it again.
    Their keys hold the scope (tenant), the whole spec's hash and the options."""
    return [{"default_solution": {"key": k, "solution": _DEFAULT_SOLUTIONS[k].model_dump(mode="json")}}
            for k in _DEFAULT_SOLUTIONS if k in _SOLVED_HERE]


def learn_default_solution(recipe: dict[str, Any]) -> None:
    """Keep a default parameters' solution another process solved (:func:`default_solution_recipes`)."""
    entry = recipe["default_solution"]
    _remember_default(str(entry["key"]), Solution.model_validate(entry["solution"]))


def continuation(spec: Spec, parameters: dict[str, float], opts: Options, deadline: float,
                 progress: Progress | None = None) -> tuple[Solution | None, str]:
    """The default parameters' solution (solved once per spec and options in a process), continued to
    the requested parameters by warm-started solves, as a sweep continues between neighbours: all
    parameters together, linearly (one with ``choices`` is at its requested value from the start), a
    step that fails halved; (None, why) when there is nothing to continue from.  ``progress`` sees
    each solve's stage and mesh events (none in a forked process: nothing carries them out)."""
    defaults = constant_environment(spec)
    requested = {n: constant_environment(spec, parameters)[n] for n in spec.parameters}
    origin = {n: (requested[n] if spec.parameters[n].choices else defaults[n]) for n in spec.parameters}
    moving = [n for n in spec.parameters if origin[n] != requested[n]]
    if not moving:
        return None, "the requested parameters are the defaults"
    key = json.dumps([cache.scope(), cache.spec_hash(spec), origin, opts.model_dump(mode="json")], sort_keys=True,
                     default=str)
    # the solves' progress, without their documents: they are of other parameters than the job's
    progress = None if progress is None else _without_documents(progress)
    base = _DEFAULT_SOLUTIONS.get(key)
    if base is None:
        base = solve_collocation(spec, origin, opts, progress, None, deadline=deadline,
                                 stage="search: the default parameters")
        if not base.solved:
            return None, f"the default parameters did not solve ({base.status}: {base.message})"
        _remember_default(key, base)
        _SOLVED_HERE.add(key)
    done, step, steps, sol = 0.0, 1.0, 0, base
    while done < 1.0 and steps < MAX_STEPS and time.perf_counter() < deadline:
        s = min(1.0, done + step)
        values = {n: origin[n] + s * (requested[n] - origin[n]) for n in spec.parameters}
        r = solve_collocation(spec, values, opts, progress, sol, deadline=deadline,
                              stage=f"search: continuation, {s:.0%} of the way")
        steps += 1
        if r.solved:
            sol, done, step = r, s, min(1.0, 2 * step)
        else:
            step /= 2
            if step < MIN_STEP:
                return None, f"a step from the default parameters failed at {s:.3g} of the way ({r.message})"
    if done < 1.0:
        return None, "continuation ran out of steps or time"
    moved = ", ".join(f"{n} {origin[n]:g} -> {requested[n]:g}" for n in moving)
    return sol, f"from the default parameters' solution, {moved}, in {steps} step{'s' * (steps != 1)}"


def _without_documents(progress: Progress) -> Progress:
    return lambda event: progress({k: v for k, v in event.items() if k != "solution"})


def screen_start(fm: FirstMesh, start: Start | str) -> Screened:
    """One start on the first mesh: ``"guess"`` or a diversified :class:`Start`."""
    t0 = time.perf_counter()
    if start == "guess":
        res, name, how = fm.solve(), "guess", "the spec's guess"
    else:
        assert isinstance(start, Start)
        name, how = start.name, start.how
        if start.relaxed is not None:
            loose = fm.solve(guess=start.guess, bounds=start.relaxed, watch=False)
            res = fm.solve(point=loose) if loose.status in SOLVED else loose
        else:
            res = fm.solve(guess=start.guess)
    obj = None
    if res is not None and res.near_known is not None:  # stopped near a known optimum: its objective
        obj = float(fm.sign * fm.known[res.near_known][1] * fm.scales.J)
    elif res is not None and res.status in SOLVED:
        obj = fm.objective(res)
    return Screened(name, how, res, obj, time.perf_counter() - t0)


#: what a forked screening process needs (inherited through fork, never sent)
_CHILD: dict[str, Any] = {}


def _child_screen(k: int) -> Screened:
    return screen_start(_CHILD["fm"], _CHILD["starts"][k])


def _screen_round(fm: FirstMesh, starts: list[Start | str], processes: int) -> list[Screened]:
    """Screen ``starts`` on ``processes`` processes (forked: they inherit the built NLP)."""
    if processes <= 1 or len(starts) <= 1:
        return [_learned(fm, screen_start(fm, s)) for s in starts]
    _CHILD.update(fm=fm, starts=starts)
    try:
        out = list(parallel.ordered_map(_child_screen, range(len(starts)), processes))
    finally:
        _CHILD.clear()
    return [_learned(fm, sc) for sc in out]


class _LaterRound:
    """A round of starts screened in forked processes while this one refines (or, with one process,
    screened here when its results are asked for)."""

    def __init__(self, fm: FirstMesh, starts: list[Start | str], processes: int):
        self.fm, self.starts, self.done = fm, starts, False
        self.background: parallel.Background | None = None
        if processes > 1 and starts:
            _CHILD.update(fm=fm, starts=starts)
            try:
                self.background = parallel.Background(_child_screen, range(len(starts)), processes - 1)
            finally:
                _CHILD.clear()

    def results(self) -> list[Screened]:
        self.done = True
        if self.background is None:
            return _screen_round(self.fm, self.starts, 1)
        return [_learned(self.fm, sc) for sc in self.background.results()]

    def close(self) -> None:
        if self.background is not None:
            self.background.close()


def _learned(fm: FirstMesh, sc: Screened) -> Screened:
    """``sc``, its optimum learned by ``fm`` (later starts stop near it)."""
    if sc.solved and sc.res is not None and sc.res.near_known is None:
        fm.learn(sc.res)
    return sc


# ------------------------------------------------------------------ optima
@dataclass
class Optimum:
    """A distinct first-mesh optimum, and what became of it."""

    objective: float  # on the first mesh (a refined candidate's: its final objective)
    found_by: list[str]
    screened: Screened | None  # (None: a refined candidate, not a screened start)
    refined: Solution | None = None
    seconds: float = 0.0
    note: str = ""
    how: str = ""  # a refined candidate's start, in words
    #: the optimum (index; -1: the caller's warm start) whose refined trajectory this one's first mesh flies
    same_as: int | None = None
    #: what the singular-arc repair did, when the optimum rang (see :func:`singular_arc`)
    singular: SingularArc | None = None


def _cluster(screened: list[Screened], optima: list[Optimum]) -> None:
    """Assign each solved start to an optimum (a new one when its objective is new); a start stopped
    near a known optimum has that optimum's objective."""
    for sc in screened:
        if not sc.solved or sc.optimum is not None or sc.objective is None:
            continue
        stopped = sc.res is not None and sc.res.near_known is not None
        for k, o in enumerate(optima):
            if o.screened is not None and abs(o.objective - sc.objective) <= SAME_OBJECTIVE * max(1.0, abs(o.objective)):
                sc.optimum = k
                o.found_by.append(sc.name)
                break
        else:
            if stopped:  # (the optimum it stopped near is another process's, not yet clustered)
                continue
            sc.optimum = len(optima)
            optima.append(Optimum(sc.objective, [sc.name], sc))


def _better(spec: Spec, a: Solution, b: Solution | None) -> bool:
    """Whether ``a`` is a better answer than ``b``: solved beats unsolved; then the objective, an
    optimal one preferred where the objectives agree to the mesh tolerance."""
    if b is None or not b.solved:
        return a.solved or b is None
    if not a.solved or a.objective is None or b.objective is None:
        return False
    sign = 1.0 if spec.objective.sense == "minimize" else -1.0
    gain = sign * (b.objective - a.objective)
    tol = a.problem.options["mesh"]["tolerance"] if a.problem else 1e-6
    if abs(gain) <= tol * max(1.0, abs(b.objective)) and a.status != b.status:
        return a.status == "optimal"
    return gain > SAME_OBJECTIVE * max(1.0, abs(b.objective))


def _worse_by(spec: Spec, candidate: float, best: float) -> float:
    """How much worse (relative, > 0 when worse) a first-mesh objective is than the best refined one."""
    sign = 1.0 if spec.objective.sense == "minimize" else -1.0
    return sign * (candidate - best) / max(1.0, abs(best))


def _same_trajectory(a: Solution, b: Solution, tol: float = 0.05) -> bool:
    """Whether two solutions of one spec fly (nearly) the same trajectory: every phase's times and
    states at 41 points of its fraction within ``tol`` of each state's size (the larger of its range
    and its largest magnitude over both)."""
    if len(a.phases) != len(b.phases):
        return False
    s = np.linspace(0.0, 1.0, 41)
    for pa, pb in zip(a.phases, b.phases):
        span = max(abs(pa.tf - pa.t0), abs(pb.tf - pb.t0), 1e-12)
        if abs(pa.t0 - pb.t0) > tol * span or abs(pa.tf - pb.tf) > tol * span:
            return False
        xa, _ = sample_phase(pa, pa.t0 + s * (pa.tf - pa.t0))
        xb, _ = sample_phase(pb, pb.t0 + s * (pb.tf - pb.t0))
        for n in xa:
            both = np.concatenate([xa[n], xb[n]])
            size = max(float(np.ptp(both)), float(np.abs(both).max()), 1e-12)
            if float(np.max(np.abs(xa[n] - xb[n]))) > tol * size:
                return False
    return True


# ------------------------------------------------------------------ the search
def solve_robust(spec: Spec, parameters: dict[str, float], opts: Options, progress: Progress | None = None,
                 warm_start: Solution | None = None) -> Solution:
    """Solve ``spec`` by the robust search (see the module docstring)."""
    started = time.perf_counter()
    report = progress or (lambda e: None)
    deadline = started + opts.limits.wall_time
    stop_starting = started + opts.search.time_limit
    fm = FirstMesh(spec, parameters, opts, deadline)
    processes = parallel.processes(opts.search.parallel)
    notes: list[str] = []
    report({"kind": "stage", "stage": "search: screening", "mesh_max_iterations": opts.mesh.max_iterations})
    fm.prepare()  # (the IPOPT instances, built here once: forked processes inherit them)
    defaults = constant_environment(spec)
    # (a warm start, another solve's optimum, is a continuation already)
    continuing = warm_start is None and any(fm.env[n] != defaults[n] for n in spec.parameters)
    # The continuation, the longest start, runs in this process (its solves' progress reaches the
    # caller: a forked process's would not), the second round of starts beside it.
    later: _LaterRound | None = None
    screened: list[Screened] = []
    optima: list[Optimum] = []
    try:
        # 1. screening, in rounds
        pool: list[Start | str] = ["guess"] + diversified(spec, fm.model, fm.bounds, fm.base)
        pool = pool[:opts.search.max_starts]
        first = 1 + FIRST_ROUND
        screened = _screen_round(fm, pool[:first], processes)
        _cluster(screened, optima)
        if len(pool) > first and (len(optima) != 1 or any(not s.solved for s in screened) or continuing):
            # the first round disagrees, or the continuation may: the other starts, beside the
            # continuation or the refinement of the best so far
            if time.perf_counter() < stop_starting:
                later = _LaterRound(fm, pool[first:], processes)
            else:
                notes.append(f"the search's time limit ({opts.search.time_limit:g} s) ended the screening after "
                             f"{len(screened)} of {len(pool)} starts")
        # 2. the refined candidates: the caller's warm start, the continuation
        refined: list[Optimum] = []
        if warm_start is not None:
            report({"kind": "stage", "stage": "search: the warm start", "mesh_max_iterations": opts.mesh.max_iterations})
            t0 = time.perf_counter()
            sol = solve_collocation(spec, parameters, opts, progress, warm_start, deadline=deadline,
                                    stage="search: the warm start")
            refined.append(Optimum(_value(sol), ["warm start"], None, sol, time.perf_counter() - t0,
                                   how="the caller's warm start, refined"))
        if continuing:
            t0 = time.perf_counter()
            sol, how = continuation(spec, parameters, opts, deadline, progress)
            seconds = time.perf_counter() - t0
            if sol is not None:
                refined.append(Optimum(_value(sol), ["continuation"], None, sol, seconds, how=how))
            else:
                notes.append(f"no continuation: {how}")
        optima[:0] = refined
        for sc in screened:
            if sc.optimum is not None:
                sc.optimum += len(refined)
        # 3. the screened optima, from the best down
        best, best_from = _refine(spec, parameters, opts, progress, fm, screened, optima, later, deadline,
                                  stop_starting)
    finally:
        if later is not None:
            later.close()
    if best is not None and best.solved:
        across = across_periodic_bound(spec, parameters, opts, best, progress, deadline)
        if across is not None and _better(spec, across, best):
            notes.append(f"solved across the bound of a periodic control: {best.objective:.10g} -> "
                         f"{across.objective:.10g}")
            best, best_from = across, len(optima)
            optima.append(Optimum(_value(across), ["across a periodic bound"], None, refined=across,
                                  how="the best optimum re-solved across the bound of a periodic control"))
    if best is None:
        # no start solved the first mesh: the spec's guess alone, as a local solve would, so that its
        # diagnostics explain the failure
        notes.append("no start solved the first mesh")
        best = solve_collocation(spec, parameters, opts, progress, None, deadline=deadline)
    best.search = _report(screened, optima, best_from, notes, started)
    best.timing["search"] = best.timing["total"] = time.perf_counter() - started
    return best


def _value(sol: Solution) -> float:
    return sol.objective if sol.objective is not None else float("nan")


def _refine(spec: Spec, parameters: dict[str, float], opts: Options, progress: Progress | None, fm: FirstMesh,
            screened: list[Screened], optima: list[Optimum], later: _LaterRound | None, deadline: float,
            stop_starting: float) -> tuple[Solution | None, int | None]:
    """The distinct screened optima refined from the best down, while they are within REFINE_MARGIN of
    the best refined one and fly another trajectory (the later round's joining after the first
    refinement); (the best solution, its index in ``optima``)."""
    report = progress or (lambda e: None)
    sign = 1.0 if spec.objective.sense == "minimize" else -1.0
    best: Solution | None = None
    best_from: int | None = None
    for k, o in enumerate(optima):
        if o.refined is not None and _better(spec, o.refined, best):
            best, best_from = o.refined, k
    refined, done = 0, {k for k, o in enumerate(optima) if o.screened is None}
    while True:
        todo = sorted((k for k in range(len(optima)) if k not in done), key=lambda k: sign * optima[k].objective)
        if later is not None and not later.done and (best is not None or not todo):
            more = later.results()
            screened += more
            _cluster(more, optima)
            continue
        if not todo:
            break
        k = todo[0]
        done.add(k)
        o = optima[k]
        if refined >= MAX_REFINED or time.perf_counter() > (stop_starting if best is not None else deadline):
            o.note = "not refined: the search's budget"
            continue
        start = fm.document(o.screened.res)
        if best is not None and best.solved and best.objective is not None:
            worse = _worse_by(spec, o.objective, best.objective)
            if worse > REFINE_MARGIN:
                o.note = f"not refined: {worse:.1%} worse on the first mesh than the best refined"
                continue
            if _same_trajectory(best, start):
                o.same_as = best_from
                continue
        report({"kind": "stage", "stage": f"search: refining optimum {k + 1} of {len(optima)}",
                "mesh_max_iterations": opts.mesh.max_iterations})
        t0 = time.perf_counter()
        sol = None
        if not ringing.find(start, opts.nlp.control_regularization) or opts.nlp.control_regularization:
            sol = solve_collocation(spec, parameters, opts, progress, start, deadline=deadline,
                                    stage=f"search: optimum {k + 1}")
        if sol is None or (sol.solved and not opts.nlp.control_regularization
                           and any(d["kind"] == "ringing" for d in sol.diagnostics)):
            sol, o.singular = singular_arc(spec, parameters, opts, start, sol, progress, deadline)
        o.refined, o.seconds = sol, time.perf_counter() - t0
        refined += 1
        if _better(spec, sol, best):
            best, best_from = sol, k
    return best, best_from


def _report(screened: list[Screened], optima: list[Optimum], best_from: int | None, notes: list[str],
            started: float) -> SearchReport:
    """The search block: optima that fly the trajectory of another refined one are merged into it."""
    entries: list[SearchOptimum] = []
    index: dict[int, int] = {}  # optima index -> entry
    for k, o in enumerate(optima):
        if o.same_as is not None:
            continue
        index[k] = len(entries)
        r = o.refined
        entries.append(SearchOptimum(
            objective=r.objective if r is not None and r.objective is not None else o.objective,
            first_mesh_objective=o.objective if o.screened is not None else None,
            status=r.status if r is not None else "first mesh", found_by=list(o.found_by), refined=r is not None,
            seconds=o.seconds, note=o.note, singular=o.singular))
    for k, o in enumerate(optima):
        if o.same_as is not None:
            index[k] = index[o.same_as]
            entries[index[k]].found_by += o.found_by
            if entries[index[k]].first_mesh_objective is None:
                entries[index[k]].first_mesh_objective = o.objective
    # the refined candidates' starts first (a repair is no start), then the screened ones
    tried = [SearchStart(name=o.found_by[0], how=o.how, status=o.refined.status, objective=o.refined.objective,
                         seconds=o.seconds, optimum=index[k]) for k, o in enumerate(optima)
             if o.screened is None and o.refined is not None and o.found_by[0] != "across a periodic bound"]
    for sc in screened:
        t = sc.record()
        t.optimum = index.get(t.optimum) if t.optimum is not None else None
        tried.append(t)
    returned = index.get(best_from) if best_from is not None else None
    return SearchReport(strategy="robust", starts=len(tried), distinct_optima=len(entries), returned=returned,
                        confirmed=returned is not None and len(entries[returned].found_by) > 1, optima=entries,
                        tried=tried, seconds=time.perf_counter() - started, notes=notes)


# ------------------------------------------------------------------ periodic bounds
def across_periodic_bound(spec: Spec, parameters: dict[str, float], opts: Options, best: Solution,
                          progress: Progress | None, deadline: float) -> Solution | None:
    """``best`` re-solved across the active bound of a periodic control, or None.

    A control whose equations are 2 pi periodic in it (an angle that enters only through its sine and
    cosine, :func:`~solvers.sensitivity.periodic_controls`) and whose bounds span a full turn is bounded
    by a cut, not a limit: the problem with its window widened by a full turn on each side is the same
    problem.  It is solved from ``best`` with that control unwrapped (its full-turn jumps between nodes
    taken out); its solution, if better, is returned in the spec's window: the control wrapped back by
    full turns, with a mesh break wherever it crosses the cut (the polynomials are the same functions,
    split there: :func:`wrapped`), then verified as posed.  It jumps by a full turn at those breaks, and
    says so (``kind: full_turn``)."""
    model = cache.model(spec, "convexified")
    P, env = parameter_vector(spec, parameters)
    S = np.array([best.parameters[n] for n in model.static_names])
    result: Solution | None = None
    seen: set[tuple[str, str]] = set()
    for ab in best.active_bounds:
        phase, (kind, control) = ab.phase, ab.item.split(".", 1)
        if kind != "controls" or (phase, control) in seen or ab.improvement_per_unit <= 0:
            continue
        seen.add((phase, control))
        pm = next(p for p in model.phases if p.name == phase)
        i = [p.name for p in spec.phases].index(phase)
        c = spec.phases[i].controls[control]
        lo = resolve_value(c.lower, env) if c.lower is not None else -np.inf
        hi = resolve_value(c.upper, env) if c.upper is not None else np.inf
        if not hi - lo >= 2 * np.pi * (1 - 1e-9) or not periodic_controls(pm, best, S, np.asarray(P))[
                pm.controls.index(control)]:
            continue
        wide = spec.model_copy(deep=True)
        wide.phases[i].controls[control].lower, wide.phases[i].controls[control].upper = lo - 2 * np.pi, hi + 2 * np.pi
        (progress or (lambda e: None))({"kind": "stage", "stage": "search: across a periodic bound",
                                        "mesh_max_iterations": opts.mesh.max_iterations})
        across = solve_collocation(wide, parameters, opts, progress, _unwrapped(best, phase, control),
                                   deadline=deadline, stage="search: across a periodic bound")
        if not across.solved or not _better(spec, across, result if result is not None else best):
            continue
        posed = wrapped(across, phase, control, lo, hi)
        posed.verification = verify.verify(spec, model, posed, P, env, numeric_bounds(spec, model, env), opts,
                                           posed.verification)
        missed = verify.shortfall(posed.verification, opts)
        if missed and posed.status == "optimal":
            posed.status, posed.message = "acceptable", f"{posed.message}, but {missed}"
        posed.active_bounds = [a for a in across.active_bounds if not (a.phase == phase and a.item == ab.item)]
        posed.diagnostics = [d for d in across.diagnostics if d.get("kind") not in ("costly_bound", "full_turn")] \
            + sensitivity.diagnostics(model, posed, S, np.asarray(P))
        result = posed
    return result


def _unwrapped(sol: Solution, phase: str, control: str) -> Solution:
    """``sol`` with the full-turn jumps of ``control`` between neighbouring nodes of ``phase`` taken out
    (no NLP point: it holds the wrapped values)."""
    ph = sol.phase(phase)
    u = np.unwrap(np.asarray(ph.controls[control], float))
    new = ph.model_copy(update={"controls": {**ph.controls, control: u.tolist()}})
    return sol.model_copy(update={"phases": [new if p.name == phase else p for p in sol.phases], "nlp": None})


def wrapped(sol: Solution, phase: str, control: str, lo: float, hi: float) -> Solution:
    """``sol`` with ``control`` of ``phase`` in [lo, hi] (a window of at least a full turn): a mesh break
    added wherever the control crosses the cut (hi and its full turns) within an interval, at a root of
    that interval's control polynomial; every interval's states and controls sampled from ``sol``'s
    polynomials at its nodes (the same polynomials, split); the control of each piece moved into
    [lo, hi] by full turns.  Costates and path multipliers are interpolated linearly; the NLP point is
    dropped (it is the unwrapped problem's)."""
    turn = 2 * np.pi
    ph = sol.phase(phase)
    breaks, points = list(ph.mesh.breaks), list(ph.mesh.points)
    U = np.asarray(ph.controls[control], float)
    off = np.concatenate([[0], np.cumsum(points)]).astype(int)
    new_breaks, new_points = [breaks[0]], []
    for k, n in enumerate(points):
        a, b = breaks[k], breaks[k + 1]
        tau, u = radau.lgr(n)[0], U[off[k]:off[k] + n]
        cuts = hi + turn * np.arange(np.floor((u.min() - hi) / turn), np.ceil((u.max() - hi) / turn) + 1)
        roots: list[float] = []
        for cut in cuts if n > 1 else []:
            r = np.polynomial.legendre.legroots(np.polynomial.legendre.legfit(tau, u - cut, n - 1))
            roots += [float(x.real) for x in np.atleast_1d(r) if abs(x.imag) < 1e-12 and -1 + 1e-9 < x.real < 1 - 1e-9]
        for r in sorted(roots):
            new_breaks.append(a + (r + 1) * (b - a) / 2)
            new_points.append(n)
        new_breaks.append(b)
        new_points.append(n)
    nodes = np.concatenate([a + (radau.lgr(n)[0] + 1) * (b - a) / 2
                            for a, b, n in zip(new_breaks, new_breaks[1:], new_points)] + [[new_breaks[-1]]])
    sv, cv = sample_phase(ph, nodes)
    mids = sample_phase(ph, 0.5 * (np.asarray(new_breaks[:-1]) + np.asarray(new_breaks[1:])))[1][control]
    shifts = -turn * np.floor((mids - lo) / turn)  # moves each piece's middle into [lo, lo + turn)
    offs = np.concatenate([[0], np.cumsum(new_points)]).astype(int)
    u = cv[control]
    for k, shift in enumerate(shifts):
        u[offs[k]:offs[k + 1] + (1 if k == len(new_points) - 1 else 0)] += shift
    old_t = np.asarray(ph.time, float)

    def interp(d: dict[str, list[float]]) -> dict[str, list[float]]:
        return {k: np.interp(nodes, old_t, np.asarray(v, float)).tolist() for k, v in d.items()}

    new = ph.model_copy(update={"time": nodes.tolist(), "states": {k: v.tolist() for k, v in sv.items()},
                                "controls": {k: v.tolist() for k, v in cv.items()}, "costates": interp(ph.costates),
                                "path_multipliers": interp(ph.path_multipliers),
                                "mesh": ph.mesh.model_copy(update={"breaks": new_breaks, "points": new_points})})
    out = sol.model_copy(update={"phases": [new if p.name == phase else p for p in sol.phases], "nlp": None})
    out.message = (f"{sol.message}; solved across the bound of the periodic control {control} (its window widened "
                   f"by full turns), shown in its bounds").lstrip("; ")
    return out


# ------------------------------------------------------------------ singular arcs
#: control regularization weights of the singular-arc repair: the answer's, and the smaller one that confirms
#: it (flight-level-climb: with 1e-7, 1e-6 and 1e-5 tf within 0.004 s of each other, bench/singular_arc.py)
REGULARIZATION, CONFIRMATION = 1e-6, 1e-7


def singular_arc(spec: Spec, parameters: dict[str, float], opts: Options, start: Solution,
                 plain: Solution | None, progress: Progress | None, deadline: float) -> tuple[Solution, SingularArc]:
    """The optimum from ``start`` (a first-mesh solution) with its ringing damped: refined with control
    regularization REGULARIZATION, confirmed with CONFIRMATION from that solution, and the unregularised
    NLP solved on the same final mesh for comparison; the better verified of the two regularised ones is
    returned (the smaller weight where both verify: its problem is nearer the one asked).  ``plain``: the
    unregularised refinement, when one was made (it rang)."""
    rings = ringing.find(start if plain is None else plain, 0.0)
    with_weight = opts.model_copy(deep=True)
    with_weight.nlp.control_regularization = REGULARIZATION
    first = solve_collocation(spec, parameters, with_weight, progress, start, deadline=deadline,
                              stage="search: singular arc, regularised")
    record = SingularArc(controls=sorted({d["item"] for d in rings}), weights=[REGULARIZATION],
                         objectives=[first.objective], statuses=[first.status],
                         unregularised_refined=plain.objective if plain is not None and plain.solved else None)
    if not first.solved:
        return (plain if plain is not None and plain.solved else first), record
    confirm = opts.model_copy(deep=True)
    confirm.nlp.control_regularization = CONFIRMATION
    second = solve_collocation(spec, parameters, confirm, None, first, deadline=deadline,
                               stage="search: singular arc, confirmed")
    record.weights.append(CONFIRMATION)
    record.objectives.append(second.objective)
    record.statuses.append(second.status)
    fixed = opts.model_copy(deep=True)
    fixed.nlp.control_regularization = 0.0
    fixed.mesh.max_iterations, fixed.mesh.estimate, fixed.verification.mode = 0, False, "off"
    bare = solve_collocation(spec, parameters, fixed, None, first, deadline=deadline, stage="search: singular arc, bare")
    record.unregularised_same_mesh = bare.objective if bare.solved else None
    rank = {"optimal": 0, "acceptable": 1}
    smaller_wins = second.solved and not any(d["kind"] == "ringing" for d in second.diagnostics) \
        and rank.get(second.status, 2) <= rank.get(first.status, 2)
    best = second if smaller_wins else first
    record.returned_weight = best.problem.options["nlp"]["control_regularization"] if best.problem else None
    tol = opts.mesh.tolerance * max(1.0, abs(best.objective or 0.0))
    if record.unregularised_same_mesh is not None and best.objective is not None \
            and abs(record.unregularised_same_mesh - best.objective) > tol:
        record.note = (f"the unregularised NLP on the same mesh reaches {record.unregularised_same_mesh:.10g}, "
                       f"{abs(record.unregularised_same_mesh - best.objective):.2g} from the regularised answer: more "
                       f"than the mesh tolerance; a ringing control exploits the discretisation there")
    best.diagnostics = [d for d in best.diagnostics if d["kind"] != "ringing"] + [{
        "kind": "singular_arc", "items": record.controls, "weights": record.weights, "objectives": record.objectives,
        "message": f"{', '.join(record.controls)} rang on a singular arc without regularization; solved with "
                   f"nlp.control_regularization {record.returned_weight:g} (objectives "
                   + ", ".join(f"{o:.10g} with {w:g}" for o, w in zip(record.objectives, record.weights)
                               if o is not None) + ")" + (f"; {record.note}" if record.note else "")}]
    return best, record
