"""The fork server of one worker: ``python -m service.workers.zygote --socket-fd N``.

Loading Python, NumPy, SciPy, CasADi and the solver takes about a second of CPU;
solving a small problem takes a few milliseconds.  So each worker keeps one
process that has loaded everything once and stays single-threaded, and forks
it for every job: each solve still runs in its own OS process (own session,
own address-space limit, ended by SIGTERM/SIGKILL alone), started in about a
millisecond.

Protocol on the Unix socket shared with the worker (JSON lines, file
descriptors passed with SCM_RIGHTS):

* worker -> zygote: ``{"op": "fork"}`` with three descriptors: the child's
  stdin, its progress channel and its log file;
* zygote -> worker: ``{"pid": N}`` for each fork, ``{"exit": N, "status": S}``
  when a child ends (``S`` as ``Popen.returncode``: negative for a signal);
* worker -> zygote: ``{"op": "learn", "recipes": [...]}`` (no descriptors): build
  again the models and NLPs a finished job built (:func:`solvers.cache.recipes`,
  the job's spec validated again), and keep the default parameters' solutions it
  solved (:func:`solvers.search.default_solution_recipes`: a later job of the spec with
  other parameters continues from one), so that later forks inherit them; at most
  ``--max-structures`` are held, the least recently learned dropped first.  The
  zygote answers ``{"learned": N, "held": M, "rss_mb": R}``; forks asked for
  meanwhile wait for the build (a job of that structure would have built it anyway).
  Models are kept per tenant (:func:`solvers.cache.set_scope`): a fork finds only
  its own tenant's.  A build that leaves a thread behind ends the zygote (forking
  with threads can deadlock); the worker starts a fresh one.

When the worker goes away (the socket closes) the zygote kills its children
and exits.

Why built models are kept here, not compiled: CasADi's code generation of a structure's
derivatives and gcc -O1 took 0.3-1.3 s per function (bunt first mesh: Hessian 1.25 s,
constraint Jacobian 1.26 s) against 0.3 s for CasADi to build the bunt's whole NLP, for
evaluations 1.3-2.5x faster; a fork inherits a built model for nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import socket
import sys
import threading
import traceback

from . import solve_process as sp


def child(fds: list[int], memory_mb: int) -> None:
    """In the forked process: become the solve process of one job."""
    stdin_fd, progress_fd, log_fd = fds
    os.setsid()
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    os.dup2(stdin_fd, 0)
    os.dup2(log_fd, 1)
    os.dup2(log_fd, 2)
    for fd in (stdin_fd, log_fd):
        os.close(fd)
    sys.stdin = os.fdopen(0, "r", encoding="utf-8", closefd=False)
    sys.stdout = os.fdopen(1, "w", encoding="utf-8", buffering=1, closefd=False)
    sys.stderr = os.fdopen(2, "w", encoding="utf-8", buffering=1, closefd=False)
    code = 1
    try:
        sp.limit_memory(memory_mb)
        sp.watch_parent()
        code = sp.serve_one(sp.Channel(progress_fd), memory_mb)
    except BaseException:
        traceback.print_exc()
    finally:
        sp._exit(code)


def threads() -> int:
    """This process's threads, native ones included (a C library's pool is not in ``threading``)."""
    try:
        return len(os.listdir("/proc/self/task"))
    except OSError:
        return threading.active_count()


def resident_mb() -> float:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def learn(recipes: list, max_structures: int) -> int:
    """Build what a job built (see the module's docstring); the structures built."""
    from solvers import cache, search

    n = 0
    for recipe in recipes:
        if "default_solution" in recipe:  # a continuation's origin, solved by a job
            try:
                search.learn_default_solution(recipe)
            except Exception:
                traceback.print_exc()
            continue
        try:
            key = cache.build_recipe(recipe)
        except Exception:  # a spec that no longer validates, a build that fails: nothing to keep
            traceback.print_exc()
            continue
        n += 1
        LEARNED.pop(key, None)
        LEARNED[key] = None
    while len(LEARNED) > max_structures:
        cache.forget(next(iter(LEARNED)))
        LEARNED.pop(next(iter(LEARNED)))
    for k in cache.stats:  # a fork counts its own builds
        cache.stats[k] = 0
    return n


#: the structures learned, oldest first (what the bound drops)
LEARNED: dict = {}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--socket-fd", type=int, required=True)
    ap.add_argument("--memory-mb", type=int, default=0)
    ap.add_argument("--max-structures", type=int, default=8)
    args = ap.parse_args(argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the worker decides when we stop
    sock = socket.socket(fileno=args.socket_fd)
    sp.preload()
    sp.warm_up()
    if threads() != 1:  # forking a process with threads can deadlock
        print("zygote: threads after preload; refusing to fork", file=sys.stderr)
        return 3
    sock.sendall(b'{"ready": true}\n')
    children: set[int] = set()
    buffer = b""
    try:
        while True:
            ready, _, _ = select.select([sock], [], [], 0.02)
            if ready:
                data, fds, _flags, _addr = socket.recv_fds(sock, 4096, 8)
                if not data:
                    break  # the worker is gone
                buffer += data
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    request = json.loads(line)
                    if request.get("op") == "learn":
                        n = learn(request.get("recipes") or [], args.max_structures)
                        if threads() != 1:
                            print("zygote: a thread after building; exiting", file=sys.stderr)
                            return 3
                        sock.sendall(json.dumps({"learned": n, "held": len(LEARNED),
                                                 "rss_mb": round(resident_mb(), 1)}).encode() + b"\n")
                        continue
                    if request.get("op") != "fork" or len(fds) != 3:
                        for fd in fds:
                            os.close(fd)
                        continue
                    pid = os.fork()
                    if pid == 0:
                        sock.close()
                        child(fds, args.memory_mb)  # never returns
                    for fd in fds:
                        os.close(fd)
                    fds = []
                    children.add(pid)
                    sock.sendall(json.dumps({"pid": pid}).encode() + b"\n")
            while children:
                try:
                    pid, status = os.waitpid(-1, os.WNOHANG)
                except ChildProcessError:
                    break
                if pid == 0:
                    break
                children.discard(pid)
                code = os.waitstatus_to_exitcode(status)
                sock.sendall(json.dumps({"exit": pid, "status": code}).encode() + b"\n")
    except (BrokenPipeError, ConnectionResetError):
        pass
    for pid in children:
        try:
            os.killpg(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    os._exit(code)
