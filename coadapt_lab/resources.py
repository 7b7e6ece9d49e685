"""One loader for the hardware and CAD descriptions that ship inside the package."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from coadapt_lab.errors import ConfigError


def data_root() -> Path:
    """The folder holding `hardware/` and `cad/`: the source checkout or the installed wheel."""
    packaged = Path(str(resources.files("coadapt_lab"))) / "data"
    if (packaged / "hardware").is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent


def read_toml(path: Path) -> tuple[str, dict[str, Any]]:
    """(text, parsed) of a TOML file; syntax errors become a ConfigError naming the file and line."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None


def load_toml(path: Path) -> dict[str, Any]:
    return read_toml(path)[1]


def robot_description_path(robot: str) -> Path:
    return data_root() / "hardware" / robot / "robot.toml"


def known_robots() -> list[str]:
    hardware = data_root() / "hardware"
    return sorted(p.parent.name for p in hardware.glob("*/robot.toml"))
