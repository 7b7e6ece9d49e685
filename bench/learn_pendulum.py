"""Does our SAC learn? Gymnasium's Pendulum-v1 on small networks, on each update path: autograd in
float32, compiled in float32 and compiled in bfloat16 (the paths `sac.compile` and
`sac.matmul_precision` choose between).

    python bench/learn_pendulum.py [--episodes 25] [--updates 200] [--variants all|float32-off,...]

Prints each variant's return per episode and the mean of its last five. Target: that mean above
-400 on every variant (a random policy gets about -1300). Exits 3 when a variant misses it.
About 30 s (float32, autograd), 55 s (float32, compiled) and 70 s (bfloat16, compiled) on a
2-core Xeon with AMX; bfloat16 is emulated, and far slower, on a CPU without AMX.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

import gymnasium as gym
import numpy as np
import torch
from learning import VERDICT_FAILED

from coadapt_lab.learn.buffers import EpisodeArrays, ReplayData
from coadapt_lab.learn.sac import SAC
from coadapt_lab.project.config import SACConfig

TARGET = -400.0  # mean return of the last 5 episodes
VARIANTS = {
    "float32-off": ("float32", "off"),
    "float32-on": ("float32", "on"),
    "bfloat16-on": ("bfloat16", "on"),
}
SMALL_SAC = SACConfig(
    n_hidden_layers=2, hidden_size=64, batch_size=128, lr=1e-3, alpha=0.05, auto_alpha=True, compile="off"
)
RANDOM_EPISODES = 2  # uniform random actions before the policy acts


def learn_pendulum(precision: str, compile_update: str, n_episodes: int, n_updates: int) -> list[float]:
    """Returns of `n_episodes` 200-step episodes, `n_updates` SAC updates after each from the second."""
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    sac = SAC(3, 1, replace(SMALL_SAC, matmul_precision=precision, compile=compile_update), generator)
    replay = ReplayData(3, 1, {0: np.zeros(0, np.float32)})
    env = gym.make("Pendulum-v1")
    rng = np.random.default_rng(0)
    returns = []
    for episode in range(n_episodes):
        obs, _ = env.reset(seed=episode)
        observations, actions, rewards = [obs], [], []
        for _ in range(200):
            if episode < RANDOM_EPISODES:
                action = rng.uniform(-1, 1, 1)
            else:
                with torch.no_grad():
                    action = sac.actor.sample(torch.tensor(obs)[None], generator)[0][0].numpy()
            obs, reward, _, _, _ = env.step(2 * action)
            observations.append(obs)
            actions.append(action)
            rewards.append(reward)
        replay.add(
            EpisodeArrays(
                0,
                np.array(observations, np.float32),
                np.array(actions, np.float32),
                np.array(rewards, np.float32) / 10,
                False,
            )
        )
        returns.append(float(sum(rewards)))
        if episode >= 1:
            for _ in range(n_updates):
                sac.update(replay.batch(rng.integers(0, replay.n_transitions, SMALL_SAC.batch_size)))
    return returns


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--episodes", type=int, default=25)
    parser.add_argument("--updates", type=int, default=200, help="SAC updates after each episode")
    parser.add_argument("--variants", default="all", help=f"comma-separated from {', '.join(VARIANTS)}")
    args = parser.parse_args()
    names = list(VARIANTS) if args.variants == "all" else args.variants.split(",")
    failed = []
    for name in names:
        started = time.perf_counter()
        returns = learn_pendulum(*VARIANTS[name], args.episodes, args.updates)
        last = float(np.mean(returns[-5:]))
        verdict = "pass" if last > TARGET else "FAIL"
        failed += [name] if last <= TARGET else []
        print(f"{name}: returns {' '.join(f'{r:.0f}' for r in returns)}")
        print(f"{name}: mean of the last 5 = {last:.1f} (target > {TARGET:.0f}) {verdict}, "
              f"{time.perf_counter() - started:.0f} s")  # fmt: skip
    print(f"verdict: {'FAIL ' + ', '.join(failed) if failed else 'pass'}")
    return VERDICT_FAILED if failed else 0


if __name__ == "__main__":
    sys.exit(main())
