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


CLI = [sys.executable, "-c", "from coadapt_lab.cli import main; main()"]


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
    """Run the real console entry point in a subprocess, as a user would."""
    full_env = cli_env(env)
    return subprocess.run(
        [*CLI, *args],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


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
