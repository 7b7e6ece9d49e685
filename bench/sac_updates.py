"""Updates per second of one full SAC update (critic, actor, targets) at the paper's sizes,
against Stable-Baselines3's SAC with the same networks, batch and alpha, in the same run.

    pip install -e '.[bench]'; python bench/sac_updates.py [--updates 300]

Sizes: Daisy's 43 observations + 9 design inputs, 18 actions, 3 x 200 hidden, batch 256,
alpha 0.01 fixed. Both sample their minibatch from a filled replay buffer. Target: >= 1.5x SB3.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from coadapt_lab.config import SACConfig
from coadapt_lab.learn.buffers import EpisodeArrays, ReplayData
from coadapt_lab.learn.sac import SAC

N_OBS, N_DESIGN, N_ACT, BATCH = 43, 9, 18, 256
N_TRANSITIONS = 50_000


def ours(n_updates: int) -> float:
    rng = np.random.default_rng(0)
    replay = ReplayData(N_OBS, N_ACT, {1: rng.uniform(-1, 1, N_DESIGN).astype(np.float32)})
    for _ in range(N_TRANSITIONS // 250):
        replay.add(
            EpisodeArrays(
                1,
                rng.normal(size=(251, N_OBS)).astype(np.float32),
                rng.uniform(-1, 1, (250, N_ACT)).astype(np.float32),
                rng.normal(size=250).astype(np.float32),
                False,
            )
        )
    sac = SAC(N_OBS + N_DESIGN, N_ACT, SACConfig(), torch.Generator().manual_seed(0))
    for _ in range(20):  # warm-up
        sac.update(replay.batch(rng.integers(0, replay.n_transitions, BATCH)))
    started = time.perf_counter()
    for _ in range(n_updates):
        sac.update(replay.batch(rng.integers(0, replay.n_transitions, BATCH)))
    return n_updates / (time.perf_counter() - started)


def stable_baselines3(n_updates: int) -> float:
    import gymnasium as gym
    from stable_baselines3 import SAC as SB3SAC

    class Shapes(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (N_OBS + N_DESIGN,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (N_ACT,), np.float32)

        def reset(self, *, seed=None, options=None):
            return np.zeros(N_OBS + N_DESIGN, np.float32), {}

        def step(self, action):
            return np.zeros(N_OBS + N_DESIGN, np.float32), 0.0, False, False, {}

    model = SB3SAC(
        "MlpPolicy",
        Shapes(),
        batch_size=BATCH,
        ent_coef=0.01,
        learning_rate=3e-4,
        gamma=0.99,
        tau=0.005,
        buffer_size=N_TRANSITIONS,
        policy_kwargs={"net_arch": [200, 200, 200]},
        device="cpu",
        seed=0,
    )
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    rng = np.random.default_rng(0)
    for _ in range(N_TRANSITIONS):
        obs = rng.normal(size=(1, N_OBS + N_DESIGN)).astype(np.float32)
        model.replay_buffer.add(
            obs, obs, rng.uniform(-1, 1, (1, N_ACT)), rng.normal(size=1), np.zeros(1), [{}]
        )
    model.train(gradient_steps=20, batch_size=BATCH)  # warm-up
    started = time.perf_counter()
    model.train(gradient_steps=n_updates, batch_size=BATCH)
    return n_updates / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--updates", type=int, default=300)
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    rate_ours = ours(args.updates)
    print(f"coadapt-lab SAC: {rate_ours:.0f} updates/s")
    rate_sb3 = stable_baselines3(args.updates)
    print(f"Stable-Baselines3 SAC: {rate_sb3:.0f} updates/s")
    print(f"ratio: {rate_ours / rate_sb3:.2f}x  (target >= 1.5x)")


if __name__ == "__main__":
    main()
