"""`study report`: the paper's comparison (its Fig. 4 and 5) for a study's strategies.

From the members' own stores: per strategy and design index (the k-th design of the schedule),
the mean and sample standard deviation over seeds of each design's best deterministic
evaluation (forward distance and return); per strategy, the simulated episodes and the wall time
spent choosing designs (the proposer's own record of each design); and the designs chosen, on
the PCA plane of the scaled design space, coloured by strategy. Written as PNGs, study.md and
(with --json) the same numbers.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from coadapt_lab.errors import LabError  # noqa: E402
from coadapt_lab.files import atomic_write_bytes  # noqa: E402
from coadapt_lab.project.directory import Project, best_evaluation_report  # noqa: E402
from coadapt_lab.propose.schedule import finished_designs  # noqa: E402
from coadapt_lab.review.report import pca_plane, save_figure  # noqa: E402
from coadapt_lab.studies.study import Study  # noqa: E402

STRATEGY_COLOR = {"q": "tab:orange", "sim": "tab:blue", "random": "tab:gray"}
SEED_MARKERS = "osD^vP*X"


def member_figures(study: Study) -> list[dict[str, Any]]:
    """Per member: its designs in schedule order (up to the study's), each with its best
    evaluation, the proposer's seconds and simulated episodes, and its scaled vector."""
    found = []
    for member in study.members:
        with Project(member.path) as project:
            done = set(finished_designs(project))
            evaluations = best_evaluation_report(project.store, project.config.sim.control_hz)
            space = project.design_space
            designs = []
            for row in [r for r in project.store.designs() if r.id in done][: study.designs]:
                evaluation = evaluations.get(row.id)
                designs.append(
                    {
                        "design_id": row.id,
                        "origin": row.origin,
                        "forward_m": None if evaluation is None else evaluation["forward_m"],
                        "return": None if evaluation is None else evaluation["return"],
                        "selection_s": float(row.proposer.get("seconds", 0.0)),
                        "simulated_episodes": int(row.proposer.get("simulated_episodes", 0)),
                        "scaled": space.to_unit(space.from_mapping(row.effective_params).vector).tolist(),
                    }
                )
        found.append(
            {"member": member.name, "strategy": member.strategy, "seed": member.seed, "designs": designs}
        )
    return found


def _mean_std(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"mean": None, "std": None, "n": 0}
    array = np.asarray(values, dtype=float)
    return {
        "mean": float(array.mean()),
        "std": float(array.std(ddof=1)) if len(array) > 1 else 0.0,
        "n": len(array),
    }


def summarise(study: Study, members: list[dict[str, Any]]) -> dict[str, Any]:
    """The report's numbers: per strategy, per design index and in all."""
    strategies = {}
    for strategy in study.strategies:
        mine = [m for m in members if m["strategy"] == strategy]
        per_design = []
        for index in range(study.designs):
            reached = [m["designs"][index] for m in mine if len(m["designs"]) > index]
            per_design.append(
                {
                    "design_index": index + 1,
                    "forward_m": _mean_std([d["forward_m"] for d in reached if d["forward_m"] is not None]),
                    "return": _mean_std([d["return"] for d in reached if d["return"] is not None]),
                }
            )
        strategies[strategy] = {
            "seeds": [m["seed"] for m in mine],
            "per_design": per_design,
            "simulated_episodes": _mean_std(
                [sum(d["simulated_episodes"] for d in m["designs"]) for m in mine]
            ),
            "selection_s": _mean_std([sum(d["selection_s"] for d in m["designs"]) for m in mine]),
            "designs_done": [len(m["designs"]) for m in mine],
        }
    return {
        "study": str(study.root),
        "robot": study.robot,
        "designs": study.designs,
        "strategies": strategies,
    }


def write_study_report(study: Study, out_dir: Path) -> tuple[list[Path], dict[str, Any]]:
    if out_dir.exists() and not out_dir.is_dir():
        raise LabError(f"--out {out_dir}: is a file; expected a folder")
    members = member_figures(study)
    if not any(m["designs"] for m in members):
        raise LabError(
            f"{study.root}: no member has finished a design yet: run `coadapt-lab study run` first"
        )
    summary = summarise(study, members)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [
        save_figure(_evaluations_figure(study, summary), out_dir / "best_evaluation_per_design.png"),
        save_figure(_cost_figure(study, summary), out_dir / "design_selection_cost.png"),
        save_figure(_designs_figure(study, members), out_dir / "designs_chosen.png"),
    ]
    atomic_write_bytes(out_dir / "study.json", json.dumps({**summary, "members": members}, indent=2).encode())
    written.append(out_dir / "study.json")
    markdown = out_dir / "study.md"
    atomic_write_bytes(markdown, _markdown(study, summary, written).encode())
    written.append(markdown)
    return written, summary


def _evaluations_figure(study: Study, summary: dict[str, Any]) -> Any:
    figure, axes = plt.subplots(1, 2, figsize=(11, 4))
    n_initial = _initial_count(study)
    for ax, key, label in ((axes[0], "forward_m", "forward distance (m)"), (axes[1], "return", "return")):
        for strategy, found in summary["strategies"].items():
            rows = [r for r in found["per_design"] if r[key]["n"]]
            x = np.array([r["design_index"] for r in rows])
            mean = np.array([r[key]["mean"] for r in rows])
            std = np.array([r[key]["std"] for r in rows])
            color = STRATEGY_COLOR.get(strategy, "tab:purple")
            ax.plot(x, mean, "o-", color=color, label=f"{strategy} ({len(found['seeds'])} seeds)")
            ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.2)
        ax.axvspan(0.5, n_initial + 0.5, color="0.9", zorder=0)
        ax.set_xlabel("design index (shaded: the initial designs every strategy shares)")
        ax.set_ylabel(f"best evaluation: {label}")
        ax.set_xticks(range(1, study.designs + 1))
    axes[0].legend()
    figure.suptitle(f"{study.robot}: best deterministic evaluation per design, mean ± std over seeds")
    return figure


def _cost_figure(study: Study, summary: dict[str, Any]) -> Any:
    figure, axes = plt.subplots(1, 2, figsize=(9, 3.5))
    names = list(summary["strategies"])
    colors = [STRATEGY_COLOR.get(s, "tab:purple") for s in names]
    for ax, key, label in (
        (axes[0], "simulated_episodes", "simulated episodes for design selection"),
        (axes[1], "selection_s", "wall time of design selection (s)"),
    ):
        means = [summary["strategies"][s][key]["mean"] or 0.0 for s in names]
        stds = [summary["strategies"][s][key]["std"] or 0.0 for s in names]
        ax.bar(names, means, yerr=stds, color=colors, capsize=4)
        ax.set_ylabel(label)
    figure.suptitle("What choosing the designs cost, per member (mean ± std over seeds)")
    figure.tight_layout()
    return figure


def _designs_figure(study: Study, members: list[dict[str, Any]]) -> Any:
    points = [(m, d) for m in members for d in m["designs"]]
    _, _, coords = pca_plane(np.array([d["scaled"] for _, d in points]))
    figure, ax = plt.subplots(figsize=(7, 5.5))
    seeds = sorted({m["seed"] for m in members})
    for (member, design), (x, y) in zip(points, coords):
        initial = design["origin"] == "initial"
        color = "0.6" if initial else STRATEGY_COLOR.get(member["strategy"], "tab:purple")
        marker = SEED_MARKERS[seeds.index(member["seed"]) % len(SEED_MARKERS)]
        ax.scatter(x, y, color=color, marker=marker, s=60, edgecolor="white", zorder=3)
    for strategy in study.strategies:
        ax.scatter([], [], color=STRATEGY_COLOR.get(strategy, "tab:purple"), label=strategy)
    ax.scatter([], [], color="0.6", label="initial (shared)")
    for seed in seeds:
        ax.scatter(
            [],
            [],
            color="black",
            marker=SEED_MARKERS[seeds.index(seed) % len(SEED_MARKERS)],
            label=f"seed {seed}",
        )
    ax.legend(fontsize=8)
    ax.set_xlabel("principal component 1 (scaled design space)")
    ax.set_ylabel("principal component 2")
    ax.set_title("Designs chosen, by strategy")
    return figure


def _initial_count(study: Study) -> int:
    with Project(study.members[0].path) as project:
        return project.config.schedule.n_initial_designs


def _cell(stat: dict[str, Any], digits: int = 2) -> str:
    return (
        "-"
        if stat["mean"] is None
        else f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f} (n={stat['n']})"
    )


def _markdown(study: Study, summary: dict[str, Any], figures: list[Path]) -> str:
    names = list(summary["strategies"])
    lines = [
        f"# Study {study.root.name}: {study.robot}, strategies {', '.join(names)}, seeds "
        f"{', '.join(map(str, study.seeds))}",
        "",
        f"Preset {study.preset}, {study.designs} designs per member; mean ± sample standard deviation "
        "over seeds; an evaluation is the deterministic policy's best on that design.",
        "",
        "## Best evaluation per design: forward distance (m)",
        "",
        "| design | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for index in range(study.designs):
        cells = [_cell(summary["strategies"][s]["per_design"][index]["forward_m"], 3) for s in names]
        lines.append(f"| {index + 1} | " + " | ".join(cells) + " |")
    lines += ["", "## Best evaluation per design: return", "", "| design | " + " | ".join(names) + " |"]
    lines.append("|---|" + "---|" * len(names))
    for index in range(study.designs):
        cells = [_cell(summary["strategies"][s]["per_design"][index]["return"]) for s in names]
        lines.append(f"| {index + 1} | " + " | ".join(cells) + " |")
    lines += ["", "## What choosing the designs cost (per member)", ""]
    lines += [
        "| strategy | simulated episodes | wall time (s) | designs done per seed |",
        "|---|---|---|---|",
    ]
    for s in names:
        found = summary["strategies"][s]
        lines.append(
            f"| {s} | {_cell(found['simulated_episodes'], 0)} | {_cell(found['selection_s'], 1)} | "
            f"{', '.join(map(str, found['designs_done']))} |"
        )
    lines += ["", *(f"![{p.stem}]({p.name})" for p in figures if p.suffix == ".png"), ""]
    return "\n".join(lines)
