"""Does the learner learn to walk? The paper preset's SAC and schedule on the simulated Daisy, one
project per seed, with a deterministic evaluation every K training episodes.

    python bench/learn_to_walk.py [--seeds 0,1,2] [--episodes 150] [--eval-every 10]
                                  [--design stock|NAME=VALUE,...] [--jobs 2] [--out DIR]
                                  [--set SECTION.KEY=VALUE ...]

Prints, per evaluation: forward distance in the episode (m), heading change (rad), mean and
minimum chassis height (m), episode length (steps), return, and whether it fell. Target
(issue 13): on the stock design at least 1.0 m forward in 10 s with at most 0.3 rad of heading
change by episode 150, on at least 2 of 3 seeds. `--updates I,P` shrinks the updates per episode
for a quick look; the figures that count use the paper's 1000 + 250. Hours at the full budget:
run it in the background.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

TARGET_FORWARD_M = 1.0
TARGET_HEADING_RAD = 0.3


def _configure(project_root: Path, args: argparse.Namespace) -> None:
    """Rewrite coadapt.toml with the benchmark's evaluation interval (and any --updates, --set)."""
    import tomllib

    from coadapt_lab.config import parse_config, read_config, to_toml

    path = project_root / "coadapt.toml"
    config = read_config(path)
    config = replace(config, schedule=replace(config.schedule, eval_every=args.eval_every))
    if args.updates is not None:
        individual, population = args.updates
        config = replace(
            config,
            schedule=replace(
                config.schedule,
                individual_updates_per_episode=individual,
                population_updates_per_episode=population,
            ),
        )
    for setting in args.set:  # SECTION.KEY=VALUE, the value in TOML syntax
        name, value = setting.split("=", 1)
        section, key = name.split(".", 1)
        try:
            parsed = tomllib.loads(f"value = {value}")["value"]
        except tomllib.TOMLDecodeError:  # a bare word: a string (sac.compile=off)
            parsed = value
        config = replace(config, **{section: replace(getattr(config, section), **{key: parsed})})
    text = to_toml(config)
    path.write_text(to_toml(parse_config(text, path)))  # checked like a lab's own edit


def run_seed(seed: int, args: argparse.Namespace, root: Path) -> list[dict[str, Any]]:
    import torch

    torch.set_num_threads(args.threads)
    from coadapt_lab.adapters.registry import open_adapter
    from coadapt_lab.ingest import run_trials
    from coadapt_lab.project import Project, init_project, start_design
    from coadapt_lab.tasks import WalkForward

    project_root = root / f"seed{seed}"
    init_project(project_root, "daisy", seed, "paper").close()
    _configure(project_root, args)
    project = Project(project_root)
    space = project.design_space
    design = space.from_mapping(args.design, base=space.original())
    start_design(project, design.as_dict(), "initial")
    adapter = open_adapter("daisy-sim", "daisy", project.config.sim)
    task, rows = WalkForward(), []
    started = time.perf_counter()

    def on_stored(episode_id: int, design_id: int, episode: Any) -> None:
        if episode.purpose != "eval":
            return
        walk = task.summary(episode.base_poses)
        n_train = project.store.counts()[design_id][0]
        row = {
            "seed": seed,
            "train_episodes": n_train,
            "forward_m": round(walk.forward_m, 3),
            "heading_change_rad": round(walk.heading_change_rad, 3),
            "mean_height_m": round(walk.mean_height_m, 3),
            "min_height_m": round(walk.min_height_m, 3),
            "steps": episode.n_steps,
            "return": round(episode.episode_return, 2),
            "fell": walk.fell,
            "wall_s": round(time.perf_counter() - started, 1),
        }
        rows.append(row)
        print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)

    try:
        with project.lock():
            run_trials(project, adapter, "daisy-sim", args.episodes, on_stored=on_stored)
    finally:
        adapter.close()
        project.close()
    return rows


def _parse_design(text: str) -> dict[str, float]:
    if text == "stock":
        return {}
    return {k: float(v) for k, v in (item.split("=") for item in text.split(","))}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--eval-every", type=int, default=10)
    parser.add_argument("--design", type=_parse_design, default={})
    parser.add_argument("--updates", type=lambda s: tuple(map(int, s.split(","))), default=None)
    parser.add_argument("--jobs", type=int, default=min(3, os.cpu_count() or 1))
    parser.add_argument("--out", type=Path, default=None, help="folder for the projects and results.json")
    parser.add_argument(
        "--threads", type=int, default=None, help="torch threads per seed (default: cores / jobs)"
    )
    parser.add_argument(
        "--set", action="append", default=[], help="SECTION.KEY=VALUE, a coadapt.toml override"
    )
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    args.threads = args.threads or max(1, (os.cpu_count() or 1) // min(args.jobs, len(seeds)))
    root = args.out or Path(tempfile.mkdtemp(prefix="learn-to-walk-"))
    root.mkdir(parents=True, exist_ok=True)
    print(f"projects in {root}; {len(seeds)} seeds, {args.episodes} episodes, eval every {args.eval_every}")
    with multiprocessing.get_context("spawn").Pool(min(args.jobs, len(seeds))) as pool:
        results = pool.starmap(run_seed, [(seed, args, root) for seed in seeds])
    (root / "results.json").write_text(json.dumps(results, indent=1))
    print("\nseed  best forward (m)  its heading change (rad)  at episode  fell")
    n_walking = 0
    for seed, rows in zip(seeds, results):
        upright = [r for r in rows if not r["fell"] and abs(r["heading_change_rad"]) <= TARGET_HEADING_RAD]
        best = max(upright, key=lambda r: r["forward_m"], default=None)
        if best is None:
            print(f"{seed:>4}  no upright evaluation within {TARGET_HEADING_RAD} rad of heading")
            continue
        n_walking += best["forward_m"] >= TARGET_FORWARD_M
        print(
            f"{seed:>4}  {best['forward_m']:>16.3f}  {best['heading_change_rad']:>24.3f}  "
            f"{best['train_episodes']:>10}  {best['fell']}"
        )
    print(
        f"seeds reaching {TARGET_FORWARD_M} m with at most {TARGET_HEADING_RAD} rad of heading change: "
        f"{n_walking} of {len(seeds)} (target: 2 of 3)"
    )


if __name__ == "__main__":
    main()
