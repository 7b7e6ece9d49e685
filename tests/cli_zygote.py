"""A fork server for the tests' CLI calls: each call is still its own process, started from a
parent that has already imported the heavy third-party libraries (torch alone takes about 3 s
to import on the CI's 2 cores; the suite makes about 200 CLI calls).

Protocol, JSON lines on stdin/stdout: the parent sends {"code", "args", "cwd", "env", "out",
"err"}; this process forks and answers {"pid"}, and when a child ends, {"exited": pid,
"returncode"} (minus the signal number when it was killed, as subprocess says). "err" may be a
FIFO the parent reads as the child writes (a spawned process's stderr). The child takes the request's
working directory, environment and PYTHONPATH, writes stdout and stderr to the named files and
runs the code as `python -c CODE ARGS...` does (the console entry point is
`from coadapt_lab.cli import main; main()`): the same argv and sys.path, the same exit status for
SystemExit and for an uncaught exception (its traceback on stderr), the atexit handlers run. It then leaves without tearing its modules down: in a forked child that
teardown touches every page torch's import wrote, copying each (1.2 s a call, measured).

Only third-party modules are imported here, none of coadapt_lab (whose modules read the
environment and the installed robot descriptions when imported), and nothing that starts a
thread: a fork copies one thread only, so a parent with a thread pool could hand the child a
lock held by a thread that no longer exists. The parent checks that this process has one thread.
"""

import atexit
import json
import os
import select
import signal
import stat
import sys
import traceback
from collections.abc import Iterator

import matplotlib.pyplot  # noqa: F401  (the report's figures; no matplotlibrc in the tests' folders)
import numpy  # noqa: F401
import pybullet  # noqa: F401
import rich.console  # noqa: F401
import torch  # noqa: F401
import torch._dynamo  # noqa: F401  (the first optimiser imports it: 3.5 s)
import trimesh  # noqa: F401
import typer  # noqa: F401


def serve() -> None:
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(os.open(os.devnull, os.O_RDWR), 1)  # nothing this process prints reaches the protocol
    replies.write(json.dumps({"threads": len(os.listdir("/proc/self/task"))}) + "\n")
    children: set[int] = set()
    for request in _requests(children, replies):
        out, err = _output(request["out"]), _output(request["err"])  # the child's, open before it runs
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            os.dup2(os.open(os.devnull, os.O_WRONLY), replies.fileno())  # the child keeps no pipe
            run_child(request, out, err)  # never returns
        os.close(out)
        os.close(err)
        children.add(pid)
        replies.write(json.dumps({"pid": pid}) + "\n")


def _requests(children: set[int], replies) -> Iterator[dict]:
    """Each request line from stdin as it comes; meanwhile each child that ends is reaped and
    reported, {"exited": pid, "returncode": ...}, so several children may run at once."""
    pending = b""
    while True:
        ready, _, _ = select.select([0], [], [], 0.02)
        if ready:
            chunk = os.read(0, 65536)
            if not chunk:
                return
            pending += chunk
            while b"\n" in pending:
                line, pending = pending.split(b"\n", 1)
                yield json.loads(line)
        for pid in list(children):
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                children.discard(pid)
                exited = {"exited": pid, "returncode": os.waitstatus_to_exitcode(status)}
                replies.write(json.dumps(exited) + "\n")


def _output(path: str) -> int:
    """A file the child writes: truncated, or a FIFO the parent already reads (a stream)."""
    if stat.S_ISFIFO(os.stat(path).st_mode):
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)  # the reader is there: this cannot block
        os.set_blocking(fd, True)
        return fd
    return os.open(path, os.O_WRONLY | os.O_TRUNC)


def run_child(request: dict, out: int, err: int) -> None:
    os.setpgid(0, 0)  # its own process group, so a timeout can kill what it started too
    # Ctrl-C raises KeyboardInterrupt, as in a `coadapt-lab` run from a terminal, even where the
    # test run itself was started with SIGINT ignored (a shell's `cmd &` without job control):
    # Python keeps an inherited SIG_IGN, and the Ctrl-C tests would wait forever
    signal.signal(signal.SIGINT, signal.default_int_handler)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(out, 1)
    os.dup2(err, 2)
    os.close(out)
    os.close(err)
    sys.stdin = open(os.devnull)
    sys.argv = ["-c", *request["args"]]
    python_path = [p for p in request["env"].get("PYTHONPATH", "").split(os.pathsep) if p]
    sys.path[:] = ["", *python_path, *sys.path[1:]]  # sys.path[0] was this file's folder
    try:
        exec(compile(request["code"], "<string>", "exec"), {"__name__": "__main__"})
        status = 0
    except SystemExit as exit_:
        status = _exit_status(exit_.code)
    except KeyboardInterrupt:
        traceback.print_exc()  # as the interpreter does: then it dies of the SIGINT itself
        atexit._run_exitfuncs()
        sys.stderr.flush()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
        os._exit(128 + signal.SIGINT)  # not reached
    except BaseException:
        traceback.print_exc()
        status = 1
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def _exit_status(code: object) -> int:
    """What the interpreter makes of sys.exit(code): None is 0, an int itself, anything else is
    printed to stderr and exits 1."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


if __name__ == "__main__":
    serve()
