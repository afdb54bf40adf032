"""Every bench script owns one ``## `` section of BENCHMARKS.md and rewrites only that one."""

from __future__ import annotations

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
