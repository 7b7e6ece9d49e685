"""Updates per second of one full SAC update (critic, actor, temperature, targets) at the paper's
sizes: our eager (autograd) and compiled paths beside Stable-Baselines3's SAC with the same
networks and batch, in the same run, then the time of one simulated episode's training.

    pip install -e '.[bench]'; python bench/sac_updates.py [--updates 300] [--repeats 3]
                                                           [--episode-updates 1000,250]

Sizes: Daisy's 43 observations + 9 design inputs, 18 actions, 3 x 200 hidden, batch 256. Each
path is timed `--repeats` times, interleaved, and the median is reported. Targets (issue 18): the
compiled update >= 2.5x SB3; one episode's training (1,000 individual + 250 population updates
and the checkpoint) <= 4 s.
"""

from __future__ import annotations

import argparse
import io
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from coadapt_lab.files import atomic_write_bytes
from coadapt_lab.learn.agent import CoadaptationAgent
from coadapt_lab.learn.buffers import EpisodeArrays, ReplayData
from coadapt_lab.learn.sac import SAC
from coadapt_lab.project.config import SACConfig, ScheduleConfig

N_OBS, N_DESIGN, N_ACT, BATCH = 43, 9, 18, 256
N_TRANSITIONS = 50_000


def filled_replay() -> ReplayData:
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
    return replay


class Ours:
    """Our SAC on one update path; the first (compiling) updates happen in the constructor."""

    def __init__(self, replay: ReplayData, compile_update: str):
        self.replay, self.rng = replay, np.random.default_rng(0)
        config = SACConfig(compile=compile_update)
        self.sac = SAC(N_OBS + N_DESIGN, N_ACT, config, torch.Generator().manual_seed(0))
        started = time.perf_counter()
        self.sac.update(self._batch())
        self.first_update_s = time.perf_counter() - started
        for _ in range(20):  # warm-up
            self.sac.update(self._batch())

    def _batch(self):
        return self.replay.batch(self.rng.integers(0, self.replay.n_transitions, BATCH))

    def rate(self, n_updates: int) -> float:
        started = time.perf_counter()
        for _ in range(n_updates):
            self.sac.update(self._batch())
        return n_updates / (time.perf_counter() - started)


def episode_training_s(replay: ReplayData, compile_update: str, updates: tuple[int, int]) -> float:
    """One simulated episode's training round (individual, population updates; issue 18's
    schedule is 1000, 250), with its checkpoint."""
    agent = CoadaptationAgent(
        N_OBS, N_ACT, N_DESIGN, SACConfig(compile=compile_update), ScheduleConfig(), seed=0
    )
    agent.activate_design(1)
    agent.train(replay, 20, 20)  # compile (or load) outside the timing, as a running job has
    started = time.perf_counter()
    agent.train(replay, *updates)
    with tempfile.TemporaryDirectory() as scratch:
        buffer = io.BytesIO()
        torch.save(agent.state_dict(), buffer)
        atomic_write_bytes(Path(scratch) / "checkpoint.pt", buffer.getvalue())
    return time.perf_counter() - started


def sb3_model():
    """SB3's SAC with the same networks, batch and learning rate, its buffer filled."""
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
    return model


def sb3_rate(model, n_updates: int) -> float:
    started = time.perf_counter()
    model.train(gradient_steps=n_updates, batch_size=BATCH)
    return n_updates / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--episode-updates",
        type=lambda s: tuple(map(int, s.split(","))),
        default=(1000, 250),
        help="individual,population updates of the one-episode timing",
    )
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    replay = filled_replay()
    eager, compiled = Ours(replay, "off"), Ours(replay, "on")
    print(f"first compiled update (compile, or load from torch's cache): {compiled.first_update_s:.1f} s")
    model = sb3_model()
    timers = {
        "coadapt-lab eager": lambda: eager.rate(args.updates),
        "coadapt-lab compiled": lambda: compiled.rate(args.updates),
        "Stable-Baselines3": lambda: sb3_rate(model, args.updates),
    }
    rates: dict[str, list[float]] = {name: [] for name in timers}
    for _ in range(args.repeats):  # interleaved, so load on the machine hits every path alike
        for name, timer in timers.items():
            rates[name].append(timer())
    median = {name: statistics.median(values) for name, values in rates.items()}
    for name, values in rates.items():
        runs = ", ".join(f"{v:.0f}" for v in values)
        print(f"{name}: median {median[name]:.0f} updates/s  (runs {runs})")
    sb3 = median["Stable-Baselines3"]
    print(f"eager / SB3: {median['coadapt-lab eager'] / sb3:.2f}x")
    print(f"compiled / SB3: {median['coadapt-lab compiled'] / sb3:.2f}x  (target >= 2.5x)")
    for path in ("off", "on"):
        seconds = statistics.median(
            episode_training_s(replay, path, args.episode_updates) for _ in range(args.repeats)
        )
        label = "compiled" if path == "on" else "eager"
        individual, population = args.episode_updates
        print(
            f"one episode's training ({individual} + {population} updates + checkpoint), {label}: "
            f"{seconds:.2f} s  (target <= 4 s at 1000 + 250)"
        )


if __name__ == "__main__":
    main()
