"""Every bench script owns one ``## `` section of BENCHMARKS.md and rewrites only that one."""

from __future__ import annotations

import os
import platform
import re
from pathlib import Path


def write_section(path: Path, section: str) -> None:
    """Replace the section whose heading is ``section``'s first line (up to the next ``## ``
    heading) by ``section``, or append it; every other section stays as it is."""
    heading = section.splitlines()[0].rstrip()
    if not re.match(r"## (?!#)", heading):
        raise ValueError(f"a section starts with its '## ' heading, not {heading!r}")
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    section = section.strip() + "\n"
    pattern = re.compile(rf"^{re.escape(heading)}[ \t]*\n.*?(?=^## (?!#)|\Z)", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda m: section + ("\n" if m.end() < len(text) else ""), text, count=1)
    else:
        text = text.rstrip("\n") + "\n\n" + section
    path.write_text(text)


def machine() -> str:
    """The machine a run is on, for a section's first line: CPU, cores, OS, Python."""
    cpu = platform.processor() or platform.machine()
    try:
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{cpu}, {os.cpu_count()} CPUs ({platform.machine()}), {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}")


def load_average() -> str:
    """``os.getloadavg()`` as ``8.3 / 8.4 / 7.8 (1/5/15 min)``."""
    return " / ".join(f"{v:.1f}" for v in os.getloadavg()) + " (1/5/15 min)"
