"""The few errors a user can act on; the CLI turns each into one stderr line and exit code 1."""

import errno
import shutil
import sqlite3
from pathlib import Path


class LabError(Exception):
    """Base of every error caused by user input or project state (never by a bug)."""


class ProjectNotFound(LabError):
    """No project at the given path, in COADAPT_PROJECT, or above the current directory."""


class ProjectExists(LabError):
    """init was pointed at an existing project or a non-empty directory."""


class ProjectLocked(LabError):
    """Another writer holds the project lock."""


class ProjectReadOnly(LabError):
    pass


class ConfigError(LabError):
    """coadapt.toml (or a hardware/cad description) is malformed; the message names key and line."""


class InvalidDesign(LabError):
    """A design vector or parameter is missing, non-finite or out of bounds."""


class InvalidEpisode(LabError):
    """An episode (or episode file) does not match the adapter spec or the format."""


class AdapterError(LabError):
    """An adapter is unknown, misused (step before reset) or given a bad action."""


class NotFound(LabError):
    """A design, episode or checkpoint id that does not exist."""


class ProposalRefused(LabError):
    """next-design's guard rails: an unfinished proposal, or a critic that has seen too little."""


# the machine refusing a write is the lab's to fix, not a bug: one line, never a traceback
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS, errno.EFBIG, errno.EACCES, errno.EPERM}
_SQLITE_WRITE_ERRORS = ("database or disk is full", "disk I/O error", "attempt to write a readonly database")


def write_failure(exc: BaseException, project_root: Path | None = None) -> str | None:
    """The one-line message for a write the machine refused (a full disk, a lost or read-only
    share, no permission), or None when `exc` is something else (a bug keeps its traceback).
    SQLite often calls a full disk an I/O error: with the project's folder, the free space says."""
    if isinstance(exc, OSError) and exc.errno in _WRITE_ERRNOS:
        where = f" ({exc.filename})" if exc.filename else ""
        return f"{exc.strerror or exc}{where}"
    if isinstance(exc, sqlite3.DatabaseError) and str(exc) in _SQLITE_WRITE_ERRORS:
        message = f"coadapt.db: {exc}"
        if project_root is not None:
            free = shutil.disk_usage(project_root).free
            if free < 2**20:
                message += f" (the disk holding {project_root} is full: {free} bytes free)"
        return message
    return None
