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


MAX_TOML_BYTES = 4 * 1024 * 1024  # the largest description or configuration read


def parse_toml(text: str, where: object) -> dict[str, Any]:
    """The one TOML reader (coadapt.toml, robot.toml, study.toml, templates, calibrations):
    syntax, size and nesting errors become one ConfigError naming `where` (the file)."""
    if len(text) > MAX_TOML_BYTES:
        raise ConfigError(
            f"{where}: {len(text)} characters: expected a TOML file of at most {MAX_TOML_BYTES}"
        )
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: invalid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{where}: nests arrays or tables too deep to read: expected a flat file") from None


def read_toml(path: Path) -> tuple[str, dict[str, Any]]:
    """(text, parsed) of a TOML file; every error is a ConfigError naming the file."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
    return text, parse_toml(text, path)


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
