import numpy as np
import torch

from coadapt_lab.learn.sac import SAC
from coadapt_lab.project.config import SACConfig
from coadapt_lab.propose.objective import QObjective
from coadapt_lab.robots.designs import DesignSpace


def test_the_batched_q_objective_equals_scoring_each_design_alone():
    space = DesignSpace.for_robot("daisy")
    sac = SAC(43 + 9, 18, SACConfig(hidden_size=32), torch.Generator().manual_seed(0))
    rng = np.random.default_rng(0)
    states = rng.normal(size=(8, 43))
    objective = QObjective(sac, states, space.to_unit)
    designs = space.sample(rng, 5)
    batched = objective(designs)
    for design, value in zip(designs, batched):
        x = torch.from_numpy(
            np.concatenate([states, np.tile(space.to_unit(design), (8, 1))], 1).astype(np.float32)
        )
        with torch.no_grad():
            q = sac.qf(torch.cat([x, sac.actor.deterministic(x)], 1)).min(0).values.mean()
        assert abs(float(q) - value) < 1e-5
    assert len(set(np.round(batched, 6))) == 5  # the design input matters


def test_the_bf16_search_objective_stays_within_bf16_rounding_of_fp32():
    torch.manual_seed(1)
    space = DesignSpace.for_robot("daisy")
    sac = SAC(43 + 9, 18, SACConfig(hidden_size=64), torch.Generator().manual_seed(1))
    rng = np.random.default_rng(1)
    states = rng.normal(size=(16, 43))
    designs = space.sample(rng, 50)
    exact = QObjective(sac, states, space.to_unit)(designs)
    fast = QObjective(sac, states, space.to_unit, torch.bfloat16)(designs)
    assert np.max(np.abs(fast - exact)) < 0.01 * np.max(np.abs(exact)) + 1e-3
    # a second call with another swarm size reuses nothing stale from the first
    assert np.allclose(QObjective(sac, states, space.to_unit)(designs[:7]), exact[:7], atol=1e-6)
