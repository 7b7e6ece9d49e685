import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from coadapt_lab.designs import DesignSpace
from coadapt_lab.project import init_project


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


def spawn_cli(*args: str) -> subprocess.Popen:
    """Start the console entry point without waiting (to signal or kill it); stderr is piped."""
    return subprocess.Popen(
        [*CLI, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=cli_env()
    )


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
    """This test process's fork server (tests/cli_zygote.py), started at its first CLI call."""

    def __init__(self) -> None:
        self.process = subprocess.Popen(
            [sys.executable, str(Path(__file__).with_name("cli_zygote.py"))],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, bufsize=1,
            # numpy's OpenBLAS would start its thread pool at import: the children's numpy runs
            # single-threaded (torch sizes its own threads from OMP_NUM_THREADS as before)
            env=cli_env({"OPENBLAS_NUM_THREADS": "1"}),
        )  # fmt: skip
        threads = self._reply()["threads"]
        assert threads == 1, f"the CLI fork server runs {threads} threads: a fork would copy one"

    def _reply(self, timeout: float | None = None) -> dict:
        import json
        import select

        ready, _, _ = select.select([self.process.stdout], [], [], timeout)
        if not ready:
            raise TimeoutError
        line = self.process.stdout.readline()
        assert line, "the CLI fork server died"
        return json.loads(line)

    def run(
        self, code: str, args: list[str], cwd: Path, env: dict, timeout: float
    ) -> subprocess.CompletedProcess:
        import json
        import signal
        import tempfile

        with tempfile.TemporaryDirectory() as folder:
            out, err = Path(folder, "stdout"), Path(folder, "stderr")
            out.touch()
            err.touch()
            request = {
                "code": code,
                "args": args,
                "cwd": str(cwd),
                "env": env,
                "out": str(out),
                "err": str(err),
            }
            self.process.stdin.write(json.dumps(request) + "\n")
            self.process.stdin.flush()
            pid = self._reply()["pid"]
            try:
                returncode = self._reply(timeout)["returncode"]
            except TimeoutError:
                os.killpg(pid, signal.SIGKILL)
                self._reply()
                raise subprocess.TimeoutExpired(
                    [sys.executable, "-c", code, *args], timeout, out.read_text(), err.read_text()
                ) from None
            return subprocess.CompletedProcess(
                [sys.executable, "-c", code, *args], returncode, out.read_text(), err.read_text()
            )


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

    from coadapt_lab.config import read_config, to_toml
    from coadapt_lab.project import open_project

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
