"""The few errors a user can act on; the CLI turns each into one stderr line and exit code 1."""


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
