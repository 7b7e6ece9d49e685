from pathlib import Path

import pytest

from coadapt_lab.errors import ConfigError
from coadapt_lab.project.config import make_config, parse_config, to_toml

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


@pytest.mark.parametrize("robot", ["daisy", "half-cheetah", "walker", "hopper"])
def test_every_robots_config_reads_back_identically(robot):
    config = make_config(robot, 3, "quick")
    assert parse_config(to_toml(config), PATH) == config


@pytest.mark.parametrize(
    "change, needle",
    [
        (("lr = 0.0003", "lr = nan"), "sac.lr = nan: expected a finite number"),
        (("as_built_tolerance_m = 0.01", "as_built_tolerance_m = nan"), "as_built_tolerance_m"),
        (
            ("pso_particles = 700", "pso_particles = 0"),
            "proposal.pso_particles = 0: expected a positive integer",
        ),
        (("pso_iterations = 250", "pso_iterations = -5"), "pso_iterations = -5"),
        (("seed = 0", "seed = -1"), "project.seed = -1: expected an integer >= 0"),
        (("episodes_per_design = 100", "episodes_per_design = 0"), "episodes_per_design = 0"),
        (
            ('network_init = "pytorch"', 'network_init = "xavier"'),
            "sac.network_init = 'xavier': expected pytorch or rlkit",
        ),
    ],
)
def test_nonsense_in_a_config_is_one_line_naming_the_key(change, needle):
    text = to_toml(make_config("daisy", 0, "paper"))
    assert change[0] in text
    with pytest.raises(ConfigError, match=None) as caught:
        parse_config(text.replace(*change, 1), PATH)
    message = str(caught.value)
    assert needle in message and "\n" not in message


@pytest.mark.parametrize("section", ["sac", "provenance", "allowed_values"])
def test_a_scalar_where_a_table_belongs_is_one_line(section):
    with pytest.raises(ConfigError, match=rf"{section} = 5: expected a \[{section}\] table"):
        parse_config(f'{section} = 5\n[project]\nrobot = "daisy"\n', PATH)


def test_an_empty_or_non_utf8_config_is_refused(tmp_path):
    from coadapt_lab.project.config import read_config

    with pytest.raises(ConfigError, match="empty"):
        parse_config("", PATH)
    path = tmp_path / "coadapt.toml"
    path.write_bytes(b"[sac]\nlr = 0.1 \xff\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        read_config(path)


HOSTILE_VALUES = (
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "1e308",
    "-1e308",
    '"x"',
    "[]",
    "{}",
    "true",
    "9223372036854775807",
)


def test_every_key_takes_hostile_values_as_a_valid_setting_or_one_line_naming_it():
    """A property over the whole file: each key of a written config, set to each hostile value,
    either reads back as a finite value of the key's own type, or is refused in one line that
    names the key. (Ranges that are legal, like 0 for a noise, are accepted.)"""
    import math
    import re

    from coadapt_lab.project.config import ConfigError as Refused

    text = to_toml(make_config("daisy", 0, "paper"))
    keys = re.findall(r"^(\w+) = ", text, flags=re.MULTILINE)
    assert len(keys) > 50
    section_of = {}
    section = ""
    for line in text.splitlines():
        if line.startswith("["):
            section = line.strip("[]")
        elif " = " in line:
            section_of.setdefault(line.split(" = ")[0], section)
    default = parse_config(text, PATH)
    for key in keys:
        for value in HOSTILE_VALUES:
            changed = re.sub(rf"^{key} = .+$", f"{key} = {value}", text, count=1, flags=re.MULTILINE)
            try:
                config = parse_config(changed, PATH)
            except Refused as exc:
                message = str(exc)
                assert "\n" not in message and (key in message or "line" in message), (key, value, message)
                continue
            section = section_of[key]
            if section in ("provenance", "allowed_values") or not hasattr(config, section):
                continue
            got, expected = getattr(getattr(config, section), key), getattr(getattr(default, section), key)
            assert type(got) is type(expected), (key, value, got)
            if isinstance(got, float):
                assert math.isfinite(got) and abs(got) <= 1e9, (key, value, got)
