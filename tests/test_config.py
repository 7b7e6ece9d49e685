from pathlib import Path

import pytest

from coadapt_lab.config import make_config, parse_config, to_toml
from coadapt_lab.errors import ConfigError

PATH = Path("coadapt.toml")


@pytest.mark.parametrize("preset", ["paper", "quick"])
def test_written_config_reads_back_identically(preset):
    config = make_config("daisy", 11, preset)
    assert parse_config(to_toml(config), PATH) == config


def test_paper_defaults_are_the_papers():
    config = make_config("daisy", 0, "paper")
    assert (config.sac.n_hidden_layers, config.sac.hidden_size, config.sac.batch_size) == (3, 200, 256)
    assert (config.sac.lr, config.sac.gamma, config.sac.tau, config.sac.alpha) == (3e-4, 0.99, 0.005, 0.01)
    # one update per environment step, the official code's ratio (docs/task.md)
    steps = config.sim.episode_steps
    assert config.schedule.individual_updates_per_episode == steps
    assert config.schedule.population_updates_per_episode == steps // 4
    assert (config.proposal.pso_particles, config.proposal.pso_iterations) == (700, 250)
    assert (config.proposal.pso_c1, config.proposal.pso_c2, config.proposal.pso_w) == (0.5, 0.3, 0.9)


def test_a_wrong_type_names_the_key_and_its_line():
    text = to_toml(make_config("daisy", 0, "paper")).replace("batch_size = 256", 'batch_size = "big"')
    line = next(i for i, row in enumerate(text.splitlines(), 1) if row.startswith("batch_size"))
    with pytest.raises(
        ConfigError, match=rf"coadapt.toml:{line}: sac.batch_size = 'big': expected an integer"
    ):
        parse_config(text, PATH)


def test_an_unknown_key_names_the_key_and_its_line():
    text = to_toml(make_config("daisy", 0, "paper")).replace("[sac]\n", "[sac]\nbatch = 3\n")
    line = text.splitlines().index("batch = 3") + 1
    with pytest.raises(ConfigError, match=rf":{line}: unknown key sac.batch"):
        parse_config(text, PATH)


def test_broken_toml_syntax_names_the_line():
    with pytest.raises(ConfigError, match="line 2"):
        parse_config("[sac]\nbatch_size = = 3\n", PATH)


def test_out_of_range_value_is_rejected():
    text = to_toml(make_config("daisy", 0, "paper")).replace("gamma = 0.99", "gamma = 1.5")
    with pytest.raises(ConfigError, match="sac.gamma"):
        parse_config(text, PATH)


def test_an_unknown_matmul_precision_is_rejected_with_its_line():
    text = to_toml(make_config("daisy", 0, "paper")).replace(
        'matmul_precision = "auto"', 'matmul_precision = "fp8"'
    )
    line = text.splitlines().index('matmul_precision = "fp8"') + 1
    with pytest.raises(
        ConfigError, match=rf":{line}: sac.matmul_precision = 'fp8': expected auto, float32 or bfloat16"
    ):
        parse_config(text, PATH)
