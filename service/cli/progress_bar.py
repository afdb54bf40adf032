"""The CLI's progress display on stderr, fed by solver progress events (in process, or the SSE
events of a job).

On a terminal it is a :class:`rich.progress.Progress` (redraws, the terminal's width, the
cursor and the elapsed time are rich's).  What stays here is what rich does not know: which
event moves what (a ``mesh`` event completes a mesh, a ``stage`` event starts a new mesh loop,
a closed loop's ``step`` events count steps) and, off a terminal, one plain line per mesh, stage
or (at most once a second) step: rich's live display draws nothing until it stops when its
stream is not a terminal, and a log needs the lines as they happen.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Mapping, TextIO

# The statuses that end a job (service.status.TERMINAL; not imported: the local commands, which use
# this bar too, do without the service's modules).
_ENDED = ("succeeded", "failed", "cancelled")


class ProgressBar:
    """``0:00:04 ━━━━━━╸━━━━━━━━━━━━━ search: optimum 1 | mesh 3/12 | nlp 41 | J 402171 | inf 1.2e-09 | err 3.1e-06``.

    The bar counts meshes solved out of the most a solve may take (``mesh_max_iterations`` + 1;
    full when the job succeeds, as a solve stops once the tolerance is met); beside it the mesh
    being solved and the NLP's latest state.  A closed loop's ``step`` events turn it into a bar
    of steps: ``step 12/20 t=22 | optimal | solve 0.041 s | J 3.2e+01``.
    """

    def __init__(self, enabled: bool = True, stream: TextIO | None = None, width: int = 20):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = self.stream.isatty()
        self.width = width
        self.last_print = 0.0
        self.state: dict[str, Any] = {}
        self.solved = 0  # meshes solved in the current mesh loop
        self.live: Any = None  # rich's Progress, on a terminal
        if enabled and self.tty:
            # Imported here: rich takes a tenth of a second that `costate --help` does without.
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
            from rich.table import Column

            # The elapsed time and the bar first, the words after: on a narrow terminal the words
            # are cut (with an ellipsis), not the bar.  stdout is left alone: a command's output
            # (a solution document) must not go to the bar's stream.
            self.live = Progress(TimeElapsedColumn(table_column=Column(width=7, no_wrap=True)),
                                 BarColumn(bar_width=width, table_column=Column(width=width, no_wrap=True)),
                                 TextColumn("{task.description}",
                                            table_column=Column(no_wrap=True, overflow="ellipsis", ratio=1)),
                                 console=Console(file=self.stream, highlight=False), refresh_per_second=10,
                                 redirect_stdout=False, redirect_stderr=False, expand=True)
            self.task = self.live.add_task("", total=None)
            self.live.start()

    # ---------------------------------------------------------------- events
    def update(self, event: Mapping[str, Any]) -> None:
        if not self.enabled:
            return
        kind = event.get("kind")
        if kind == "stage":  # a new mesh loop (a search's next candidate, a continuation step)
            self.solved = 0
            for key in ("mesh_iteration", "nlp_iteration", "objective", "infeasibility", "max_error"):
                self.state.pop(key, None)
        self.state.update({k: v for k, v in event.items() if v is not None and k not in ("solution", "result")})
        if kind == "mesh":
            self.solved = int(event.get("mesh_iteration", 0)) + 1
        if kind == "state" and event.get("status") == "succeeded":
            self.solved = self.total() or self.solved
        if self.live is not None:
            self.redraw()
        elif kind in ("mesh", "stage") or kind == "step" and (
                time.monotonic() - self.last_print >= 1.0 or event.get("step", 0) + 1 >= event.get("steps", 0)):
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self.last_print = time.monotonic()

    def total(self) -> int | None:
        """Meshes the solve may take at most, or closed-loop steps; None while unknown."""
        s = self.state
        if s.get("steps"):
            return int(s["steps"])
        return int(s["mesh_max_iterations"]) + 1 if s.get("mesh_max_iterations") is not None else None

    def completed(self) -> int:
        return int(self.state.get("step", -1)) + 1 if self.state.get("steps") else self.solved

    def redraw(self) -> None:
        head, detail = self.parts()
        self.live.update(self.task, description=f"{head} | {detail}" if head else detail, total=self.total(),
                         completed=self.completed())

    # ---------------------------------------------------------------- text
    def parts(self) -> tuple[str, str]:
        """(what runs, its details): ``("search: optimum 1", "mesh 3/12 | nlp 41 | J 4.02e+05")``."""
        s = self.state
        if s.get("steps"):
            return "", self.step_detail()
        head = str(s.get("stage") or s.get("status") or "")
        total = s.get("mesh_max_iterations")
        current = s.get("mesh_iteration", self.solved)
        parts = [f"mesh {current}/{'?' if total is None else total}"]
        if "nlp_iteration" in s:
            parts.append(f"nlp {s['nlp_iteration']}")
        if "objective" in s:
            parts.append(f"J {s['objective']:.6g}")
        if "infeasibility" in s:
            parts.append(f"inf {s['infeasibility']:.1e}")
        if "max_error" in s:
            parts.append(f"err {s['max_error']:.1e}")
        return head, " | ".join(parts)

    def step_detail(self) -> str:
        s = self.state
        head = f"step {self.completed()}/{int(s['steps'])}"  # "step" is an index, from 0
        if s.get("t") is not None:
            head += f" t={s['t']:.6g}"
        parts = [head]
        if s.get("status"):
            parts.append(str(s["status"]))
        if s.get("solve_seconds") is not None:
            parts.append(f"solve {s['solve_seconds']:.3g} s")
        if s.get("objective") is not None:
            parts.append(f"J {s['objective']:.6g}")
        if s.get("max_violation"):
            parts.append(f"viol {s['max_violation']:.1e}")
        return " | ".join(parts)

    def line(self) -> str:
        """The plain line of a log: ``search: optimum 1 | [######..............] mesh 3/12 | ...``."""
        head, detail = self.parts()
        total, done = self.total(), self.completed()
        filled = int(self.width * min(1.0, done / total)) if total else 0
        bar = f"[{'#' * filled}{'.' * (self.width - filled)}] {detail}"
        return f"{head} | {bar}" if head else bar

    def close(self, solved: bool = False) -> None:
        """Stop the display; ``solved``: the solve ended with a solution (the bar is drawn full)."""
        if self.live is not None:
            if solved:
                self.solved = self.total() or self.solved
                self.redraw()
            self.live.stop()
            self.live = None
