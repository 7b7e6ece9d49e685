"""Open recordings in the real rerun viewer and check what it shows (issue 16).

A headless viewer (rerun 0.41, rendering on Mesa's software Vulkan driver here: apt-get install
mesa-vulkan-drivers; WGPU_BACKEND=vulkan) opens each file; the check sets the time cursor, asks
the viewer which views it shows, fails on any view the viewer reports it could not draw or one
missing from the layout, and saves a screenshot of the whole window. A 3-D or 2-D view whose
screenshot is one flat colour fails too, and so does an expected view with nothing to draw on the
cursor's timeline: the viewer draws an empty plot's grid and "No data available." with no
report (its data on another timeline, or missing).

    python scripts/render_check.py [--project DIR] [--out docs/images]

Without --project it builds a small project: the simulated Daisy walking its scripted tripod
gait on the original design (a training and an evaluation episode), and the proposals.
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

SETTLE_S = 3.0
SCREENSHOT_TRIES = 3
EPISODE_VIEWS = {("3D", "robot"), ("TimeSeries", "reward and return"), ("TextLog", "events")}
# each expected to draw at the last design (the predicted value and the search are empty while
# every design is an initial one, as in the demonstration project)
PROPOSAL_VIEWS = {
    ("TimeSeries", "best evaluation: return"),
    ("TimeSeries", "parameters (mm)"),
    ("2D", "design plane (first two principal axes)"),
    ("TextDocument", "designs"),
}


def demonstration_project(root: Path, n_designs: int = 4) -> tuple[Path, Path]:
    """A project of a few designs (the original and random ones, the schedule's initial kind),
    each walked with the scripted tripod gait (a training and an evaluation episode); returns
    (the original design's evaluation recording, proposals.rrd)."""
    from coadapt_lab.adapters.registry import open_adapter
    from coadapt_lab.adapters.rollout import run_episode
    from coadapt_lab.project.directory import init_project, start_design
    from coadapt_lab.review.recording import record_episode, record_proposals
    from coadapt_lab.robots.gaits import Gait
    from coadapt_lab.trials.ingest import store_episode

    project = init_project(root, robot="daisy", seed=0, preset="quick")
    space = project.design_space
    designs = [
        space.original(),
        *(space.validate(v) for v in space.sample(np.random.default_rng(0), n_designs - 1)),
    ]
    adapter = open_adapter("pybullet-sim", "daisy", project.config.sim)
    gait, paths = Gait.of("daisy"), []
    try:
        for design in designs:
            design_id = start_design(project, design.as_dict(), "initial")
            adapter.mount(design)
            for seed, purpose in enumerate(("train", "eval")):
                clock = iter(range(10**6))
                episode, _ = run_episode(
                    adapter,
                    lambda obs, clock=clock: gait.action(next(clock), 20.0),
                    seed,
                    project.config.task,
                    purpose,
                    "pybullet-sim",
                )
                episode.metadata.update(policy="scripted tripod gait", adapter="pybullet-sim")
                episode_id = store_episode(project, design_id, episode)
                paths.append(record_episode(project, episode_id, design_id, episode))
    finally:
        adapter.close()
    proposals = record_proposals(project)
    project.close()
    return paths[1], proposals


# what a view draws, per archetype: a view whose origin holds none of these has nothing to show
DRAWN = (
    "Scalars:scalars", "BarChart:values", "Points2D:positions", "Points3D:positions",
    "Mesh3D:vertex_positions", "TextDocument:text", "TextLog:text",
)  # fmt: skip


def views_without_data(path: Path, views: list, timeline: str) -> list[str]:
    """The views, of those given, whose entities hold nothing drawable that is static or on
    `timeline` (the one the check's cursor is on)."""
    from coadapt_lab.review.recording import read_recording

    data = read_recording(path)
    timelines = {"time", "step", "design", "iteration"}
    empty = []
    for view in views:
        origin = view.origin.rstrip("/")
        batches = [
            b
            for entity, bs in data.items()
            if entity == origin or entity.startswith(f"{origin}/")
            for b in bs
        ]
        drawn = [
            b for b in batches
            if any(n in b.schema.names and b.column(n).null_count < len(b) for n in DRAWN)
            and (timeline in b.schema.names or not timelines & set(b.schema.names))
        ]  # fmt: skip
        if not drawn:
            empty.append(f"{path.name}: view {view.name!r} has no data on the {timeline!r} timeline")
    return empty


def check(client, path: Path, expected: set[tuple[str, str]], screenshot: Path) -> list[str]:
    """Problems the viewer shows with one recording (none: it drew every view)."""
    from PIL import Image

    from coadapt_lab.review.layout import TITLE_SEPARATOR

    result = client.open(str(path))
    store = result.store_ids[0]
    state = client.get_state()
    recording = next(r for r in state.recordings if r.store_id == store)
    timeline = next(t for t in recording.timelines if t.name in ("time", "design"))
    middle = (timeline.start + timeline.end) // 2
    if timeline.name == "time":
        client.set_time(
            "time", duration=np.timedelta64(int(middle), "ns"), play_state="paused", recording=store
        )
    else:
        client.set_time("design", sequence=int(timeline.end), play_state="paused", recording=store)
    time.sleep(SETTLE_S)  # the plots fit their axes over a few frames on a software renderer
    state = client.get_state()
    problems = [f"{path.name}: view {v.name!r}: {report}" for v in state.views for report in v.reports]
    # a view's kind, without what it shows ("robot — design-0001/episode-0002": "robot")
    shown = {(v.view_class, v.name.split(TITLE_SEPARATOR)[0]) for v in state.views}
    problems += [f"{path.name}: the layout has no {kind} view {name!r}" for kind, name in expected - shown]
    problems += views_without_data(
        path,
        [v for v in state.views if (v.view_class, v.name.split(TITLE_SEPARATOR)[0]) in expected],
        timeline.name,
    )
    screenshot.parent.mkdir(parents=True, exist_ok=True)
    saved = _screenshot(
        lambda: client.save_screenshot(str(screenshot)) or True, f"{path.name}: the window", problems
    )
    for view in state.views if saved else []:
        if view.view_class in ("3D", "2D"):
            image = _screenshot(
                lambda view_id=view.view_id: client.take_screenshot(view_id),
                f"{path.name}: view {view.name!r}",
                problems,
            )
            if image is not None and np.asarray(Image.open(io.BytesIO(image)).convert("L")).std() < 2.0:
                problems.append(f"{path.name}: view {view.name!r} is blank")
    client.close(store_ids=[store])
    return problems


def _screenshot(take: Callable[[], Any], what: str, problems: list[str]) -> Any:
    """`take()`'s answer, tried SCREENSHOT_TRIES times: a software renderer under load can miss
    the viewer's 15 s answer. None, and one problem line naming `what`, if every try failed."""
    for attempt in range(SCREENSHOT_TRIES):
        try:
            return take()
        except Exception as error:  # the viewer's timeout comes back as whatever its binding raises
            if attempt == SCREENSHOT_TRIES - 1:
                problems.append(f"{what}: no screenshot after {SCREENSHOT_TRIES} tries ({error})")
    return None


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--project", type=Path, help="a project whose newest episode and proposals to check")
    parser.add_argument("--out", type=Path, default=Path("render-check"), help="folder for the screenshots")
    parser.add_argument("--port", type=int, default=9876)
    args = parser.parse_args()
    os.environ.setdefault("WGPU_BACKEND", "vulkan")
    import rerun.experimental as rx

    with tempfile.TemporaryDirectory() as tmp:
        if args.project:
            recordings = args.project / "recordings"
            episode = sorted(recordings.glob("design-*/episode-*.rrd"))[-1]
            proposals = recordings / "proposals.rrd"
        else:
            episode, proposals = demonstration_project(Path(tmp) / "lab")
        viewer = Path(sys.executable).with_name("rerun")
        client = rx.ViewerClient.spawn(
            headless=True,
            port=args.port,
            hide_welcome_screen=True,
            executable_path=str(viewer) if viewer.exists() else None,
        )
        try:
            problems = check(client, episode, EPISODE_VIEWS, args.out / "episode.png")
            problems += check(client, proposals, PROPOSAL_VIEWS, args.out / "proposals.png")
        finally:
            client.quit()
    for problem in problems:
        print(f"render check: {problem}", file=sys.stderr)
    print(f"render check: {'FAILED' if problems else 'ok'}; screenshots in {args.out}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
