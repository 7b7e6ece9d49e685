"""The main job end to end through `run` in a subprocess with a tiny budget: the project ends
with the designs, episodes, checkpoints, parts and recordings the budget implies; a kill -9
mid-way and a re-run give the same final counts; `report` writes non-blank PNGs and report.md."""

import signal
import time

import numpy as np
import pytest
from conftest import configure, run_cli, spawn_cli

from coadapt_lab.project.directory import init_project, open_project

N_DESIGNS, EPISODES = 2, 2  # the initial design, then an exploitation


@pytest.fixture
def tiny(tmp_path):
    with init_project(tmp_path / "lab", robot="daisy", seed=5, preset="quick") as project:
        configure(
            project,
            sim__episode_steps=10,
            sac__hidden_size=32,
            sac__batch_size=32,
            schedule__n_initial_designs=1,
            schedule__population_training_after_designs=0,
            schedule__episodes_initial_design=EPISODES,
            schedule__episodes_per_design=EPISODES,
            schedule__individual_updates_per_episode=4,
            schedule__population_updates_per_episode=4,
            schedule__population_policy_episodes=1,
            schedule__eval_every=0,
            proposal__min_episodes_to_exploit=2,
            proposal__pso_particles=30,
            proposal__pso_iterations=5,
        ).close()
    return tmp_path / "lab"


def counts(root):
    with open_project(root) as project:
        summaries = project.store.episode_summaries()
        designs = project.store.designs()
        return {
            "designs": [(d.id, d.origin) for d in designs if d.status != "abandoned"],
            "train_episodes": sorted((s.design_id, s.id) for s in summaries if s.purpose == "train"),
            "parts": sorted(p.name for p in (root / "parts").iterdir()),
            "recordings": sorted(str(p.relative_to(root)) for p in (root / "recordings").rglob("*.rrd")),
            "checkpoints": len(project.store.checkpoints("agent")),
            "untrained": [s.id for s in summaries if s.id > _last_trained(project)],
        }


def _last_trained(project):
    rows = project.store.checkpoints("agent")
    return rows[0]["after_episode_id"] if rows else 0


@pytest.mark.slow  # three runs of the main job (one killed) exporting Daisy's parts, and a report
def test_run_completes_the_budget_and_a_kill_and_rerun_end_the_same(tiny, tmp_path):
    import shutil

    shutil.copytree(tiny, tmp_path / "twin")
    result = run_cli("run", "--designs", str(N_DESIGNS), "-p", str(tiny))
    assert result.returncode == 0, result.stderr
    straight = counts(tiny)
    assert [origin for _, origin in straight["designs"]] == ["initial", "exploit"]
    assert len(straight["train_episodes"]) == N_DESIGNS * EPISODES
    assert straight["parts"] == ["design-0001", "design-0002"]
    assert len(straight["recordings"]) == N_DESIGNS * EPISODES + 1  # every episode, and proposals.rrd
    assert straight["untrained"] == [] and straight["checkpoints"] >= 2

    twin = tmp_path / "twin"
    process = spawn_cli("run", "--designs", str(N_DESIGNS), "-p", str(twin))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line or "design-0002" in line:
            break
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    again = run_cli("run", "--designs", str(N_DESIGNS), "-p", str(twin))
    assert again.returncode == 0, again.stderr
    resumed = counts(twin)
    for key in ("designs", "train_episodes", "parts", "recordings", "untrained"):
        assert resumed[key] == straight[key], key

    report = run_cli("report", "-p", str(tiny))
    assert report.returncode == 0, report.stderr
    folder = tiny / "report"
    from matplotlib.image import imread

    for name in (
        "best_evaluation_per_design.png",
        "learning_curves.png",
        "design_parameters.png",
        "design_space.png",
    ):
        path = folder / name
        assert path.stat().st_size > 10_000, name
        pixels = imread(path)
        assert pixels.shape[0] > 200 and pixels.shape[1] > 300, name
        assert np.std(pixels[..., :3]) > 0.05, name  # not blank
        assert f"({name})" in (folder / "report.md").read_text()
    assert "design-0002" in (folder / "report.md").read_text()
