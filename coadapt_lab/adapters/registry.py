"""Adapters are found by name through the entry-point group `coadapt_lab.adapters`."""

from __future__ import annotations

import importlib
import inspect
from importlib.metadata import entry_points
from typing import Any

from coadapt_lab.errors import AdapterError

GROUP = "coadapt_lab.adapters"
# "daisy-sim" is the name projects made before robots were data know the simulation by
BUILT_IN = {
    "pybullet-sim": "coadapt_lab.adapters.pybullet_sim:PyBulletSimAdapter",
    "daisy-sim": "coadapt_lab.adapters.pybullet_sim:PyBulletSimAdapter",
}


def available_adapters() -> dict[str, str]:
    """name -> "module:Class", built-in ones included even in an uninstalled checkout."""
    found = dict(BUILT_IN)
    found.update({ep.name: ep.value for ep in entry_points(group=GROUP)})
    return dict(sorted(found.items()))


def import_target(target: str) -> Any:
    """The object an entry point's "module:attr" names (ImportError, AttributeError if none)."""
    module_name, _, attr = target.partition(":")
    return getattr(importlib.import_module(module_name), attr)


def adapter_class(name: str) -> Any:
    """The class registered as `name`."""
    found = available_adapters()
    if name not in found:
        raise AdapterError(f"unknown adapter {name!r}: expected one of {', '.join(found)}")
    try:
        return import_target(found[name])
    except (ImportError, AttributeError) as exc:
        raise AdapterError(f"adapter {name!r} ({found[name]}) cannot be loaded: {exc}") from None


def load_adapter(name: str, **options: Any) -> Any:
    """Instantiate the adapter registered as `name`, passing `options` to its constructor."""
    return adapter_class(name)(**options)


def adapter_name_for(name: str | None, robot: str) -> str:
    """`name`, or where none is given the simulation the robot's description names."""
    from coadapt_lab.robots.description import robot_description

    return name or robot_description(robot).simulation


def open_adapter(name: str, robot: str, sim: Any) -> Any:
    """The adapter for a project: `robot` and `sim` (the project's [sim] section) are passed to
    the constructor where it takes them, so a simulation follows coadapt.toml."""
    cls = adapter_class(name)
    accepted = inspect.signature(cls).parameters
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in accepted.values())
    return cls(**{k: v for k, v in {"robot": robot, "sim": sim}.items() if takes_any or k in accepted})
