"""export-policy: the file a robot's controller runs. It reproduces the torch policy, limits how
far targets move per control period, exports the population policy for a design without
episodes (the controller of a new prototype's first trials), says what it needs in its sidecar,
and runs in the reference controller of docs/examples."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import configure, run_cli
from hypothesis import given, settings
from hypothesis import strategies as st

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.learn.learner import Learner
from coadapt_lab.project.directory import open_project, start_design
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.trials.ingest import run_trials

onnxruntime = pytest.importorskip("onnxruntime")
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A project with two trained designs' worth of trials on design 1 and a design 2 without
    episodes."""
    from coadapt_lab.project.directory import init_project

    root = tmp_path_factory.mktemp("export") / "lab"
    with init_project(root, robot="daisy", seed=0, preset="quick") as project:
        project = configure(
            project, sim__episode_steps=12, sac__hidden_size=32, sac__batch_size=32,
            schedule__individual_updates_per_episode=3, schedule__population_updates_per_episode=2,
            schedule__population_policy_episodes=1, schedule__eval_every=2,
        )  # fmt: skip
        start_design(project, project.design_space.original().as_dict(), "initial")
        adapter = PyBulletSimAdapter(project.config.sim)
        run_trials(project, adapter, "pybullet-sim", 2)
        adapter.close()
        space = project.design_space
        start_design(
            project,
            space.from_mapping({"front_upper": 0.2, "rear_lower": 0.4}, base=space.original()).as_dict(),
            "exploit",
        )
    return root


def _export(root: Path, out: Path, *extra: str) -> dict:
    result = run_cli("export-policy", "--out", str(out), "-p", str(root), *extra)
    assert result.returncode == 0, result.stderr
    return json.loads(Path(f"{out}.json").read_text())


def _expected(root: Path, design_id: int, observations: np.ndarray, population: bool) -> np.ndarray:
    with open_project(root) as project:
        learner = Learner.open(project)
        scaled = learner.scaled_design(design_id)
        sac = learner.agent.population if population else learner.agent.individual
        with torch.no_grad():
            x = torch.from_numpy(np.hstack([observations, np.tile(scaled, (len(observations), 1))]))
            actions = sac.actor.deterministic(x).numpy()
        model = RobotModel(project.design_space.from_mapping(project.store.design(design_id).params))
    return np.array([model.action_to_positions(a) for a in actions])


@pytest.mark.filterwarnings("ignore:`torch.jit.load` is deprecated")
def test_the_exported_policy_reproduces_the_torch_policy_and_limits_each_step(trained, tmp_path):
    sidecar = _export(trained, tmp_path / "policy.onnx", "--design", "1")  # past its first trial
    assert sidecar["policy"] == "individual" and sidecar["trained"] and sidecar["control_hz"] == 20.0
    assert sidecar["next_trial"]["policy"] == "individual" and sidecar["next_trial"]["number"] == 3
    assert len(sidecar["inputs"][0]["layout"]) == 43 and sidecar["output"]["unit"] == "rad"
    observations = np.random.default_rng(0).normal(size=(64, 43)).astype(np.float32)
    expected = _expected(trained, 1, observations, population=False)
    session = onnxruntime.InferenceSession(str(tmp_path / "policy.onnx"))
    # from the targets it would reach anyway, nothing is cut
    (got,) = session.run(None, {"observation": observations, "previous_targets": expected.astype(np.float32)})
    assert np.max(np.abs(got - expected)) < 1e-5
    # from the stand pose, each target moves at most its top speed over one period (X8-16: 1.6 rad/s)
    stand = np.tile([j["stand_rad"] for j in sidecar["joints"]], (64, 1)).astype(np.float32)
    step = np.array([j["max_step_rad"] for j in sidecar["joints"]])
    (limited,) = session.run(None, {"observation": observations, "previous_targets": stand})
    np.testing.assert_allclose(limited, np.clip(expected, stand - step, stand + step), atol=1e-5)
    assert step[1] == pytest.approx(1.6 / 20)
    script = _export(trained, tmp_path / "p.pt", "--design", "1", "--format", "torchscript")
    assert script["format"] == "torchscript"
    loaded = torch.jit.load(str(tmp_path / "p.pt"))
    with torch.no_grad():
        again = loaded(torch.from_numpy(observations), torch.from_numpy(expected.astype(np.float32))).numpy()
    assert np.max(np.abs(again - expected)) < 1e-5


def test_a_design_without_episodes_gets_the_population_policy_and_not_an_individual_one(trained, tmp_path):
    refused = run_cli(
        "export-policy",
        "--out",
        str(tmp_path / "x.onnx"),
        "-p",
        str(trained),
        "--design",
        "2",
        "--individual",
    )
    assert refused.returncode == 1 and "--population" in refused.stderr
    chosen = run_cli(
        "export-policy", "--out", str(tmp_path / "pop.onnx"), "-p", str(trained), "--design", "2"
    )
    assert chosen.returncode == 0, chosen.stderr
    assert (
        "the deterministic population policy of design-0002; the one its next training trial uses"
        in chosen.stdout
    )
    sidecar = json.loads((tmp_path / "pop.onnx.json").read_text())
    assert sidecar["policy"] == "population" and sidecar["design_id"] == 2 and sidecar["trained"]
    assert sidecar["next_trial"] == {"number": 1, "policy": "population", "population_policy_episodes": 1}
    assert sidecar["design"]["front_upper"] == 0.2
    observations = np.random.default_rng(1).normal(size=(16, 43)).astype(np.float32)
    expected = _expected(trained, 2, observations, population=True)
    session = onnxruntime.InferenceSession(str(tmp_path / "pop.onnx"))
    (got,) = session.run(None, {"observation": observations, "previous_targets": expected.astype(np.float32)})
    assert np.max(np.abs(got - expected)) < 1e-5
    joints = sidecar["joints"]
    assert [j["name"] for j in joints][:3] == ["leg1/base", "leg1/shoulder", "leg1/elbow"]
    assert all(
        j["lower_rad"] <= j["action_low_rad"] <= j["stand_rad"] <= j["action_high_rad"] <= j["upper_rad"]
        for j in joints
    )
    units = {entry["name"]: entry["unit"] for entry in sidecar["inputs"][0]["layout"]}
    assert units["leg1/base/velocity"] == "rad/s" and units["base/height"] == "m"


def test_the_stochastic_export_draws_as_the_learner_does_from_the_noise_it_is_fed(trained, tmp_path):
    """--stochastic: a third input, standard normal noise from the sidecar's seed; zero noise is
    the deterministic policy, other noise the actor's squashed Gaussian draw."""
    from coadapt_lab.learn.networks import SquashedGaussian

    sidecar = _export(trained, tmp_path / "explore.onnx", "--design", "1", "--stochastic", "--seed", "7")
    assert (
        sidecar["stochastic"]
        and sidecar["inputs"][2]["name"] == "noise"
        and sidecar["inputs"][2]["seed"] == 7
    )
    assert "numpy.random.default_rng(7).standard_normal(18)" in sidecar["inputs"][2]["meaning"]
    session = onnxruntime.InferenceSession(str(tmp_path / "explore.onnx"))
    observations = np.random.default_rng(2).normal(size=(8, 43)).astype(np.float32)
    expected = _expected(trained, 1, observations, population=False)
    far = expected.astype(np.float32)  # previous targets where nothing is cut
    (calm,) = session.run(
        None, {"observation": observations, "previous_targets": far, "noise": np.zeros((8, 18), np.float32)}
    )
    np.testing.assert_allclose(calm, expected, atol=1e-5)
    noise = np.random.default_rng(7).standard_normal((8, 18)).astype(np.float32)
    with open_project(trained) as project:
        learner = Learner.open(project)
        x = torch.from_numpy(np.hstack([observations, np.tile(learner.scaled_design(1), (8, 1))]))
        with torch.no_grad():
            actions = SquashedGaussian(
                *learner.agent.individual.actor.head(x), torch.from_numpy(noise)
            ).action.numpy()
        model = RobotModel(project.design_space.from_mapping(project.store.design(1).params))
    drawn = np.array([model.action_to_positions(a) for a in actions])
    (explored,) = session.run(None, {"observation": observations, "previous_targets": far, "noise": noise})
    step = np.array([j["max_step_rad"] for j in sidecar["joints"]])
    np.testing.assert_allclose(explored, np.clip(drawn, far - step, far + step), atol=1e-5)
    assert np.abs(explored - calm).max() > 1e-3  # the noise does move the targets


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(0.1, 50.0))
def test_the_population_controller_keeps_every_target_in_range_and_rate(
    trained, tmp_path_factory, seed, scale
):
    out = tmp_path_factory.getbasetemp() / "property-pop.onnx"
    if not out.exists():
        _export(trained, out, "--design", "2", "--population")
    sidecar = json.loads(Path(f"{out}.json").read_text())
    session = onnxruntime.InferenceSession(str(out))
    rng = np.random.default_rng(seed)
    low = np.array([j["action_low_rad"] for j in sidecar["joints"]])
    high = np.array([j["action_high_rad"] for j in sidecar["joints"]])
    step = np.array([j["max_step_rad"] for j in sidecar["joints"]])
    observation = (scale * rng.normal(size=(1, 43))).astype(np.float32)
    previous = rng.uniform(low, high)[None].astype(np.float32)
    for _ in range(5):  # a few periods of a controller loop
        (targets,) = session.run(None, {"observation": observation, "previous_targets": previous})
        assert np.all(targets >= low - 1e-5) and np.all(targets <= high + 1e-5)
        assert np.all(np.abs(targets - previous) <= step + 1e-5)
        previous = targets
        observation = (scale * rng.normal(size=(1, 43))).astype(np.float32)


def test_before_any_training_the_population_export_is_the_untrained_start_and_says_so(tmp_path):
    lab = tmp_path / "fresh"
    assert run_cli("init", str(lab), "--preset", "quick").returncode == 0
    assert run_cli("next-design", "-p", str(lab)).returncode == 0
    result = run_cli("export-policy", "--out", str(tmp_path / "first.onnx"), "-p", str(lab), "--population")
    assert result.returncode == 0, result.stderr
    assert "untrained" in result.stderr
    assert json.loads((tmp_path / "first.onnx.json").read_text())["trained"] is False


def test_the_reference_controller_runs_an_exported_policy_on_the_simulated_robot(trained, tmp_path):
    _export(trained, tmp_path / "run.onnx", "--design", "2", "--population")
    ran = subprocess.run(
        [sys.executable, str(ROOT / "docs/examples/run_exported_policy.py"), str(tmp_path / "run.onnx"), "--steps", "30"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert ran.returncode == 0, ran.stderr
    largest = float(ran.stdout.split("largest target step ")[1].split()[0])
    assert 0 < largest <= 3.1 / 20 + 1e-3  # the fastest joint's top speed over one period
