"""The recordings in the real rerun viewer (issue 16): scripts/render_check.py opens an episode and
the proposals in a headless viewer on Mesa's software Vulkan driver, and fails on a view the viewer
cannot draw, a view missing from the layout, a blank 3-D or 2-D view, or an expected view with no
data on the cursor's timeline."""

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import rerun as rr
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


def test_a_plot_whose_data_sits_on_another_timeline_is_found_empty(tmp_path):
    """What the viewer drew with no report (issue 38): the proposals' optimiser plot, its values on
    an 'iteration' timeline while the layout opened on 'design'. Read from the file, no viewer."""
    sys.path.insert(0, str(SCRIPT.parent))
    from render_check import views_without_data

    path = tmp_path / "plots.rrd"
    stream = rr.RecordingStream("render-check-test")
    stream.save(str(path))
    stream.log("series", rr.SeriesLines(names="static style only"), static=True)
    stream.send_columns(
        "elsewhere/search",
        indexes=[rr.TimeColumn("iteration", sequence=np.arange(1, 4))],
        columns=rr.Scalars.columns(scalars=np.array([3.0, 2.0, 1.0])),
    )
    stream.set_time("design", sequence=1)
    stream.log("drawn/value", rr.Scalars(1.5))
    stream.log("notes", rr.TextDocument("a table"), static=True)
    stream.flush()
    views = [SimpleNamespace(name=n, origin=o) for n, o in
             (("search", "/elsewhere"), ("value", "/drawn"), ("style only", "/series"), ("notes", "/notes"))]  # fmt: skip
    empty = views_without_data(path, views, "design")
    assert [line.split("view ")[1].split(" has")[0] for line in empty] == ["'search'", "'style only'"]


def test_a_screenshot_that_times_out_is_tried_again_and_then_named_not_raised():
    """Item 5 of issue 38: a software renderer under load can miss the viewer's 15 s answer."""
    sys.path.insert(0, str(SCRIPT.parent))
    from render_check import SCREENSHOT_TRIES, _screenshot

    answers = iter([TimeoutError("no answer in 15 s"), TimeoutError("no answer in 15 s"), b"png"])

    def slow_then_fine():
        answer = next(answers)
        if isinstance(answer, Exception):
            raise answer
        return answer

    problems: list[str] = []
    assert _screenshot(slow_then_fine, "episode.rrd: view 'robot'", problems) == b"png" and problems == []

    calls = []

    def never():
        calls.append(1)
        raise RuntimeError("viewer did not answer")

    assert _screenshot(never, "episode.rrd: view 'robot'", problems) is None
    assert len(calls) == SCREENSHOT_TRIES
    assert problems == [
        f"episode.rrd: view 'robot': no screenshot after {SCREENSHOT_TRIES} tries (viewer did not answer)"
    ]
