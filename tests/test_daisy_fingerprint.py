"""The simulated Daisy's body and behaviour, pinned: a change to how robots are described must
leave them as they are. tests/data/daisy_fingerprint.json holds what the model and the simulation
produced when it was written; regenerate it (python tests/test_daisy_fingerprint.py) only for a
change that is meant to alter the robot, and say so in the commit."""

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from coadapt_lab.adapters.pybullet_sim import PyBulletSimAdapter
from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.gaits import Gait
from coadapt_lab.robots.model import RobotModel
from coadapt_lab.robots.urdf import urdf_text

FINGERPRINT = Path(__file__).parent / "data" / "daisy_fingerprint.json"
SPACE = DesignSpace.for_robot("daisy")
GAIT = Gait.of("daisy")
DESIGNS = {
    "original": {},
    "mixed": {
        "front_upper": 0.2,
        "middle_lower": 0.45,
        "rear_upper": 0.4,
        "front_base_offset": 0.15,
        "rear_base_offset": -0.1,
    },
}


def fingerprint() -> dict:
    found: dict = {}
    adapter = PyBulletSimAdapter()
    try:
        for name, values in DESIGNS.items():
            design = SPACE.from_mapping(values, base=SPACE.original())
            model = RobotModel(design, "daisy")
            adapter.mount(design)
            observation, info = adapter.reset(7)
            poses = [info["base_pose"]]
            for t in range(60):
                observation, info = adapter.step(GAIT.action(t, 20.0))
                poses.append(info["base_pose"])
            found[name] = {
                "links": {
                    link.name: [link.inertial.mass, *link.inertial.com, *np.diag(link.inertial.inertia)]
                    for link in model.links
                },
                "joints": {
                    j.name: [*j.origin_xyz, j.origin_yaw, *j.axis, j.lower, j.upper, j.stand]
                    for j in model.joints
                },
                "urdf_sha256": hashlib.sha256(urdf_text(model).encode()).hexdigest(),
                "observation_names": list(model.observation_names),
                "final_observation": observation.tolist(),
                "base_poses": np.array(poses)[::10].tolist(),
            }
    finally:
        adapter.close()
    return found


@pytest.fixture(scope="module")
def now() -> dict:
    return fingerprint()


@pytest.mark.parametrize("design", DESIGNS)
def test_links_joints_and_a_scripted_episode_are_unchanged(now, design):
    stored = json.loads(FINGERPRINT.read_text())[design]
    assert now[design]["observation_names"] == stored["observation_names"]
    assert now[design]["urdf_sha256"] == stored["urdf_sha256"], "the generated URDF changed"
    assert now[design]["links"].keys() == stored["links"].keys()
    for name, values in stored["links"].items():
        np.testing.assert_allclose(now[design]["links"][name], values, rtol=1e-9, atol=1e-12, err_msg=name)
    assert now[design]["joints"].keys() == stored["joints"].keys()
    for name, values in stored["joints"].items():
        np.testing.assert_allclose(now[design]["joints"][name], values, rtol=1e-9, atol=1e-12, err_msg=name)
    # the simulation is deterministic; the tolerance only allows for another CPU's float rounding
    np.testing.assert_allclose(now[design]["base_poses"], stored["base_poses"], atol=1e-6)
    np.testing.assert_allclose(now[design]["final_observation"], stored["final_observation"], atol=1e-5)


if __name__ == "__main__":
    FINGERPRINT.write_text(json.dumps(fingerprint(), indent=1) + "\n")
    print(f"wrote {FINGERPRINT}", file=sys.stderr)
