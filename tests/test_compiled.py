"""The compiled SAC update (learn/fused_update.py under torch.compile) against the autograd one.

Compiling costs ~15 s per network size on a cold cache, so these tests share one small size."""

import copy
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from coadapt_lab.learn import compiled
from coadapt_lab.learn.buffers import EpisodeArrays, ReplayData
from coadapt_lab.learn.sac import SAC
from coadapt_lab.project.config import SACConfig

N_OBS, N_ACT = 6, 3
SMALL = SACConfig(n_hidden_layers=2, hidden_size=64, batch_size=64, compile="off")


def filled_replay(seed: int = 0) -> ReplayData:
    """Transitions of a smooth task (reward = -|obs|^2 - |a|^2 / 10) so the critic can fit it."""
    rng = np.random.default_rng(seed)
    replay = ReplayData(N_OBS, N_ACT, {1: np.zeros(0, np.float32)})
    for _ in range(20):
        obs = np.cumsum(rng.normal(0, 0.1, (51, N_OBS)), axis=0).astype(np.float32)
        actions = rng.uniform(-1, 1, (50, N_ACT)).astype(np.float32)
        rewards = (-(obs[:-1] ** 2).sum(1) - (actions**2).sum(1) / 10).astype(np.float32)
        replay.add(EpisodeArrays(1, obs, actions, rewards, False))
    return replay


def learner(config: SACConfig, seed: int = 0) -> SAC:
    torch.manual_seed(seed)
    return SAC(N_OBS, N_ACT, config, torch.Generator().manual_seed(seed))


def parameters(sac: SAC) -> torch.Tensor:
    return torch.cat(
        [
            p.detach().flatten()
            for p in [
                *sac.actor.parameters(),
                *sac.qf.parameters(),
                *sac.qf_target.parameters(),
                sac.log_alpha,
            ]
        ]
    )


N_AGREEMENT_UPDATES = 60  # each from the reference's state: a property of one update, held at 60


@pytest.mark.parametrize(
    "precision,tolerance,init",
    [("float32", 2e-6, "pytorch"), ("bfloat16", 2e-3, "pytorch"), ("float32", 2e-6, "rlkit")],
)
# fp32: the paths differ only in rounding (measured 5e-7 over 1,000). bf16: Adam turns a rounding
# difference in a near-zero gradient element into up to a step of lr = 3e-4 (measured 6e-4).
# rlkit's networks clamp the log-std where ours squash it: the hand-derived gradient of each.
def test_each_compiled_update_matches_the_autograd_update_from_the_same_state(precision, tolerance, init):
    replay = filled_replay()
    rng = np.random.default_rng(1)
    # rlkit's networks come with its trainer's target (no entropy term), as the planar robots run them
    config = replace(SMALL, matmul_precision=precision, network_init=init, entropy_in_target=init != "rlkit")
    reference = learner(config)
    candidate = learner(replace(config, compile="on"))
    worst = 0.0
    for step in range(N_AGREEMENT_UPDATES):
        batch = replay.batch(rng.integers(0, replay.n_transitions, SMALL.batch_size))
        candidate.load_state_dict(copy.deepcopy(reference.state_dict()))
        candidate.generator.set_state(reference.generator.get_state())
        expected = reference.update(batch)
        got = candidate.update(batch)
        worst = max(worst, float((parameters(candidate) - parameters(reference)).abs().max()))
        assert got == pytest.approx(expected, rel=1e-3, abs=1e-5), step
    assert candidate._compiled and not reference._compiled
    assert worst < tolerance, worst


@pytest.mark.parametrize(
    ("precision", "compile_update"), [("float32", "off"), ("float32", "on"), ("bfloat16", "on")]
)
def test_every_update_path_fits_its_critic_to_a_smooth_task(precision, compile_update):
    """Each path learns, not only agrees: on one-step episodes (the critic's target is the reward)
    its error on held-out transitions halves within 300 updates. (How well SAC learns a control
    task: bench/learn_pendulum.py.)"""
    rng = np.random.default_rng(2)
    replay, held_out = ReplayData(N_OBS, N_ACT, {1: np.zeros(0, np.float32)}), []
    for index in range(600):
        obs = rng.normal(0, 0.5, (2, N_OBS)).astype(np.float32)
        action = rng.uniform(-1, 1, (1, N_ACT)).astype(np.float32)
        reward = (-(obs[:1] ** 2).sum(1) - (action**2).sum(1) / 10).astype(np.float32)
        if index < 500:
            replay.add(EpisodeArrays(1, obs, action, reward, True))
        else:
            held_out.append((obs[0], action[0], reward[0]))
    held_obs, held_actions, held_rewards = (torch.tensor(np.array(column)) for column in zip(*held_out))
    sac = learner(replace(SMALL, matmul_precision=precision, compile=compile_update))

    def critic_error() -> float:
        with torch.no_grad():
            q = sac.qf(torch.cat([held_obs, held_actions], -1)).float()
        return float((q[..., 0] - held_rewards).pow(2).mean())

    before = critic_error()
    for _ in range(300):
        sac.update(replay.batch(rng.integers(0, replay.n_transitions, SMALL.batch_size)))
    assert sac._compiled == (compile_update == "on")
    assert critic_error() < before / 2, (before, critic_error())


def test_resuming_the_compiled_path_from_a_checkpoint_is_bitwise_exact():
    replay = filled_replay()
    config = replace(SMALL, compile="on")
    batches = [
        replay.batch(np.random.default_rng(i).integers(0, replay.n_transitions, 64)) for i in range(40)
    ]
    straight = learner(config)
    for batch in batches[:20]:
        straight.update(batch)
    saved = copy.deepcopy(straight.state_dict())
    generator_state = straight.generator.get_state()
    for batch in batches[20:]:
        straight.update(batch)
    resumed = learner(config, seed=5)
    resumed.load_state_dict(saved)
    resumed.generator.set_state(generator_state)
    for batch in batches[20:]:
        resumed.update(batch)
    assert torch.equal(parameters(resumed), parameters(straight))


def test_auto_uses_the_recorded_choice_of_this_machine_and_records_one_when_there_is_none(
    tmp_path, monkeypatch
):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    replay = filled_replay()
    batch = replay.batch(np.arange(64))
    sac = learner(replace(SMALL, compile="auto"))
    key = compiled.machine_key(sac)
    record = tmp_path / "coadapt-lab" / "sac-compile.json"
    record.parent.mkdir()
    record.write_text(json.dumps({key: {"compiled": False}}))
    assert compiled.use_compiled(sac, batch) is False  # read, not measured
    record.unlink()
    before = sac.generator.get_state()
    chosen = compiled.use_compiled(sac, batch)
    measured = json.loads(record.read_text())[key]
    assert chosen == measured["compiled"]
    assert measured["eager_updates_per_s"] > 0 and measured["compiled_updates_per_s"] > 0
    assert sac.n_updates == 0 and torch.equal(sac.generator.get_state(), before)  # timed on copies


def failing_compile(function, **options):
    def broken(*args):
        raise RuntimeError("InvalidCxxCompiler: No working C++ compiler found\n(long details)")

    return broken


def test_a_failed_compile_is_one_line_when_on_and_the_eager_path_when_auto(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(compiled.torch, "compile", failing_compile)
    compiled.compiled_sac_update.cache_clear()
    try:
        batch = filled_replay().batch(np.arange(64))
        with pytest.raises(compiled.CompileFailed) as caught:
            learner(replace(SMALL, compile="on")).update(batch)
        assert "\n" not in str(caught.value) and "No working C++ compiler" in str(caught.value)
        assert 'sac.compile = "off"' in str(caught.value)
        sac = learner(replace(SMALL, compile="auto"))
        sac.update(batch)  # trains, on the eager path
        assert sac._compiled is False and sac.n_updates == 1
        record = json.loads((tmp_path / "coadapt-lab" / "sac-compile.json").read_text())
        assert "No working C++ compiler" in record[compiled.machine_key(sac)]["error"]
    finally:
        compiled.compiled_sac_update.cache_clear()  # the real compiler for the other tests


def test_a_checkpoint_of_the_compiled_path_continues_on_the_eager_path():
    replay = filled_replay()
    rng = np.random.default_rng(3)
    batches = [replay.batch(rng.integers(0, replay.n_transitions, 64)) for _ in range(31)]
    trained = learner(replace(SMALL, compile="on"))
    for batch in batches[:30]:
        trained.update(batch)
    eager = learner(SMALL, seed=9)
    eager.load_state_dict(copy.deepcopy(trained.state_dict()))
    eager.generator.set_state(trained.generator.get_state())
    trained.update(batches[30])
    eager.update(batches[30])
    assert eager.n_updates == trained.n_updates == 31
    assert float((parameters(eager) - parameters(trained)).abs().max()) < 2e-6
