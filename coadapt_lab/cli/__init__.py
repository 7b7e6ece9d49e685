"""The `coadapt-lab` command line: parse, open the project, call the library, render.

Exit codes: 0 success; 1 a user error (one line on stderr); 2 a usage error; 130 interrupted.
Data goes to stdout, progress and messages to stderr. NO_COLOR is honoured.

One module per command group: app (the Typer app and what every command shares), project,
proposals, parts, trials, review, policy, design, episode and study; importing them registers
their commands, in the order `--help` lists them.

May import: everything.
"""

from __future__ import annotations

import importlib
import sqlite3
import sys

from coadapt_lab.cli.app import app, err
from coadapt_lab.errors import LabError, write_failure

# importing a command module registers its commands: `--help` lists them in this order
COMMAND_MODULES = (
    "project",
    "proposals",
    "parts",
    "trials",
    "jog",
    "review",
    "policy",
    "design",
    "episode",
    "study",
)
for _module in COMMAND_MODULES:
    importlib.import_module(f"coadapt_lab.cli.{_module}")


def main() -> None:
    """Console-script entry point: map LabError to one stderr line and exit code 1."""
    import logging

    logging.basicConfig(format="warning: %(message)s", level=logging.WARNING, stream=sys.stderr)
    # the learner says when it compiles its update (seconds, once per machine or process)
    compile_log = logging.getLogger("coadapt_lab.compile")
    compile_log.setLevel(logging.INFO)
    compile_log.propagate = False
    note = logging.StreamHandler(sys.stderr)
    note.setFormatter(logging.Formatter("%(message)s"))
    compile_log.addHandler(note)
    try:
        app()
    except LabError as exc:
        err.print(f"error: {exc}", markup=False, soft_wrap=True)
        sys.exit(1)
    except KeyboardInterrupt:
        err.print("interrupted", markup=False)
        sys.exit(130)
    except (OSError, sqlite3.DatabaseError) as exc:
        message = write_failure(exc)
        if message is None:
            raise
        err.print(
            f"error: {message}: the command stopped and what it did not report was rolled back; "
            "fix it (free space) and run the same command again",
            markup=False,
            soft_wrap=True,
        )
        sys.exit(1)


if __name__ == "__main__":
    main()
