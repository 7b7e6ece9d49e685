"""Ray, started or joined quietly (docs/studies.md): with no address, a local Ray on this
machine's cores (no dashboard, nothing on stdout, workers' output to Ray's log files); with
`--address` or RAY_ADDRESS, an existing cluster, whose reachability is checked first so a wrong
address is one line after CONNECT_TIMEOUT_S rather than a long hang.

Work sent to Ray imports coadapt_lab in its worker and builds there what does not pickle (a
PyBullet client, a torch thread pool sized to the CPUs the task was given).
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from coadapt_lab.errors import LabError

CONNECT_TIMEOUT_S = 5.0  # for a TCP connection to the head
JOIN_TIMEOUT_S = 20.0  # for Ray itself to join the cluster (a trial join, in a child process)


def import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise LabError("this needs Ray: pip install 'ray>=2.60,<3' (it comes with coadapt-lab)") from None
    return ray


def cluster_address(address: str | None) -> str | None:
    """The cluster to join: `address`, else RAY_ADDRESS, else None (start a local Ray)."""
    return address or os.environ.get("RAY_ADDRESS") or None


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """A TCP connection to the address's head (ray://HOST:PORT or HOST:PORT), or one LabError."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            return
    except ValueError:
        raise LabError(f"Ray address {address!r}: expected HOST:PORT or ray://HOST:PORT") from None
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise LabError(
            f"cannot reach the Ray cluster at {address} within {timeout_s:g} s ({reason}); "
            "is `ray start --head` running there? (docs/studies.md)"
        ) from None


def check_joinable(address: str, timeout_s: float = JOIN_TIMEOUT_S) -> None:
    """Ray joins the cluster at `address` within `timeout_s`, tried in a child process: Ray
    itself retries an answering port that is not a Ray head for a minute or more, printing as
    it goes, where a lab needs one line."""
    import subprocess
    import sys

    probe = f"import ray; ray.init(address={address!r}, log_to_driver=False); ray.shutdown()"
    try:
        result = subprocess.run(
            [sys.executable, "-c", probe], capture_output=True, text=True, timeout=timeout_s
        )
    except subprocess.TimeoutExpired:
        reason = "no Ray head answered"
    else:
        if result.returncode == 0:
            return
        lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
        reason = lines[-1] if lines else f"exit status {result.returncode}"
    raise LabError(
        f"cannot join the Ray cluster at {address} within {timeout_s:g} s ({reason}); "
        "is `ray start --head` running there, with the same Ray version? (docs/studies.md)"
    )


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """Ray for the block: joined (an address) or started locally with `num_cpus` (default: all
    cores), shut down after. Inside a Ray worker it is the running session, left running."""
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    address = cluster_address(address)
    if address:
        check_reachable(address)
        check_joinable(address)
    try:
        ray.init(
            address=address,
            num_cpus=None if address else num_cpus,
            include_dashboard=False,
            log_to_driver=False,
            logging_level=logging.ERROR,
            configure_logging=True,
        )
    except Exception as exc:  # Ray's own start-up errors are of many kinds, none a lab's to read
        first = (str(exc).strip().splitlines() or [""])[0][:160]
        where = f"join the Ray cluster at {address}" if address else "start a local Ray"
        raise LabError(
            f"could not {where} ({type(exc).__name__}: {first}); a study killed moments ago may "
            "still hold Ray's processes: wait a few seconds or run `ray stop`, then run the same command again"
        ) from None
    try:
        yield ray
    finally:
        ray.shutdown()
