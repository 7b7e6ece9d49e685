"""`coadapt-lab report`: the plots a lab puts in a group meeting, and report.md linking them.

- best_evaluation_per_design.png: each design's best deterministic evaluation in the order tested
  (forward distance and return), marked by origin, hollow where every evaluation fell (the
  paper's Fig. 4 style; a training episode's return is never the headline);
- learning_curves.png: training returns per episode of each design (evaluations as markers);
- design_parameters.png: every design parameter over the designs tested;
- design_space.png: the first two principal components of the tested designs (scaled), coloured
  by the population critic's predicted objective on a grid over that plane, tested designs
  marked by origin and numbered (the paper's Fig. 7).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from coadapt_lab.errors import LabError  # noqa: E402
from coadapt_lab.files import atomic_write_bytes  # noqa: E402
from coadapt_lab.project.directory import Project, best_evaluation_report, headline  # noqa: E402

ORIGIN_STYLE = {
    "initial": ("tab:gray", "s"),
    "exploit": ("tab:orange", "o"),
    "explore": ("black", "^"),
    "manual": ("tab:blue", "D"),
    "baseline": ("tab:green", "v"),
}
GRID = 40  # points per axis of the design-space view


def write_report(project: Project, out_dir: Path) -> list[Path]:
    """Write the PNGs and report.md into out_dir; returns the files written."""
    if out_dir.exists() and not out_dir.is_dir():
        raise LabError(f"--out {out_dir}: is a file; expected a folder")
    store = project.store
    designs = [d for d in store.designs() if d.status != "abandoned"]
    summaries = store.episode_summaries()
    tested = [d for d in designs if any(s.design_id == d.id for s in summaries)]
    if not tested:
        raise LabError("nothing to report yet: no design has episodes (run ingest-episodes or run)")
    out_dir.mkdir(parents=True, exist_ok=True)
    evaluations = best_evaluation_report(store, project.config.sim.control_hz)
    figures = {
        "best_evaluation_per_design.png": _best_evaluations(tested, evaluations),
        "learning_curves.png": _learning_curves(tested, summaries),
        "design_parameters.png": _parameters(project, tested),
        "design_space.png": _design_space(project, tested),
    }
    written = []
    for name, figure in figures.items():
        written.append(save_figure(figure, out_dir / name))
    written.append(_markdown(project, tested, summaries, evaluations, out_dir, list(figures)))
    return written


def save_figure(figure: Any, path: Path) -> Path:
    from io import BytesIO

    buffer = BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight", metadata={"Software": None})
    plt.close(figure)
    atomic_write_bytes(path, buffer.getvalue())
    return path


def _legend_by_origin(ax: Any, origins: set[str]) -> None:
    for origin in sorted(origins):
        color, marker = ORIGIN_STYLE.get(origin, ("tab:purple", "x"))
        ax.scatter([], [], color=color, marker=marker, label=origin)
    ax.legend(loc="best", fontsize=8)


def _best_evaluations(tested: list[Any], evaluations: dict[int, dict[str, Any]]) -> Any:
    figure, axes = plt.subplots(1, 2, figsize=(11, 4))
    rated = [(i, row, evaluations[row.id]) for i, row in enumerate(tested, start=1) if row.id in evaluations]
    for ax, key, label in (
        (axes[0], "forward_m", "forward distance of the best evaluation (m)"),
        (axes[1], "return", "return of the best evaluation"),
    ):
        points = [(i, row, e[key], e["fell"]) for i, row, e in rated if e[key] is not None]
        for i, row, value, fell in points:
            color, marker = ORIGIN_STYLE.get(row.origin, ("tab:purple", "x"))
            face = "none" if fell else color
            ax.scatter(i, value, edgecolors=color, facecolors=face, marker=marker, s=60, zorder=3)
            ax.annotate(str(row.id), (i, value), textcoords="offset points", xytext=(4, 4), fontsize=7)
        standing = [(i, value) for i, _, value, fell in points if not fell]
        if standing:
            xs, ys = zip(*standing)
            ax.step(xs, np.maximum.accumulate(ys), where="post", color="tab:red", lw=1, label="best so far")
        _legend_by_origin(ax, {d.origin for d in tested})
        ax.set_xticks(range(1, len(tested) + 1))
        ax.set_xlabel("design, in the order tested (hollow: every evaluation fell)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    figure.suptitle("Best deterministic evaluation per design")
    return figure


def _learning_curves(tested: list[Any], summaries: list[Any]) -> Any:
    figure, ax = plt.subplots(figsize=(7, 4))
    colors = plt.get_cmap("viridis")(np.linspace(0, 1, max(len(tested), 2)))
    for color, row in zip(colors, tested):
        mine = [s for s in summaries if s.design_id == row.id]
        train = [s.episode_return for s in mine if s.purpose == "train"]
        ax.plot(range(1, len(train) + 1), train, color=color, lw=1.2, label=row.label)
        evals, position = [], 0
        for s in mine:
            position += s.purpose == "train"
            if s.purpose == "eval":
                evals.append((position, s.episode_return))
        if evals:
            ax.scatter(*zip(*evals), color=color, marker="*", s=50)
    ax.set_xlabel("training episode on the design (stars: deterministic evaluations)")
    ax.set_ylabel("episode return")
    ax.set_title("Learning curves")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return figure


def _parameters(project: Project, tested: list[Any]) -> Any:
    space = project.design_space
    n = space.dim
    columns = 3
    rows = -(-n // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(10, 2.4 * rows), sharex=True, squeeze=False)
    order = np.arange(1, len(tested) + 1)
    for k, p in enumerate(space.parameters):
        ax = axes[k // columns][k % columns]
        scale, unit = p.display_scale
        values = [d.effective_params[p.name] * scale for d in tested]
        ax.plot(order, values, color="0.6", lw=0.8)
        for i, (row, value) in enumerate(zip(tested, values), start=1):
            color, marker = ORIGIN_STYLE.get(row.origin, ("tab:purple", "x"))
            ax.scatter(i, value, color=color, marker=marker, s=25, zorder=3)
        ax.set_title(f"{p.name} ({unit})", fontsize=9)
        ax.set_ylim(p.low * scale, p.high * scale)
        ax.grid(alpha=0.3)
    for k in range(n, rows * columns):
        axes[k // columns][k % columns].axis("off")
    figure.suptitle("Design parameters over the designs tested")
    figure.supxlabel("design, in the order tested")
    return figure


def pca_plane(scaled: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, (2, d) principal directions, (n, 2) coordinates) of (n, d) scaled designs; the
    first two axes of the space where the designs do not spread."""
    mean = scaled.mean(axis=0)
    centred = scaled - mean
    dim = scaled.shape[1]
    if len(scaled) >= 2 and np.linalg.matrix_rank(centred) >= 1:
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        components = np.vstack([vt[:2], np.zeros((2, dim))])[:2]
    else:
        components = np.eye(dim)[:2]
    return mean, components, centred @ components.T


def _design_space(project: Project, tested: list[Any]) -> Any:
    """PCA plane of the tested designs, coloured by the critic's Eq. 5 objective."""
    from coadapt_lab.learn.learner import Learner
    from coadapt_lab.propose.objective import QObjective

    space = project.design_space
    scaled = np.array([space.to_unit(space.from_mapping(d.effective_params).vector) for d in tested])
    mean, components, coords = pca_plane(scaled)
    figure, ax = plt.subplots(figsize=(7, 5.5))
    span = max(float(np.abs(coords).max()) * 1.3, 0.5)
    axis = np.linspace(-span, span, GRID)
    u, v = np.meshgrid(axis, axis)
    plane = mean + np.stack([u.ravel(), v.ravel()], axis=1) @ components
    learner = Learner.open(project)
    states, _ = learner.replay.start_states()
    if learner.agent.population.n_updates and len(states):
        rng = np.random.default_rng(project.seed)
        chosen = states[np.sort(rng.choice(len(states), min(32, len(states)), replace=False))]
        objective = QObjective(learner.agent.population, chosen, lambda x: x, torch.float32)
        values = objective(np.clip(plane, -1, 1)).reshape(GRID, GRID)
        mesh = ax.contourf(u, v, values, levels=20, cmap="viridis")
        figure.colorbar(mesh, ax=ax, label="predicted objective (population critic, Eq. 5)")
    else:
        ax.text(0.5, 0.95, "no trained population critic yet", transform=ax.transAxes, ha="center")
    for row, (x, y) in zip(tested, coords):
        color, marker = ORIGIN_STYLE.get(row.origin, ("tab:purple", "x"))
        ax.scatter(x, y, color=color, marker=marker, s=70, edgecolor="white", zorder=3)
        ax.annotate(str(row.id), (x, y), textcoords="offset points", xytext=(5, 5), color="white", fontsize=8)
    _legend_by_origin(ax, {d.origin for d in tested})
    ax.set_xlabel("principal component 1 (scaled design space)")
    ax.set_ylabel("principal component 2")
    ax.set_title("Design space: tested designs over the critic's objective")
    return figure


def _markdown(
    project: Project,
    tested: list[Any],
    summaries: list[Any],
    evaluations: dict[int, dict[str, Any]],
    out_dir: Path,
    images: list[str],
) -> Path:
    space = project.design_space
    lines = [
        f"# Co-adaptation report: {project.root.name}",
        "",
        f"Robot {project.config.project.robot}, seed {project.seed}, preset {project.config.project.preset}; "
        f"{len(tested)} designs tested, {sum(s.purpose == 'train' for s in summaries)} training episodes.",
        "",
    ]
    titles = {
        "best_evaluation_per_design.png": "Best evaluation per design",
        "learning_curves.png": "Learning curves",
        "design_parameters.png": "Design parameters",
        "design_space.png": "Design space",
    }
    for name in images:
        lines += [f"## {titles[name]}", "", f"![{titles[name]}]({name})", ""]
    header = [
        "design",
        "origin",
        "status",
        "episodes",
        "best evaluation",
        "predicted",
        "values",
        *space.names,
    ]
    lines += ["## Designs", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in tested:
        mine = [s for s in summaries if s.design_id == row.id]
        design = space.from_mapping(row.effective_params)
        predicted = "-" if row.predicted_objective is None else f"{row.predicted_objective:.3f}"
        cells = [
            row.label,
            row.origin,
            row.status,
            str(sum(s.purpose == "train" for s in mine)),
            headline(evaluations.get(row.id)),
            predicted,
            "as built" if row.as_built is not None else "proposed",
            *[shown for _, shown in design.display()],
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Values are the prototype as measured where one was recorded (as built), else the proposal.",
    ]
    singles = [
        f"- {row.label}: "
        + ", ".join(f"{target} = {value:.4g}" for target, value in sorted(row.as_built_settings.items()))
        for row in tested
        if row.as_built_settings
    ]
    if singles:
        lines += ["", "Measured leg by leg (m, rad; the values above are each pair's mean):", "", *singles]
    dropped = [row for row in project.store.designs() if row.status in ("infeasible", "abandoned")]
    if dropped:
        lines += [
            "",
            "## Infeasible and abandoned designs",
            "",
            "| design | status | reason |",
            "|---|---|---|",
        ]
        lines += [f"| {row.label} | {row.status} | {row.status_reason or '-'} |" for row in dropped]
    path = out_dir / "report.md"
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())
    return path
