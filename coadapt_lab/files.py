"""Atomic file writes: a reader or a crash never sees half a file (or half a folder); and the
guard every command's output passes first, so an output never replaces what the lab made."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from coadapt_lab.errors import LabError


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write to a temporary name in the same folder, fsync, rename: readers never see half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; the lab's files follow its umask
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


@contextmanager
def staged_directory(root: Path) -> Iterator[Path]:
    """A hidden sibling folder to build `root` in, renamed into place when the block ends (an
    empty `root` is replaced) and removed if it fails: all or nothing."""
    root.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{root.name}.", dir=root.parent))
    try:
        yield staging
        if root.exists():
            root.rmdir()
        os.replace(staging, root)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def refuse_overlap(path: Path, owned: dict[str, Path], owner: str, hint: str, option: str = "--out") -> None:
    """An output path that is, holds or lies inside one of `owned` (name -> path, what the
    `owner` is made of; `hint` names them for a person) is refused: writing there would replace
    or mix into its files."""
    target = path.resolve()
    for name, own in owned.items():
        own = own.resolve()
        if target == own:
            relation = "is"
        elif target.is_relative_to(own):
            relation = "lies inside"
        elif own.is_relative_to(target):
            relation = "holds"
        else:
            continue
        raise LabError(
            f"{option} {path}: {relation} the {owner}'s own {name}; choose a path outside the {owner}'s files ({hint})"
        )


def refuse_replacing(
    path: Path,
    written_by_us: Callable[[Path], bool],
    force: bool,
    folder: bool = False,
    option: str = "--out",
) -> None:
    """An output may replace a file (or, `folder`, a folder) the tool wrote before
    (`written_by_us` recognises it); anything else there is replaced only with --force."""
    if folder and path.exists() and not path.is_dir():
        raise LabError(f"{option} {path}: is a file; expected a folder")
    if path.exists() and not force and not written_by_us(path):
        kind = "folder" if path.is_dir() else "file"
        raise LabError(
            f"{option} {path}: a {kind} coadapt-lab did not write is there; choose another path, or "
            "add --force to replace it"
        )


def is_episode_file(path: Path) -> bool:
    """An .npz in the episode format (docs/episode-format.md), however old."""
    try:
        with zipfile.ZipFile(path) as archive:
            return "format_version.npy" in archive.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def is_policy_sidecar(path: Path) -> bool:
    """The JSON export-policy writes beside a policy (it names the conventions it follows)."""
    try:
        described = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(described, dict) and "conventions" in described and "policy" in described


def is_policy_file(path: Path) -> bool:
    return path.is_file() and is_policy_sidecar(path.with_name(path.name + ".json"))


def folder_holding(*names: str) -> Callable[[Path], bool]:
    """Recognises a folder the tool wrote by the files it always writes there (or an empty one)."""

    def written_by_us(path: Path) -> bool:
        return path.is_dir() and (not any(path.iterdir()) or all((path / name).is_file() for name in names))

    return written_by_us
