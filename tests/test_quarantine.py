"""Undoing an import (issue 21): `episode quarantine/restore/remove` take an episode out of the
replay buffers, the evaluations and the networks, as if it had never been stored."""

import json

import pytest
import torch
from conftest import assert_user_error, run_cli
from test_ingest import small, trials

from coadapt_lab.episodes.episode_file import write_episode_file
from coadapt_lab.learn.learner import Learner
from coadapt_lab.project.directory import init_project, open_project, start_design
from coadapt_lab.trials.ingest import import_files
from coadapt_lab.trials.quarantine import quarantine, remove, restore


@pytest.fixture(scope="module")
def episode_files(tmp_path_factory):
    """Four training episodes of the simulated Daisy, as files a lab would import."""
    folder = tmp_path_factory.mktemp("episodes")
    with init_project(folder / "scratch", robot="daisy", seed=0, preset="quick") as project:
        project = small(project, schedule__eval_every=0)
        start_design(project, project.design_space.original().as_dict(), "initial")
        trials_report = trials(project, 4)
        paths = []
        for entry in trials_report.episodes:
            path = folder / f"trial-{entry['id']}.npz"
            write_episode_file(
                path, project.store.episode(entry["id"]), {"robot": "daisy", "design_id": 1}, 20.0
            )
            paths.append(path)
        project.close()
    return paths


def _lab(root):
    project = small(init_project(root, robot="daisy", seed=5, preset="quick"), schedule__eval_every=0)
    start_design(project, project.design_space.original().as_dict(), "initial")
    return project


def _networks(project) -> dict[str, torch.Tensor]:
    learner = Learner.open(project)
    learner.catch_up()
    return {
        f"{part}.{k}": v
        for part, net in (("population", learner.agent.population), ("individual", learner.agent.individual))
        for k, v in net.actor.state_dict().items()
    } | {"transitions": torch.tensor(learner.replay.n_transitions)}


def test_a_quarantined_episode_leaves_the_networks_as_if_never_imported(tmp_path, episode_files):
    with _lab(tmp_path / "clean") as clean:
        import_files(clean, [p for i, p in enumerate(episode_files) if i != 2], train=True)
        expected = _networks(clean)
    with _lab(tmp_path / "bad") as lab:
        report = import_files(lab, episode_files, train=True)
        bad_id = report.imported[2][1]
        before = _networks(lab)
        change = quarantine(lab, bad_id, "mocap glitch")
        assert change.dropped_checkpoints and change.episodes_to_train >= 1
        assert not any((lab.networks_dir / name).exists() for name in change.dropped_checkpoints)
        assert bad_id not in {e.id for e in lab.store.episode_summaries()}
        assert lab.store.quarantined(bad_id)[0]["quarantine_reason"] == "mocap glitch"
        after = _networks(lab)
    assert after["transitions"] < before["transitions"]
    assert after.keys() == expected.keys()
    for name in expected:
        assert torch.equal(after[name], expected[name]), name


def test_restore_brings_the_episode_back_and_trains_on_it_again(tmp_path, episode_files):
    with _lab(tmp_path / "lab") as lab:
        ids = [e for _, e in import_files(lab, episode_files, train=True).imported]
        before = _networks(lab)
        quarantine(lab, ids[1], "checking")
        change = restore(lab, ids[1])
        assert change.episodes_to_train >= 3  # the restored one, those after it (and before, if pruned)
        assert [e.id for e in lab.store.episode_summaries()] == ids
        after = _networks(lab)
        assert Learner.open(lab).untrained_episodes() == []  # every episode had its round again
    assert after["transitions"] == before["transitions"]
    assert after.keys() == before.keys()


def test_keep_networks_leaves_the_checkpoints_alone(tmp_path, episode_files):
    with _lab(tmp_path / "lab") as lab:
        ids = [e for _, e in import_files(lab, episode_files, train=True).imported]
        checkpoints = lab.store.checkpoints("agent")
        change = quarantine(lab, ids[0], "", keep_networks=True)
        assert change.networks_kept and lab.store.checkpoints("agent") == checkpoints
        assert Learner.open(lab).untrained_episodes() == []


def test_the_cli_quarantines_lists_refuses_a_reimport_and_removes_for_good(tmp_path, episode_files):
    with _lab(tmp_path / "lab") as lab:
        root = str(lab.root)
    first = run_cli("ingest-episodes", *map(str, episode_files[:2]), "-p", root, "--no-record")
    assert first.returncode == 0, first.stderr
    result = run_cli("episode", "quarantine", "2", "--reason", "foot slipped off the mat", "-p", root)
    assert result.returncode == 0, result.stderr
    assert "episode-0002 quarantined; 1 checkpoint trained on it was dropped" in result.stdout
    listed = json.loads(run_cli("episode", "list", "--quarantined", "--json", "-p", root).stdout)
    assert [(r["id"], r["quarantine_reason"]) for r in listed] == [(2, "foot slipped off the mat")]
    assert [r["id"] for r in json.loads(run_cli("episode", "list", "--json", "-p", root).stdout)] == [1]

    again = run_cli("ingest-episodes", str(episode_files[1]), "-p", root, "--no-record")
    assert "already quarantined as episode-0002" in again.stdout

    before = (lab.root / "coadapt.db").read_bytes()
    assert_user_error(run_cli("episode", "remove", "2", "-p", root), "--yes", "episode-0002")
    assert_user_error(run_cli("episode", "quarantine", "9", "-p", root), "episode-0009 does not exist")
    assert_user_error(run_cli("episode", "restore", "1", "-p", root), "episode-0001 is not quarantined")
    assert (lab.root / "coadapt.db").read_bytes() == before

    assert run_cli("episode", "remove", "2", "--yes", "-p", root).returncode == 0
    assert json.loads(run_cli("episode", "list", "--quarantined", "--json", "-p", root).stdout) == []
    third = run_cli("ingest-episodes", str(episode_files[1]), "-p", root, "--no-record", "--no-train")
    assert "as episode-0003" in third.stdout  # a removed episode's id is never reused
    with open_project(root) as project:
        events = [e["command"] for e in project.store.events()]
    assert {"episode quarantine", "episode remove"} <= set(events)


def test_removing_an_evaluation_changes_the_headline_but_not_the_networks(tmp_path):
    with _lab(tmp_path / "lab") as lab:
        lab = small(lab, schedule__eval_every=1)
        trials(lab, 1)
        evaluation = next(e for e in lab.store.episode_summaries() if e.purpose == "eval")
        checkpoints = lab.store.checkpoints("agent")
        change = remove(lab, evaluation.id, "camera bumped")
        assert change.dropped_checkpoints == [] and lab.store.checkpoints("agent") == checkpoints
        assert lab.store.best_evaluations() == {}
        assert lab.store.db["removed_episodes"].count == 1
