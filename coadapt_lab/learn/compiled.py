"""The compiled SAC update: `torch.compile` of learn/fused_update.py, and whether to use it.

`sac.compile = on | off | auto`. Auto decides once per machine and network size: the first
training round of such a learner times the eager update against the compiled one (compiling it,
which torch's inductor cache then keeps for later processes) and records the answer in
~/.cache/coadapt-lab/sac-compile.json ($XDG_CACHE_HOME is honoured). Nothing here runs before a
learner's first update, so short commands (`status`, `next-design`) never compile.
"""

from __future__ import annotations

import copy
import json
import logging
import os
import platform
import time
from collections.abc import Callable
from dataclasses import replace
from functools import cache
from pathlib import Path
from typing import Any, Protocol

import torch

from coadapt_lab.errors import LabError
from coadapt_lab.files import atomic_write_bytes
from coadapt_lab.learn.fused_update import sac_update
from coadapt_lab.project.config import SACConfig


class Learner(Protocol):
    """What the choice reads of a SAC learner (learn/sac.py's SAC, which imports this module)."""

    config: SACConfig
    n_in: int
    n_act: int
    dtype: torch.dtype

    def update(self, batch: Any) -> Any: ...


log = logging.getLogger("coadapt_lab.compile")
CALIBRATION_UPDATES = 40


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "coadapt-lab"


class CompileFailed(LabError):
    """torch.compile could not build the update on this machine."""


class CompiledUpdate:
    """The whole update as one inductor graph. Torch caches its compiled code on disk
    ($TORCHINDUCTOR_CACHE_DIR, by default /tmp/torchinductor_$USER): ~15 s to compile here, ~3 s
    for a later process to load. The first call of each process reports which it took."""

    def __init__(self) -> None:
        self.function: Callable[..., torch.Tensor] = torch.compile(sac_update, fullgraph=True, dynamic=False)
        self.compile_s: float | None = None

    def __call__(self, *args: object) -> torch.Tensor:
        if self.compile_s is not None:
            return self.function(*args)
        started = time.perf_counter()
        try:
            result = self.function(*args)
        except Exception as exc:  # no C++ compiler, an unsupported torch: say so in one line
            first_line = (str(exc).strip().splitlines() or [""])[0][:200]
            raise CompileFailed(
                f"sac.compile: torch.compile could not build the SAC update ({type(exc).__name__}: "
                f'{first_line}); set sac.compile = "off" (or "auto") in coadapt.toml'
            ) from None
        self.compile_s = time.perf_counter() - started
        log.info("compiled the SAC update (or loaded it from the cache) in %.1f s", self.compile_s)
        return result


@cache
def compiled_sac_update() -> CompiledUpdate:
    return CompiledUpdate()


def machine_key(sac: Learner) -> str:
    """What the choice depends on: this CPU, torch, threads, the sizes and the matmul dtype."""
    cfg = sac.config
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    sizes = f"{sac.n_in}x{sac.n_act}/{cfg.n_hidden_layers}x{cfg.hidden_size}/b{cfg.batch_size}"
    return f"{cpu}|torch {torch.__version__}|{torch.get_num_threads()} threads|{sizes}|{sac.dtype}"


def _updates_per_second(sac: Learner, batch: Any, n: int) -> float:
    sac.update(batch)  # the first call compiles
    started = time.perf_counter()
    for _ in range(n):
        sac.update(batch)
    return n / (time.perf_counter() - started)


def calibrate(sac: Learner, batch: Any) -> dict[str, float | bool | str]:
    """Time both paths on a copy of `sac` (the learner itself is not touched); where compiling
    fails, the eager path is the choice and the record says why."""
    eager = copy.deepcopy(sac)
    eager.config = replace(sac.config, compile="off")
    compiled = copy.deepcopy(sac)
    compiled.config = replace(sac.config, compile="on")
    eager_rate = _updates_per_second(eager, batch, CALIBRATION_UPDATES)
    started = time.perf_counter()
    try:
        compiled.update(batch)
    except CompileFailed as exc:
        return {"compiled": False, "eager_updates_per_s": round(eager_rate, 1), "error": str(exc)}
    compile_s = time.perf_counter() - started
    compiled_rate = _updates_per_second(compiled, batch, CALIBRATION_UPDATES)
    return {
        "compiled": compiled_rate > 1.1 * eager_rate,
        "eager_updates_per_s": round(eager_rate, 1),
        "compiled_updates_per_s": round(compiled_rate, 1),
        "compile_s": round(compile_s, 1),
    }


def use_compiled(sac: Learner, batch: Any) -> bool:
    """sac.compile resolved: auto reads (or makes, once) this machine's recorded choice."""
    if sac.config.compile != "auto":
        return sac.config.compile == "on"
    path = cache_dir() / "sac-compile.json"
    key = machine_key(sac)
    try:
        choices = json.loads(path.read_text())
    except (OSError, ValueError):
        choices = {}
    if key not in choices:
        log.info("sac.compile = auto: timing the eager and compiled updates once on this machine")
        choices[key] = calibrate(sac, batch)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, json.dumps(choices, indent=2).encode())
        log.info("sac.compile = auto: %s (recorded in %s)", json.dumps(choices[key]), path)
    return bool(choices[key]["compiled"])
