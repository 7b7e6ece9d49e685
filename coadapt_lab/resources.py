"""One loader for the hardware and CAD descriptions that ship inside the package."""

from __future__ import annotations

import os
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


ROBOTS_ENV = "COADAPT_LAB_ROBOTS"


def robot_folders() -> list[Path]:
    """Where robot descriptions (<robot>/robot.toml) are looked for: the folders in
    $COADAPT_LAB_ROBOTS (separated like PATH), a lab's own robots, then the built-in hardware/."""
    extra = [Path(p) for p in os.environ.get(ROBOTS_ENV, "").split(os.pathsep) if p]
    return [*extra, data_root() / "hardware"]


def robot_description_path(robot: str) -> Path:
    """The description of `robot` from the first folder that has one (else where the built-in
    one would be, which does not exist)."""
    for folder in robot_folders():
        if (folder / robot / "robot.toml").is_file():
            return folder / robot / "robot.toml"
    return data_root() / "hardware" / robot / "robot.toml"


def known_robots() -> list[str]:
    return sorted({p.parent.name for folder in robot_folders() for p in folder.glob("*/robot.toml")})
