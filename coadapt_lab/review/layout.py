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

import functools
import math
from collections import Counter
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
    tint: tuple[int, int, int] | None = None  # one colour for the whole robot (its design's, in a comparison)

    @functools.cached_property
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
        """A joint as the viewer titles it, with the link it moves and the plot's units (rerun
        draws no axis titles): `shoulder (moves upper), rad`."""
        spec = next(j for j in self.model.description.joints if j.name == joint)
        _, short = self._split(joint)
        _, child = self._split(spec.child)
        # a torque joint's plot holds its commanded torque beside its measured angle
        model = self.model
        units = (
            "rad" if model.command_unit == "rad" else f"{model.command_name} {model.command_unit}, angle rad"
        )
        return f"{short} (moves {child}), {units}"

    def colour(self, link: str) -> tuple[int, int, int]:
        spec = self.model.description.link(link)
        if self.tint is not None:  # the body a lighter shade of the limbs' colour
            if link == self.model.description.root:
                return tuple((c + b) // 2 for c, b in zip(self.tint, BODY_COLOUR))  # type: ignore[return-value]
            return self.tint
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


TITLE_SEPARATOR = " — "  # between a view's kind and what it shows: "robot — design-0003/episode-0012"


# an episode's time axis runs this share past its end: the plots' legends sit there, in the
# top right corner, over no data (at the left they hid the episode's first second), and the last
# tick's label shows whole (rerun halves a label on the edge)
TIME_ROOM = 0.25
EPISODE_LEGEND = rrb.PlotLegend(corner="RightTop")


def time_axis(seconds: float) -> rrb.TimeAxis:
    """The `time` axis of an episode `seconds` long, from its start to TIME_ROOM past its end."""
    return rrb.TimeAxis(
        view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seconds=0.0),
            end=rrb.TimeRangeBoundary.absolute(seconds=seconds * (1 + TIME_ROOM)),
        )
    )


def episode_blueprint(names: RobotNames, label: str, reward_unit: str, seconds: float) -> rrb.Blueprint:
    """A large 3-D view of the robot, titled with the design and episode (`label`) it shows,
    beside reward and return (titled with what a reward of 1 pays for: rerun 0.41 draws no axis
    titles) and a tab per limb with each joint's target and measured position in one plot; under
    the robot, tabs for the events, the episode's facts and the design (the limbs' tabs alone fill
    the tab bar at 1600 px). The plots' time axes span the episode's `seconds` and room past its
    end for their legends (`time_axis`)."""
    axis = time_axis(seconds)
    limb_tabs = [
        rrb.Vertical(
            *[
                rrb.TimeSeriesView(
                    name=names.joint_title(joint),
                    origin=f"/{names.joint_entity(joint)}",
                    axis_x=axis,
                    plot_legend=EPISODE_LEGEND,
                )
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
                    name=f"robot{TITLE_SEPARATOR}{label}",
                    origin="/world",
                    time_ranges=_up_to_the_cursor(),
                ),
                rrb.Tabs(
                    rrb.TextLogView(name="events", origin="/events"),
                    rrb.TextDocumentView(name="episode", origin="/episode"),
                    rrb.TextDocumentView(name="design", origin="/design"),
                ),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(
                    name=f"reward and return{TITLE_SEPARATOR}reward {reward_unit}, return the sum",
                    origin="/rewards",
                    axis_x=axis,
                    plot_legend=EPISODE_LEGEND,
                ),
                rrb.Tabs(*limb_tabs),
                row_shares=[1, 2],
            ),
            column_shares=[3, 2],
        ),
        *_panels("time"),
    )


# parameters told apart in one plot: colours far apart in hue (Tableau's ten)
PARAMETER_COLOURS = (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (127, 127, 127),
)  # fmt: skip
# designs the x axis spans at least: zoomed in closer, rerun draws grid lines between designs
# and labels every one of them "#1"
MIN_DESIGN_SPAN = 8
LEGEND_ROOM = 0.4  # the x axis runs this share past the last design: the legend's corner holds no point
Y_MARGIN = 0.12  # of a plot's value span, above and below: no point on a plot's edge


def design_axis(n_designs: int) -> rrb.TimeAxis:
    """The `design` axis from design 0 to past the last, with room on the right for the legend."""
    end = max(math.ceil((n_designs + 1) * (1 + LEGEND_ROOM)), MIN_DESIGN_SPAN)
    return rrb.TimeAxis(
        view_range=rrb.TimeRange(
            start=rrb.TimeRangeBoundary.absolute(seq=0), end=rrb.TimeRangeBoundary.absolute(seq=end)
        )
    )


def value_axis(values: list[float]) -> rrb.ScalarAxis | None:
    """A plot's value axis over `values` with a margin each side (None: rerun's own, no data)."""
    if not values:
        return None
    low, high = min(values), max(values)
    margin = Y_MARGIN * (high - low) or 0.1 * max(abs(high), 1e-3)
    return rrb.ScalarAxis(range=(low - margin, high + margin))


def proposals_blueprint(space: DesignSpace, n_designs: int, plotted: dict[str, list[float]]) -> rrb.Blueprint:
    """Designs along the `design` timeline: the best evaluation's return and the critic's
    predicted value in plots of their own (different quantities), the parameters a plot per
    unit in distinct colours, each legend in a corner no design reaches; beside them the design
    plane and the search that proposed the design at the cursor; the table of every design
    across the bottom. `plotted`: each plot's values by its origin, for its value axis."""
    axis = design_axis(n_designs)
    legend = rrb.PlotLegend(corner="RightTop")
    # a unit's plot as tall as its legend needs: a row per parameter and one more
    per_unit = Counter(p.display_scale[1] for p in space.parameters)
    units = list(per_unit)
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Horizontal(
                        rrb.TimeSeriesView(
                            name="best evaluation: return", origin="/designs/return", axis_x=axis,
                            axis_y=value_axis(plotted.get("/designs/return", [])),
                            plot_legend=rrb.PlotLegend(visible=False),
                        ),
                        rrb.TimeSeriesView(
                            name="critic: predicted value", origin="/designs/predicted", axis_x=axis,
                            axis_y=value_axis(plotted.get("/designs/predicted", [])),
                            plot_legend=rrb.PlotLegend(visible=False),
                        ),
                    ),
                    *[
                        rrb.TimeSeriesView(
                            name=f"parameters ({unit})", origin=f"/designs/params/{unit}", axis_x=axis,
                            axis_y=value_axis(plotted.get(f"/designs/params/{unit}", [])),
                            plot_legend=legend,
                        )
                        for unit in units
                    ],
                    row_shares=[3] + [per_unit[unit] + 1 for unit in units],
                ),
                rrb.Vertical(
                    rrb.Spatial2DView(name="design plane (first two principal axes)", origin="/designs/plane"),
                    rrb.BarChartView(
                        name="search for the design at the cursor: best predicted value per iteration",
                        origin="/proposals/search",
                        plot_legend=rrb.PlotLegend(visible=False),
                    ),
                ),
                column_shares=[3, 2],
            ),
            rrb.TextDocumentView(name="designs", origin="/designs/summary"),
            row_shares=[3, 1],
        ),
        *_panels("design"),
    )  # fmt: skip


def comparison_blueprint(
    labels: list[str], spacing: float, reward_unit: str, seconds: float
) -> rrb.Blueprint:
    """Two designs' evaluations in one 3-D view on one clock, `spacing` m apart sideways, each
    robot in its design's colour and named above it, their ground tracks growing to the cursor,
    seen from behind and to the side so neither hides the other; their returns in one plot in the
    same colours (titled with what a reward of 1 pays for), their falls and ends as events, their
    figures and parameters in a table. The return plot's time axis spans the longer episode's
    `seconds` and room past its end for its legend."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                name=" vs ".join(labels),
                origin="/world",
                time_ranges=_up_to_the_cursor(),
                eye_controls=rrb.EyeControls3D(  # from behind and above, both robots ahead
                    position=(-1.9, -0.5 * spacing + 1.0, 1.4),
                    look_target=(0.5, -0.5 * spacing, 0.0),
                    eye_up=(0.0, 0.0, 1.0),
                ),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(
                    name=f"return{TITLE_SEPARATOR}the sum of rewards, {reward_unit}",
                    origin="/returns",
                    axis_x=time_axis(seconds),
                    plot_legend=EPISODE_LEGEND,
                ),
                rrb.TextLogView(name="events", origin="/events"),
                rrb.TextDocumentView(name="designs", origin="/designs"),
                row_shares=[2, 1, 2],
            ),
            column_shares=[3, 2],
        ),
        *_panels("time"),
    )


def _up_to_the_cursor() -> list[rrb.VisibleTimeRange]:
    """Everything from the start to the cursor (a ground track grows; meshes take the cursor's pose)."""
    return [
        rrb.VisibleTimeRange(
            timeline, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
        )
        for timeline in ("time", "step")
    ]


def _panels(timeline: str) -> list[rrb.BlueprintPart]:
    """The side panels closed, the time panel open on `timeline`: the layout gets the window."""
    return [
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=timeline),
    ]
