"""Keep C libraries' chatter off the process's standard output.

Bonmin prints a line per node NLP and qpOASES a licence banner straight to file
descriptor 1, whatever their print options; ``costate solve ... > out.json``
writes the solution document there, so their output is sent to standard error
while they run.
"""

from __future__ import annotations

import ctypes
import os
import sys
from contextlib import contextmanager
from typing import Iterator

_LIBC = ctypes.CDLL(None)


@contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Within the block, whatever is written to file descriptor 1 goes to descriptor 2."""
    sys.stdout.flush()
    _LIBC.fflush(None)
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        _LIBC.fflush(None)  # C stdio buffers written inside the block belong to stderr
        os.dup2(saved, 1)
        os.close(saved)
