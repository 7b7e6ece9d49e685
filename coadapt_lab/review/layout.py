"""What a recording looks like in the rerun viewer: entity names a lab reads (a leg by its pair
and side, as the design parameters name it), colours per limb group, and the blueprints sent
with every file, so the viewer opens on the robot, its reward and return, and each limb's
joints (target beside measured) instead of rerun's automatic eight one-line plots.

Entity layout of an episode (recordings/design-NNNN/episode-MMMM.rrd):
  world/robot/<limb>/<link>     link meshes and their per-step transforms (world/robot/<link>
                                for links outside a limb, e.g. the chassis)
  world/robot/<root>/heading    an arrow along the body's +x (the reward's forward)
  world/trail                   the base's ground track, one point per step
  rewards/reward, rewards/return
  joints/<limb>/<joint>/target, .../measured
  design, episode, events       the design table, the episode's facts, falls and terminations
"""

from __future__ import annotations

from dataclasses import dataclass

import rerun.blueprint as rrb

from coadapt_lab.robots.designs import DesignSpace
from coadapt_lab.robots.model import RobotModel

# a colour per limb group (RGB), so front, middle and rear legs are told apart at a glance
GROUP_COLOURS = {
    "front": (230, 126, 34),
    "middle": (46, 160, 67),
    "rear": (52, 120, 220),
}
OTHER_LIMB_COLOURS = ((200, 80, 160), (120, 90, 200), (30, 170, 170), (190, 170, 40))
BODY_COLOUR = (150, 150, 155)
TARGET_COLOUR = (140, 140, 140)


@dataclass(frozen=True)
class RobotNames:
    """How one robot's links and joints are named in its recordings."""

    model: RobotModel
    world: str = "world"  # the entity the robot lives under (one per design in a comparison)

    @property
    def labels(self) -> dict[str, str]:
        return self.model.description.limb_labels()

    def _split(self, name: str) -> tuple[str | None, str]:
        limb, sep, short = name.partition("/")
        return (self.labels[limb], short) if sep and limb in self.labels else (None, name)

    def link_entity(self, link: str) -> str:
        label, short = self._split(link)
        return f"{self.world}/robot/{label}/{short}" if label else f"{self.world}/robot/{short}"

    def joint_entity(self, joint: str) -> str:
        label, short = self._split(joint)
        return f"joints/{label}/{short}" if label else f"joints/{short}"

    def groups(self) -> dict[str, list[str]]:
        """Tab name -> its joints, in joint order: one tab per limb, or one for a robot without limbs."""
        tabs: dict[str, list[str]] = {}
        for joint in self.model.joint_names:
            label, _ = self._split(joint)
            tabs.setdefault(label or "joints", []).append(joint)
        return tabs

    def joint_title(self, joint: str) -> str:
        """A joint as the viewer titles it, with the link it moves: `shoulder (moves upper)`."""
        spec = next(j for j in self.model.description.joints if j.name == joint)
        _, short = self._split(joint)
        _, child = self._split(spec.child)
        return f"{short} (moves {child})"

    def colour(self, link: str) -> tuple[int, int, int]:
        spec = self.model.description.link(link)
        if spec.limb is None:
            return BODY_COLOUR if link == self.model.description.root else OTHER_LIMB_COLOURS[0]
        if spec.group in GROUP_COLOURS:
            base = GROUP_COLOURS[spec.group]
        else:
            limbs = [limb.name for limb in self.model.description.limbs]
            base = OTHER_LIMB_COLOURS[limbs.index(spec.limb) % len(OTHER_LIMB_COLOURS)]
        if self.labels.get(spec.limb, "").endswith("right"):  # the right of a pair a shade darker
            return tuple(int(c * 0.7) for c in base)  # type: ignore[return-value]
        return base


def episode_blueprint(names: RobotNames) -> rrb.Blueprint:
    """A large 3-D view of the robot beside reward and return, and a tab per limb with each
    joint's target and measured position in one plot; the design and the episode's facts."""
    limb_tabs = [
        rrb.Vertical(
            *[
                rrb.TimeSeriesView(name=names.joint_title(joint), origin=f"/{names.joint_entity(joint)}")
                for joint in joints
            ],
            name=tab,
        )
        for tab, joints in names.groups().items()
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(
                    name="robot",
                    origin="/world",
                    # the ground track grows from the start to the cursor; meshes and transforms
                    # show the cursor's pose
                    time_ranges=[
                        rrb.VisibleTimeRange(
                            timeline,
                            start=rrb.TimeRangeBoundary.infinite(),
                            end=rrb.TimeRangeBoundary.cursor_relative(),
                        )
                        for timeline in ("time", "step")
                    ],
                ),
                rrb.TextLogView(name="events", origin="/events"),
                row_shares=[5, 1],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="reward and return", origin="/rewards"),
                rrb.Tabs(
                    *limb_tabs,
                    rrb.TextDocumentView(name="episode", origin="/episode"),
                    rrb.TextDocumentView(name="design", origin="/design"),
                ),
                row_shares=[1, 2],
            ),
            column_shares=[3, 2],
        ),
        *_panels("time"),
    )


def proposals_blueprint(space: DesignSpace) -> rrb.Blueprint:
    """Designs along the `design` timeline: best evaluation and predicted value in one plot, the
    parameters in mm and in degrees (a plot per unit), the designs on their first two principal axes, the optimiser's
    progress and every design's summary."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.TimeSeriesView(
                    name="best evaluation return and predicted value", origin="/designs/objective"
                ),
                *[
                    rrb.TimeSeriesView(name=f"parameters ({unit})", origin=f"/designs/params/{unit}")
                    for unit in dict.fromkeys(p.display_scale[1] for p in space.parameters)
                ],
                rrb.TimeSeriesView(name="optimiser: best predicted value per iteration", origin="/proposals"),
            ),
            rrb.Vertical(
                rrb.Spatial2DView(name="design plane (first two principal axes)", origin="/designs/plane"),
                rrb.TextDocumentView(name="designs", origin="/designs/summary"),
            ),
            column_shares=[3, 2],
        ),
        *_panels("design"),
    )


def comparison_blueprint(labels: list[str]) -> rrb.Blueprint:
    """Two designs' evaluations in one 3-D view on one clock, their returns in one plot."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name=" vs ".join(labels), origin="/world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="return", origin="/returns"),
                rrb.TextDocumentView(name="designs", origin="/designs"),
            ),
            column_shares=[3, 2],
        ),
        *_panels("time"),
    )


def _panels(timeline: str) -> list[rrb.BlueprintPart]:
    """The side panels closed, the time panel open on `timeline`: the layout gets the window."""
    return [
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=timeline),
    ]
