"""One loader for the hardware and CAD descriptions that ship inside the package."""

from __future__ import annotations

import tomllib
from functools import cache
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


def load_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file, turning syntax errors into a ConfigError that names the file and line."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None


def robot_description_path(robot: str) -> Path:
    return data_root() / "hardware" / robot / "robot.toml"


def known_robots() -> list[str]:
    hardware = data_root() / "hardware"
    return sorted(p.parent.name for p in hardware.glob("*/robot.toml"))


@cache
def load_robot_description(robot: str) -> dict[str, Any]:
    """The parsed robot.toml, read once per process (callers only read it)."""
    path = robot_description_path(robot)
    if not path.is_file():
        raise ConfigError(f"unknown robot {robot!r}: expected one of {', '.join(known_robots()) or 'none'}")
    return load_toml(path)
