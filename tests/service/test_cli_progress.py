"""The CLI's progress bar (service.cli.progress_bar): which event moves what, in a log and on a
terminal (rich's live display, on a stream that says it is one)."""

from __future__ import annotations

import io

from service.cli.progress_bar import ProgressBar


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _solve(bar: ProgressBar, meshes: int, stage: str = "search: optimum 1") -> None:
    bar.update({"kind": "stage", "stage": stage, "mesh_max_iterations": 12})
    for it in range(meshes):
        bar.update({"kind": "nlp", "mesh_iteration": it, "nlp_iteration": 7, "objective": 4.02e5,
                    "infeasibility": 1e-9})
        bar.update({"kind": "mesh", "mesh_iteration": it, "objective": 4.02e5, "max_error": 1e-5,
                    "status": "optimal", "solution": {"big": "document"}})


def test_a_log_gets_a_line_per_stage_and_mesh_and_the_bar_moves_with_each_mesh():
    out = io.StringIO()
    bar = ProgressBar(stream=out)
    _solve(bar, 3)
    lines = out.getvalue().splitlines()
    assert len(lines) == 4  # the stage, then one line per mesh (the NLP events are not printed)
    assert lines[0] == "search: optimum 1 | [....................] mesh 0/12"
    assert [line.split("] ")[1].split(" |")[0] for line in lines[1:]] == ["mesh 0/12", "mesh 1/12", "mesh 2/12"]
    filled = [line.count("#") for line in lines]
    assert filled == sorted(filled) and filled[0] == 0 and filled[-1] == 20 * 3 // 13
    assert "nlp 7 | J 402000 | inf 1.0e-09 | err 1.0e-05" in lines[-1]
    assert "document" not in out.getvalue()


def test_a_new_stage_starts_a_new_mesh_loop():
    out = io.StringIO()
    bar = ProgressBar(stream=out)
    _solve(bar, 4, "search: the default parameters")
    _solve(bar, 1, "search: continuation, 100% of the way")
    lines = out.getvalue().splitlines()
    assert lines[-2] == "search: continuation, 100% of the way | [....................] mesh 0/12"
    assert lines[-1].startswith("search: continuation, 100% of the way | [#...................] mesh 0/12 | nlp 7")


def test_closed_loop_steps_in_a_log_at_most_once_a_second_and_the_last():
    out = io.StringIO()
    bar = ProgressBar(stream=out)
    for k in range(50):
        bar.update({"kind": "step", "step": k, "steps": 50, "t": 0.1 * k, "status": "optimal",
                    "solve_seconds": 0.01})
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("[....................] step 1/50 t=0 | optimal | solve 0.01 s")
    assert lines[-1].startswith("[####################] step 50/50 t=4.9")
    assert len(lines) < 50


def test_on_a_terminal_rich_draws_it_and_a_solved_job_ends_full():
    term = Terminal()
    bar = ProgressBar(stream=term)
    _solve(bar, 4)
    task = bar.live.tasks[0]
    assert (task.completed, task.total) == (4, 13)
    assert task.description == "search: optimum 1 | mesh 3/12 | nlp 7 | J 402000 | inf 1.0e-09 | err 1.0e-05"
    bar.update({"kind": "state", "status": "succeeded", "result": {"status": "optimal"}})
    assert (task.completed, task.total) == (13, 13)
    bar.close(solved=True)
    assert bar.live is None
    last = term.getvalue().rstrip().split("\r")[-1]
    assert "search: optimum 1 | mesh 3/12" in last and "━" in last


def test_quiet_draws_nothing():
    term = Terminal()
    bar = ProgressBar(enabled=False, stream=term)
    _solve(bar, 2)
    bar.close(solved=True)
    assert term.getvalue() == ""
