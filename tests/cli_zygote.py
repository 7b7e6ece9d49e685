"""A fork server for the tests' CLI calls: each call is still its own process, started from a
parent that has already imported the heavy third-party libraries (torch alone takes about 3 s
to import on the CI's 2 cores; the suite makes about 200 CLI calls).

Protocol, one JSON line each way on stdin/stdout: the parent sends {"code", "args", "cwd", "env",
"out", "err"}; this process forks, answers {"pid"}, waits, and answers {"returncode"} (minus the
signal number when the child was killed, as subprocess does). The child takes the request's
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
import sys
import traceback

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
    for line in sys.stdin:
        request = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            os.dup2(os.open(os.devnull, os.O_WRONLY), replies.fileno())  # the child keeps no pipe
            run_child(request)  # never returns
        replies.write(json.dumps({"pid": pid}) + "\n")
        _, status = os.waitpid(pid, 0)
        replies.write(json.dumps({"returncode": os.waitstatus_to_exitcode(status)}) + "\n")


def run_child(request: dict) -> None:
    os.setpgid(0, 0)  # its own process group, so a timeout can kill what it started too
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.dup2(os.open(request["out"], os.O_WRONLY | os.O_TRUNC), 1)
    os.dup2(os.open(request["err"], os.O_WRONLY | os.O_TRUNC), 2)
    sys.stdin = open(os.devnull)
    sys.argv = ["-c", *request["args"]]
    python_path = [p for p in request["env"].get("PYTHONPATH", "").split(os.pathsep) if p]
    sys.path[:] = ["", *python_path, *sys.path[1:]]  # sys.path[0] was this file's folder
    try:
        exec(compile(request["code"], "<string>", "exec"), {"__name__": "__main__"})
        status = 0
    except SystemExit as exit_:
        status = _exit_status(exit_.code)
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
