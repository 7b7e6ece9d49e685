"""The recordings in the real rerun viewer (issue 16): scripts/render_check.py opens an episode and
the proposals in a headless viewer on Mesa's software Vulkan driver, and fails on a view the viewer
cannot draw, a view missing from the layout or a blank 3-D or 2-D view."""

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import cli_env

LAVAPIPE = Path("/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "render_check.py"


@pytest.mark.slow  # spawns the real viewer and renders on the CPU: about 30 s
@pytest.mark.skipif(
    not LAVAPIPE.exists(), reason="needs a Vulkan driver: apt-get install mesa-vulkan-drivers"
)
def test_the_viewer_draws_every_view_of_an_episode_and_of_the_proposals(tmp_path):
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(tmp_path), "--port", "9879"],
        capture_output=True, text=True, timeout=240, env=cli_env({"WGPU_BACKEND": "vulkan"}),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "render check: ok" in result.stdout
    for name in ("episode.png", "proposals.png"):
        assert (tmp_path / name).stat().st_size > 50_000  # a rendered window, not an empty image
