"""Time and memory to open a project with 1e6 stored transitions and rebuild its replay buffers.

    python bench/buffer_rebuild.py [--transitions 1000000]

Target (issue 4): under 3 s and under 1 GB. The rebuild runs in a fresh process so its peak
resident memory is its own.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

STEPS = 200


def build(root: Path, n_transitions: int) -> None:
    from coadapt_lab.episodes.episode import Episode
    from coadapt_lab.project.directory import init_project, start_design

    project = init_project(root, "daisy", 0, "paper")
    rng = np.random.default_rng(0)
    design_id = start_design(project, project.design_space.original().as_dict(), "initial")
    observations = rng.normal(size=(STEPS + 1, 43)).astype(np.float32)
    actions = rng.uniform(-1, 1, (STEPS, 18)).astype(np.float32)
    with project.store.db.atomic():
        for i in range(n_transitions // STEPS):
            observations[0, 0] = i  # distinct content, distinct sha256
            episode = Episode(observations, actions, rng.normal(size=STEPS).astype(np.float32), False, True)
            project.store.add_episode(design_id, episode)
    project.close()


def measure(root: Path) -> None:
    from coadapt_lab.learn.learner import Learner
    from coadapt_lab.project.directory import open_project

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    started = time.perf_counter()
    learner = Learner.open(open_project(root))
    elapsed = time.perf_counter() - started
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(f"transitions rebuilt: {learner.replay.n_transitions}")
    print(f"open + rebuild: {elapsed:.2f} s  (target < 3 s)")
    print(
        f"peak memory of the process: {peak / 1024:.0f} MiB, of which rebuild {(peak - before) / 1024:.0f} MiB  (target < 1024 MiB)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--transitions", type=int, default=1_000_000)
    parser.add_argument("--measure", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        measure(args.measure)
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "lab"
        started = time.perf_counter()
        build(root, args.transitions)
        print(f"stored {args.transitions} transitions in {time.perf_counter() - started:.1f} s")
        subprocess.run([sys.executable, __file__, "--measure", str(root)], check=True)


if __name__ == "__main__":
    main()
