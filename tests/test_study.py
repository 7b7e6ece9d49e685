"""Simulated studies on a local Ray (issue 15): a tiny study of 2 strategies x 2 seeds x 2
designs, its report against the members' own stores, a run killed mid-way that resumes, a member
that fails while the others go on, the bad input a lab can give, and the simulation baseline's
rollouts on Ray actors against the serial path."""

import json
import os
import shutil
import signal
import socket
import subprocess
import time

import numpy as np
import pytest
import torch
from conftest import CLI, assert_user_error, cli_env, run_cli

from coadapt_lab.errors import LabError
from coadapt_lab.project.directory import Project, best_evaluation_report, init_project, open_project
from coadapt_lab.propose.proposer import ProposalOptions, propose_next
from coadapt_lab.propose.schedule import finished_designs
from coadapt_lab.ray_session import check_joinable, check_reachable, cluster_address
from coadapt_lab.studies.runner import run_member
from coadapt_lab.studies.study import open_study
from coadapt_lab.trials.main_job import run_coadaptation

# every budget at its smallest: the machinery, not the learning
TINY = {
    "schedule.n_initial_designs": "1",
    "schedule.population_training_after_designs": "0",
    "schedule.episodes_initial_design": "2",
    "schedule.episodes_per_design": "2",
    "schedule.individual_updates_per_episode": "20",
    "schedule.population_updates_per_episode": "10",
    "schedule.eval_every": "2",
    "schedule.population_policy_episodes": "1",
    "proposal.min_episodes_to_exploit": "1",
    "proposal.pso_particles": "50",
    "proposal.pso_iterations": "5",
    "proposal.sim_particles": "4",
    "proposal.sim_iterations": "2",
    "sim.episode_steps": "20",
    "sac.hidden_size": "32",
    "sac.batch_size": "32",
}
SETTINGS = [arg for key, value in TINY.items() for arg in ("--set", f"{key}={value}")]


def init_tiny(folder, strategies="q,sim", seeds="0,1"):
    """A study of the Hopper: the machinery is the same for every robot, and a planar robot's
    members need no parts exported (2 s a design of Daisy's) on the CPUs Ray shares out."""
    result = run_cli(
        "study", "init", str(folder), "--robot", "hopper", "--strategies", strategies, "--seeds", seeds,
        "--preset", "quick", "--designs", "2", *SETTINGS,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return open_study(folder)


def ray_heads():
    """PIDs of the Ray clusters' own processes on this machine (another user's included)."""
    found = subprocess.run(["pgrep", "-f", "raylet|gcs_server"], capture_output=True, text=True)
    return set(found.stdout.split())


def kill_when_a_member_is_half_way(study):
    """Start `study run`, SIGKILL it (the driver and all it started) once a member has stored an
    episode of an unfinished co-adaptation; returns each member's stored episode ids then."""
    run = subprocess.Popen(
        [*CLI, "study", "run", str(study.root)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=cli_env(), start_new_session=True,
    )  # fmt: skip
    deadline = time.monotonic() + 600
    started = False
    while time.monotonic() < deadline and not started:
        time.sleep(0.2)  # a Hopper member stores its six episodes within a few seconds
        for member in study.members:
            with Project(member.path) as project:
                if project.store.episode_summaries() and len(finished_designs(project)) < 2:
                    started = True
    assert started, "no member stored an episode in time"
    os.killpg(run.pid, signal.SIGKILL)
    run.wait()
    kill_the_rest_of_the_run(study, run.pid)
    kept = {}
    for member in study.members:
        with Project(member.path) as project:
            kept[member.name] = [e.id for e in project.store.episode_summaries()]
    return kept


def session_processes(session: int) -> list[int]:
    """PIDs of the live processes of a session (its leader's PID): what a run started and every
    process those started, Ray's raylet and workers included, unless one left the session."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                fields = open(f"/proc/{entry}/stat").read().rpartition(")")[2].split()
            except OSError:
                continue  # gone meanwhile
            if int(fields[3]) == session and fields[0] != "Z":  # the session id; not a zombie
                found.append(int(entry))
    return found


def kill_the_rest_of_the_run(study, session: int, timeout=30.0):
    """Ray's workers die with their raylet, some seconds after the driver's group (up to a minute
    on a busy 2-core machine); until then a worker may take its member's lock again, beside which
    `study run` rightly refuses to start. The whole session of the killed run is killed here, and
    any process its members' lock files name (a Ray worker can leave the session: one clean-clone
    run found a member still locked after the session was gone), as a machine's crash would take
    them: the test is of the resume, not of how fast Ray cleans up."""
    deadline = time.monotonic() + timeout
    while pids := session_processes(session):
        assert time.monotonic() < deadline, f"processes of the killed run live on: {pids}"
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.1)
    for member in study.members:  # a worker that left the session (Ray's can) holds its member's lock
        while (holder := _lock_holder(member.path)) is not None:
            assert time.monotonic() < deadline, f"{member.name} is still locked by {holder}"
            if holder.isdigit():  # the PID the lock file names: a process of the killed run
                try:
                    os.kill(int(holder), signal.SIGKILL)
                except ProcessLookupError:
                    pass
            time.sleep(0.1)


def _lock_holder(root) -> str | None:
    with Project(root) as project:
        return project.locked_by()


def make_q_seed1_fail(study):
    """Its critic is never trained, so its first proposal is refused."""
    failing = study.member("q-seed1").path / "coadapt.toml"
    failing.write_text(
        failing.read_text().replace(
            "population_training_after_designs = 0", "population_training_after_designs = 5"
        )
    )


@pytest.mark.slow  # local Ray starts twice and two tiny co-adaptations on two CPUs, one run killed
def test_a_tiny_study_survives_a_kill_and_names_a_failed_member(tmp_path):
    # one strategy, two seeds: the kill, the resume and the failed member are the runner's,
    # whatever each member's strategy (both strategies' members run in the report's test below)
    study = init_tiny(tmp_path / "study", strategies="q", seeds="0,1")
    make_q_seed1_fail(study)
    kept = kill_when_a_member_is_half_way(study)
    assert any(ids and len(ids) < 6 for ids in kept.values())  # somebody really was cut off

    heads = ray_heads()
    result = run_cli("study", "run", str(study.root), timeout=900)  # continues where each stands
    assert result.returncode == 1, result.stderr
    assert "error: q-seed1: the population critic is untrained" in result.stderr
    assert "1 of 2 members done, 1 failed" in result.stdout
    assert ray_heads() <= heads  # the local Ray it started is gone with it
    for member in study.members:
        with Project(member.path) as project:
            ids = [e.id for e in project.store.episode_summaries()]
            assert ids[: len(kept[member.name])] == kept[member.name]  # nothing stored was redone
            if member.name != "q-seed1":
                assert len(finished_designs(project)) == 2

    status = json.loads(run_cli("study", "status", str(study.root), "--json").stdout)
    states = {m["member"]: m["state"] for m in status["members"]}
    assert states == {"q-seed0": "done", "q-seed1": "failed"}


def test_the_study_report_is_what_its_members_stored(tmp_path):
    """The report reads the members' stores, however they were run: here each member's Ray task
    body runs in this process (the run on Ray is the test above)."""
    study = init_tiny(tmp_path / "study")
    make_q_seed1_fail(study)
    for member in study.members:
        try:
            run_member(str(member.path), study.designs, torch.get_num_threads(), record=False)
        except LabError as error:
            assert member.name == "q-seed1" and "population critic is untrained" in str(error)
    status = json.loads(run_cli("study", "status", str(study.root), "--json").stdout)
    assert {m["member"]: m["state"] for m in status["members"]}["q-seed1"] == "failed"

    report = run_cli("study", "report", str(study.root), "--json")
    assert report.returncode == 0, report.stderr
    summary = json.loads(report.stdout)
    for name in ("best_evaluation_per_design.png", "design_selection_cost.png", "designs_chosen.png"):
        assert (study.root / "report" / name).stat().st_size > 10_000  # a drawn figure, not a blank
    assert "| design | q | sim |" in (study.root / "report" / "study.md").read_text()
    member = study.members[0]
    into_member = run_cli("study", "report", str(study.root), "--out", str(member.path / "networks"))
    assert_user_error(into_member, f"lies inside the study's own {member.name}")
    for strategy in ("q", "sim"):  # the numbers, recomputed from the members' stores
        members = [m for m in study.members if m.strategy == strategy]
        for index in range(2):
            forward, returns = [], []
            for member in members:
                with Project(member.path) as project:
                    done = finished_designs(project)
                    if len(done) > index:
                        best = best_evaluation_report(project.store, project.config.sim.control_hz)[
                            done[index]
                        ]
                        forward.append(best["forward_m"])
                        returns.append(best["return"])
            row = summary["strategies"][strategy]["per_design"][index]
            assert row["forward_m"]["n"] == len(forward)
            assert row["forward_m"]["mean"] == pytest.approx(np.mean(forward))
            assert row["return"]["mean"] == pytest.approx(np.mean(returns))
            if len(returns) > 1:
                assert row["return"]["std"] == pytest.approx(np.std(returns, ddof=1))
    sim_cost = summary["strategies"]["sim"]["simulated_episodes"]
    assert sim_cost["mean"] > 0 and summary["strategies"]["q"]["simulated_episodes"]["mean"] == 0


def test_bad_study_input_is_one_line_each(tmp_path):
    assert_user_error(
        run_cli("study", "init", str(tmp_path / "a"), "--strategies", "q,magic"), "unknown strategy 'magic'"
    )
    assert_user_error(
        run_cli("study", "init", str(tmp_path / "b"), "--robot", "tripod"), "unknown robot 'tripod'"
    )
    assert_user_error(
        run_cli("study", "init", str(tmp_path / "c"), "--designs", "2", "--preset", "quick"),
        "ends within the 2 initial designs",
    )
    assert_user_error(
        run_cli("study", "init", str(tmp_path / "d"), "--set", "schedule.eval_every=often"),
        "schedule.eval_every",
    )
    assert not any(tmp_path.iterdir())  # nothing written by any of them
    assert_user_error(run_cli("study", "status", str(tmp_path)), "is not a study: no study.toml")
    study = init_tiny(tmp_path / "study")
    refused = run_cli("study", "run", str(study.root), "--address", "127.0.0.1:9")  # nothing listens
    assert_user_error(refused, "cannot reach the Ray cluster at 127.0.0.1:9")


def test_a_port_that_answers_but_is_no_ray_head_is_refused_by_the_trial_join(monkeypatch):
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")
    assert cluster_address(None) == "127.0.0.1:1" and cluster_address("h:2") == "h:2"
    with socket.create_server(("127.0.0.1", 0)) as listener:  # accepts, speaks no Ray
        address = f"127.0.0.1:{listener.getsockname()[1]}"
        check_reachable(address)  # the TCP connection is made
        started = time.monotonic()
        with pytest.raises(LabError, match=f"cannot join the Ray cluster at {address} within 8 s"):
            check_joinable(address, timeout_s=8)
    assert time.monotonic() - started < 30


@pytest.mark.slow  # a local Ray start and the search's rollouts twice
def test_the_simulation_baseline_on_ray_actors_equals_the_serial_path(tmp_path):
    # four particles for one iteration: the support check would refuse every design they visit
    unchecked = {**TINY, "proposal.support_check": "false"}
    with init_project(tmp_path / "w0", "daisy", 5, "quick", unchecked) as project:
        run_coadaptation(project, None, 1, record=False)  # the initial design and its episodes
    shutil.copytree(tmp_path / "w0", tmp_path / "w2")
    chosen = []
    for workers in (0, 2):
        with open_project(tmp_path / f"w{workers}") as project:
            proposal = propose_next(project, ProposalOptions("sim", "pso", "random", workers=workers))
            chosen.append((proposal.row.params, proposal.row.proposer))
    (serial, serial_details), (parallel, parallel_details) = chosen
    assert parallel_details["rollout_workers"] == 2 and serial_details["rollout_workers"] == 0
    assert parallel == serial
    assert parallel_details["predicted_objective"] == serial_details["predicted_objective"]
    assert parallel_details["simulated_episodes"] == serial_details["simulated_episodes"] > 0


def test_a_ray_that_cannot_start_is_one_line_with_what_to_do(monkeypatch):
    """Right after a kill -9 of a study, Ray's start can time out ("The current node timed out
    during startup"): one line saying what to do, not Ray's traceback."""
    import ray

    from coadapt_lab.ray_session import ray_session

    def timed_out(**options):
        raise Exception("The current node timed out during startup. This could happen because ...\nmore")

    monkeypatch.setattr(ray, "init", timed_out)
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    with pytest.raises(
        LabError, match=r"could not start a local Ray \(Exception: The current node timed out"
    ):
        with ray_session(num_cpus=1):
            pass
