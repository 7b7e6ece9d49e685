import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_user_error, run_cli

from coadapt_lab.episodes.episode import Episode


def snapshot(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and not p.name.endswith(("-wal", "-shm")) and p.name != ".coadapt.lock"
    }


def test_init_then_status_json_is_the_documented_object(tmp_path):
    assert run_cli("init", str(tmp_path / "lab"), "--seed", "4", "--preset", "quick").returncode == 0
    result = run_cli("design", "add", "--param", "front_upper=0.4", "-p", str(tmp_path / "lab"))
    assert result.returncode == 0, result.stderr
    status = json.loads(run_cli("status", "--json", "-p", str(tmp_path / "lab")).stdout)
    assert status["robot"] == "daisy" and status["seed"] == 4 and status["preset"] == "quick"
    assert status["current_design"] == 1
    (design,) = status["designs"]
    assert design["label"] == "design-0001" and design["origin"] == "manual"
    assert design["params"]["front_upper"] == 0.4 and design["episodes"] == 0
    assert status["totals"] == {
        "designs": 1,
        "episodes": 0,
        "transitions": 0,
        "checkpoints": 0,
        "quarantined_episodes": 0,
    }


def test_status_finds_the_project_from_a_subdirectory(tmp_path):
    run_cli("init", str(tmp_path / "lab"))
    result = run_cli("status", "--json", cwd=tmp_path / "lab" / "parts")
    assert json.loads(result.stdout)["project"] == str((tmp_path / "lab").resolve())


def test_design_show_prints_millimetres(tmp_path):
    run_cli("init", str(tmp_path / "lab"))
    run_cli("design", "add", "--param", "rear_lower=0.2", "-p", str(tmp_path / "lab"))
    result = run_cli("design", "show", "1", "-p", str(tmp_path / "lab"))
    assert result.returncode == 0 and "200.0 mm" in result.stdout


def test_version_and_help():
    assert run_cli("--version").stdout.startswith("coadapt-lab ")
    assert "next" in run_cli("--help").stdout or run_cli("--help").returncode == 0


def test_outside_a_project(tmp_path):
    assert_user_error(run_cli("status", cwd=tmp_path), "not inside a coadapt-lab project")


def test_init_on_an_existing_project_changes_nothing(tmp_path):
    run_cli("init", str(tmp_path / "lab"))
    before = snapshot(tmp_path / "lab")
    assert_user_error(run_cli("init", str(tmp_path / "lab")), "already a coadapt-lab project")
    assert snapshot(tmp_path / "lab") == before


def test_init_on_a_non_empty_directory(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x").write_text("x")
    assert_user_error(run_cli("init", str(tmp_path / "d")), "not an empty directory")


def test_unknown_robot(tmp_path):
    assert_user_error(run_cli("init", str(tmp_path / "lab"), "--robot", "spot"), "unknown robot 'spot'")
    assert not (tmp_path / "lab").exists()


def test_malformed_config_names_key_and_line(tmp_path):
    run_cli("init", str(tmp_path / "lab"))
    config = tmp_path / "lab" / "coadapt.toml"
    lines = config.read_text().splitlines()
    index = next(i for i, line in enumerate(lines) if line.startswith("gamma"))
    lines[index] = "gamma = 'high'"
    config.write_text("\n".join(lines) + "\n")
    assert_user_error(
        run_cli("status", "-p", str(tmp_path / "lab")), f"coadapt.toml:{index + 1}", "sac.gamma"
    )


def test_bad_designs_are_rejected_and_nothing_is_written(tmp_path):
    run_cli("init", str(tmp_path / "lab"))
    lab = str(tmp_path / "lab")
    before = snapshot(tmp_path / "lab")
    assert_user_error(run_cli("design", "add", "--param", "front_upper=nan", "-p", lab), "front_upper")
    assert_user_error(
        run_cli("design", "add", "--param", "front_upper=0.9", "-p", lab), "front_upper = 0.9", "[0.12, 0.5]"
    )
    (tmp_path / "short.json").write_text(json.dumps({"front_upper": 0.3}))
    assert_user_error(
        run_cli("design", "add", "--json", str(tmp_path / "short.json"), "-p", lab), "short.json"
    )
    assert snapshot(tmp_path / "lab") == before


def test_a_locked_project_refuses_a_writer(tmp_path):
    import subprocess
    import sys

    run_cli("init", str(tmp_path / "lab"))
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from coadapt_lab.project.directory import open_project\n"
            "p = open_project(sys.argv[1])\n"
            "with p.lock():\n    print('locked', flush=True); time.sleep(30)",
            str(tmp_path / "lab"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        result = run_cli("design", "add", "--param", "front_upper=0.3", "-p", str(tmp_path / "lab"))
        assert_user_error(result, f"project is locked by PID {holder.pid}")
    finally:
        holder.kill()
        holder.wait()


def test_train_catches_up_on_stored_episodes(tmp_path):
    import numpy as np

    from coadapt_lab.episodes.episode import Episode
    from coadapt_lab.project.directory import open_project, start_design

    run_cli("init", str(tmp_path / "lab"), "--preset", "quick")
    config = tmp_path / "lab" / "coadapt.toml"
    text = config.read_text().replace("hidden_size = 200", "hidden_size = 16")
    config.write_text(text.replace("batch_size = 256", "batch_size = 8"))
    with open_project(tmp_path / "lab") as project:
        design_id = start_design(project, project.design_space.original().as_dict(), "initial")
        rng = np.random.default_rng(0)
        for _ in range(4):
            project.store.add_episode(
                design_id,
                Episode(
                    rng.normal(size=(6, 43)).astype(np.float32),
                    rng.uniform(-1, 1, (5, 18)).astype(np.float32),
                    rng.normal(size=5).astype(np.float32),
                    False,
                    True,
                ),
            )
    result = run_cli("train", "--updates", "3", "--json", "-p", str(tmp_path / "lab"))
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    from coadapt_lab.project.config import make_config

    schedule = make_config("daisy", 0, "quick").schedule
    trained = 4 - schedule.population_policy_episodes  # the population policy's only collect data
    expected = trained * schedule.individual_updates_per_episode + 3
    assert report["rounds"] == 4 and report["individual_updates"] == expected
    again = json.loads(run_cli("train", "--json", "-p", str(tmp_path / "lab")).stdout)
    assert again["rounds"] == 0


def test_adapters_lists_the_built_in_simulation():
    result = run_cli("adapters", "--json")
    found = json.loads(result.stdout)
    # the one PyBullet adapter, also under the name projects made before robots were data use
    assert (
        found["pybullet-sim"] == found["daisy-sim"] == "coadapt_lab.adapters.pybullet_sim:PyBulletSimAdapter"
    )


def _evaluation(forward, height, steps=200):
    poses = np.zeros((steps + 1, 7), np.float32)
    poses[:, 0] = np.linspace(0.0, forward, steps + 1)
    poses[:, 2] = height
    poses[:, 6] = 1.0
    return Episode(
        observations=np.zeros((steps + 1, 43), np.float32),
        actions=np.full((steps, 18), forward, np.float32),
        rewards=np.full(steps, forward / steps / 0.066, np.float32),
        terminated=False,
        truncated=True,
        base_poses=poses,
        purpose="eval",
    )


def test_status_names_the_best_evaluation_with_its_distance_and_marks_a_design_that_fell(tmp_path):
    from coadapt_lab.project.directory import init_project, start_design

    with init_project(tmp_path / "lab", robot="daisy", seed=0, preset="quick") as project:
        diver = start_design(project, project.design_space.original().as_dict(), "initial")
        project.store.add_episode(diver, _evaluation(2.0, 0.05))  # far, but on its belly
        walker = start_design(project, project.design_space.original().as_dict(), "manual")
        project.store.add_episode(walker, _evaluation(1.1, 0.24))
    result = run_cli("status", "-p", str(tmp_path / "lab"))
    assert result.returncode == 0, result.stderr
    assert "best design: design-0002 (1.10 m in 10 s, heading +0.00 rad" in result.stdout
    assert "2.00 m" in result.stdout and "1/1" in result.stdout  # design-0001's only evaluation fell
    status = json.loads(run_cli("status", "--json", "-p", str(tmp_path / "lab")).stdout)
    first, second = status["designs"]
    assert first["best_evaluation"]["fell"] and not second["best_evaluation"]["fell"]
    assert second["best_evaluation"]["forward_m"] == pytest.approx(1.1, rel=1e-5)


def test_design_add_records_a_body_that_cannot_carry_itself_but_warns(tmp_path):
    run_cli("init", str(tmp_path / "lab"), "--preset", "quick")
    lengths = [
        f"--param={pair}_{part}=0.5" for pair in ("front", "middle", "rear") for part in ("upper", "lower")
    ]
    result = run_cli("design", "add", *lengths, "-p", str(tmp_path / "lab"))
    assert result.returncode == 0, result.stderr
    assert "recorded (manual)" in result.stdout
    assert "warning: design-0001 cannot carry itself" in result.stderr and "torque limit" in result.stderr
    stock = run_cli("design", "add", "--param=front_upper=0.3", "-p", str(tmp_path / "lab"))
    assert stock.returncode == 0 and "warning" not in stock.stderr


def test_next_design_refuses_in_one_line_a_body_that_cannot_carry_itself_and_writes_nothing(tmp_path):
    run_cli("init", str(tmp_path / "lab"), "--preset", "quick")
    before = snapshot(tmp_path / "lab")
    lengths = [
        f"--fix={pair}_{part}=0.5" for pair in ("front", "middle", "rear") for part in ("upper", "lower")
    ]
    result = run_cli("next-design", *lengths, "-p", str(tmp_path / "lab"))
    assert_user_error(result, "cannot carry itself", "torque limit")
    assert snapshot(tmp_path / "lab") == before
