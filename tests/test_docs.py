"""The documentation that is generated or promised stays true."""

from pathlib import Path

from coadapt_lab.cli import app
from coadapt_lab.cli.reference import render

ROOT = Path(__file__).resolve().parent.parent


def test_the_cli_reference_is_generated_from_the_current_app():
    assert (ROOT / "docs" / "cli.md").read_text() == render(app), (
        "docs/cli.md is stale: run `python -m coadapt_lab.cli.reference > docs/cli.md`"
    )


def test_every_command_of_the_app_is_in_the_readme_overview():
    readme = (ROOT / "README.md").read_text()
    for line in render(app).splitlines():
        if line.startswith("## `coadapt-lab "):
            command = line.removeprefix("## `").removesuffix("`")
            assert command in readme, command


def test_every_doc_the_readme_names_exists():
    readme = (ROOT / "README.md").read_text()
    for name in (
        "docs/user-guide.md",
        "docs/cli.md",
        "docs/episode-format.md",
        "docs/adapter-guide.md",
        "docs/project-directory.md",
        "docs/recordings.md",
        "docs/next-design.md",
    ):
        assert name in readme and (ROOT / name).is_file(), name
