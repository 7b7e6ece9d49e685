"""Checkpoints: written atomically to networks/, registered with their sha256 only once complete.

Kept: the newest `checkpoints_keep` plus the last one of every finished design. On open the
newest checkpoint whose file verifies is loaded; a corrupt or missing file falls back to the one
before, with a warning.
"""

from __future__ import annotations

import io
import logging
from pathlib import Path
from typing import Any

import torch

from coadapt_lab.files import atomic_write_bytes, sha256_file
from coadapt_lab.project.store import Store

KIND = "agent"
log = logging.getLogger("coadapt_lab")


def save_checkpoint(
    store: Store,
    networks_dir: Path,
    state: dict[str, Any],
    design_id: int | None,
    after_episode_id: int | None,
    updates: int,
    keep: int,
) -> int:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    data = buffer.getvalue()
    existing = store.checkpoints(KIND)
    number = (existing[0]["id"] + 1) if existing else 1
    name = f"checkpoint-{number:06d}.pt"
    path = networks_dir / name
    atomic_write_bytes(path, data)
    checkpoint_id = store.add_checkpoint(KIND, design_id, after_episode_id, name, sha256_file(path), updates)
    _prune(store, networks_dir, keep, current_design=design_id)
    return checkpoint_id


def _prune(store: Store, networks_dir: Path, keep: int, current_design: int | None) -> None:
    rows = store.checkpoints(KIND)  # newest first
    kept_ids = {r["id"] for r in rows[: max(1, keep)]}
    last_of_design: dict[int, int] = {}
    for r in rows:
        if r["design_id"] is not None and r["design_id"] != current_design:
            last_of_design.setdefault(r["design_id"], r["id"])
    kept_ids |= set(last_of_design.values())
    for r in rows:
        if r["id"] not in kept_ids:
            store.delete_checkpoint(r["id"])
            (networks_dir / r["path"]).unlink(missing_ok=True)


def load_latest(
    store: Store, networks_dir: Path, design_id: int | None = None
) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(row, state) of the newest checkpoint that verifies (of one design, if given: its
    individual networks are that design's), or None when there is none."""
    for row in store.checkpoints(KIND):
        if design_id is not None and row["design_id"] != design_id:
            continue
        path = networks_dir / row["path"]
        if not path.is_file():
            log.warning("checkpoint %s is missing; falling back to the one before", row["path"])
            continue
        if sha256_file(path) != row["sha256"]:
            log.warning("checkpoint %s is corrupt (sha256 mismatch); falling back", row["path"])
            continue
        return row, torch.load(path, weights_only=False)
    return None
