import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TextIO

import pytest
import torch

from coadapt_lab.project.directory import init_project
from coadapt_lab.robots.designs import DesignSpace


def _share_the_cores_between_workers() -> None:
    """Under pytest-xdist, each worker (and every CLI it starts) takes its share of the cores for
    torch's threads: two workers of two threads each on two cores made every SAC update about 17x
    slower (175 vs 10 ms, measured) as the threads wait on each other."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    threads = max(1, (os.cpu_count() or 1) // workers)
    os.environ["OMP_NUM_THREADS"] = str(threads)  # read by torch in the CLI subprocesses
    torch.set_num_threads(threads)


_share_the_cores_between_workers()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files that hold a slow test first: `make test` hands each of two workers a file at a
    time, and a long file started last would leave one worker waiting on the other."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    """sac.compile = auto records its per-machine choice under $XDG_CACHE_HOME: not the user's."""
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="session", autouse=True)
def cli_server(private_cache) -> None:
    """The CLI fork server starts with the session, its imports beside the first tests."""
    _zygote()


@pytest.fixture(scope="session")
def space() -> DesignSpace:
    return DesignSpace.for_robot("daisy")


@pytest.fixture
def project(tmp_path: Path):
    with init_project(tmp_path / "lab", robot="daisy", seed=3, preset="quick") as opened:
        yield opened


CLI_CODE = "from coadapt_lab.cli import main; main()"
CLI = [sys.executable, "-c", CLI_CODE]


def cli_env(extra: dict | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "COADAPT_PROJECT"}
    return {**env, "NO_COLOR": "1", "PYTHONUNBUFFERED": "1", **(extra or {})}


def spawn_cli(*args: str) -> "ForkedProcess":
    """Start the console entry point without waiting (to signal or kill it); its stderr is a
    stream to read as it writes, stdout goes nowhere."""
    return _zygote().spawn(CLI_CODE, list(args), Path.cwd(), cli_env())


def run_cli(
    *args: str, cwd: Path | None = None, env: dict | None = None, timeout: float = 120
) -> subprocess.CompletedProcess:
    """Run the real console entry point in its own process, as a user would."""
    return run_python(CLI_CODE, *args, cwd=cwd, env=env, timeout=timeout)


def run_python(
    code: str, *args: str, cwd: Path | None = None, env: dict | None = None, timeout: float = 120
) -> subprocess.CompletedProcess:
    """`python -c code args...` in its own process (forked from tests/cli_zygote.py, which has
    torch imported already: about 3 s saved a call); stdin is /dev/null."""
    return _zygote().run(code, list(args), cwd or Path.cwd(), cli_env(env), timeout)


class _Zygote:
    """This test process's fork server (tests/cli_zygote.py), started with the session."""

    def __init__(self) -> None:
        self.process = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("cli_zygote.py"))],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0,
            # numpy's OpenBLAS would start its thread pool at import: the children's numpy runs
            # single-threaded (torch sizes its own threads from OMP_NUM_THREADS as before)
            env=cli_env({"OPENBLAS_NUM_THREADS": "1"}),
        )  # fmt: skip
        self._pending = b""
        self.exits: dict[int, int] = {}  # pid -> return code, of the children that ended
        self._ready = False  # its imports take about 8 s: they run while the first tests do

    def _wait_ready(self) -> None:
        if not self._ready:
            threads = self._message()["threads"]
            assert threads == 1, f"the CLI fork server runs {threads} threads: a fork would copy one"
            self._ready = True

    def _message(self, deadline: float | None = None) -> dict:
        """The server's next message (TimeoutError past the monotonic `deadline`); an exit it
        reports is noted on the way."""
        while b"\n" not in self._pending:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not select.select([self.process.stdout], [], [], left)[0]:
                raise TimeoutError
            chunk = os.read(self.process.stdout.fileno(), 65536)
            assert chunk, "the CLI fork server died"
            self._pending += chunk
        line, self._pending = self._pending.split(b"\n", 1)
        message = json.loads(line)
        if "exited" in message:
            self.exits[message["exited"]] = message["returncode"]
        return message

    def start(self, code: str, args: list[str], cwd: Path, env: dict, out: Path, err: Path) -> int:
        self._wait_ready()
        request = {"code": code, "args": args, "cwd": str(cwd), "env": env, "out": str(out), "err": str(err)}
        self.process.stdin.write((json.dumps(request) + "\n").encode())
        while "pid" not in (message := self._message()):
            pass
        return message["pid"]

    def wait(self, pid: int, timeout: float | None = None) -> int:
        """The child's return code once it ends; TimeoutError if it runs past `timeout`."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while pid not in self.exits:
            self._message(deadline)
        return self.exits.pop(pid)

    def run(
        self, code: str, args: list[str], cwd: Path, env: dict, timeout: float
    ) -> subprocess.CompletedProcess:
        command = [sys.executable, "-c", code, *args]
        with tempfile.TemporaryDirectory() as folder:
            out, err = Path(folder, "stdout"), Path(folder, "stderr")
            out.touch()
            err.touch()
            pid = self.start(code, args, cwd, env, out, err)
            try:
                returncode = self.wait(pid, timeout)
            except TimeoutError:
                os.killpg(pid, signal.SIGKILL)
                self.wait(pid)
                raise subprocess.TimeoutExpired(command, timeout, out.read_text(), err.read_text()) from None
            return subprocess.CompletedProcess(command, returncode, out.read_text(), err.read_text())

    def spawn(self, code: str, args: list[str], cwd: Path, env: dict) -> "ForkedProcess":
        folder = Path(tempfile.mkdtemp())
        fifo = folder / "stderr"
        os.mkfifo(fifo)
        reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # there, so the server's writer opens
        pid = self.start(code, args, cwd, env, Path(os.devnull), fifo)
        os.set_blocking(reader, True)  # the child holds the writing end from now on
        return ForkedProcess(self, pid, os.fdopen(reader, "r"), folder)


class ForkedProcess:
    """A spawned CLI process as the tests use subprocess.Popen: pid, stderr, send_signal, wait,
    communicate, returncode."""

    def __init__(self, server: _Zygote, pid: int, stderr: TextIO, folder: Path) -> None:
        self.server, self.pid, self.stderr, self._folder = server, pid, stderr, folder
        self.returncode: int | None = None

    def send_signal(self, signum: int) -> None:
        if self.returncode is None:
            os.kill(self.pid, signum)

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            try:
                self.returncode = self.server.wait(self.pid, timeout)
            except TimeoutError:
                raise subprocess.TimeoutExpired(CLI, timeout) from None
            shutil.rmtree(self._folder, ignore_errors=True)  # the FIFO; the stream stays readable
        return self.returncode

    def communicate(self, timeout: float | None = None) -> tuple[None, str]:
        """The rest of stderr, to its end (the child closed it), and the exit; past `timeout`
        the child's process group is killed and TimeoutExpired raised, as subprocess does."""
        deadline = None if timeout is None else time.monotonic() + timeout
        chunks = []
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not select.select([self.stderr], [], [], left)[0]:
                os.killpg(self.pid, signal.SIGKILL)
                self.wait()
                raise subprocess.TimeoutExpired(CLI, timeout, None, "".join(chunks))
            chunk = self.stderr.readline()
            if not chunk:
                break
            chunks.append(chunk)
        self.wait(timeout)
        return None, "".join(chunks)


_ZYGOTE: list[_Zygote] = []


def _zygote() -> _Zygote:
    if not _ZYGOTE or _ZYGOTE[0].process.poll() is not None:
        _ZYGOTE[:] = [_Zygote()]
    return _ZYGOTE[0]


def assert_user_error(result: subprocess.CompletedProcess, *needles: str) -> None:
    """Exit 1, exactly one line on stderr, no traceback, and the line says what is wrong."""
    assert result.returncode == 1, (result.returncode, result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def configure(project, **settings):
    """Rewrite coadapt.toml the way a lab would: configure(p, schedule__eval_every=2); returns
    the reopened project."""
    from dataclasses import replace

    from coadapt_lab.project.config import read_config, to_toml
    from coadapt_lab.project.directory import open_project

    path = project.root / "coadapt.toml"
    config = read_config(path)
    for key, value in settings.items():
        section, _, name = key.partition("__")
        if section == "allowed_values":
            config = replace(config, allowed_values={**config.allowed_values, name: tuple(value)})
        else:
            config = replace(config, **{section: replace(getattr(config, section), **{name: value})})
    path.write_text(to_toml(config))
    project.close()
    return open_project(project.root)
