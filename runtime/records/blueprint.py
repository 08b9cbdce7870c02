"""The layout the rerun viewer opens a run on, sent with every recording and live stream.

Left, the floor map (`world/**` and the simulator's `sim/**`: scene, planned path, believed and
true object and robots, each robot's uncertainty disc and slack circle, fixes) over a row of the
cameras' views (frame, blobs, strays and the LEDs matched to each robot); right, one plot per
robot of its uncertainty radius against the slack it must fit in, the task state and the event
log (the robots' command traffic in tabs beside it). Nothing has to be arranged by hand.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb
from rerun import bindings
from rerun.recording_stream import get_application_id

from runtime.records import palette


def blueprint(robot_ids: Sequence[str], camera_ids: Sequence[str] = ()) -> rrb.Blueprint:
    """The default layout of a run of `robot_ids` whose localizer uses `camera_ids`."""
    floor = rrb.Spatial2DView(
        origin="/", contents=["+ /world/**", "+ /sim/**"], name="Floor map (m)"
    )
    left: list[rrb.Container | rrb.View] = [floor]
    if camera_ids:
        left.append(
            rrb.Horizontal(
                *[rrb.Spatial2DView(origin=f"/cameras/{cid}", name=cid) for cid in camera_ids]
            )
        )
    styles = series_styles(robot_ids)
    guarantees = [
        rrb.TimeSeriesView(
            origin=f"/plots/guarantee/{rid}",
            name=f"{rid}: radius vs slack (m)",
            overrides={p: s for p, s in styles.items() if p.startswith(f"/plots/guarantee/{rid}/")},
        )
        for rid in robot_ids
    ]
    right = rrb.Vertical(
        *guarantees,
        rrb.StateTimelineView(origin="/state", name="Task state"),
        rrb.Tabs(
            rrb.TextLogView(origin="/events", name="Events"),
            rrb.TimeSeriesView(
                origin="/plots/progress",
                name="Progress",
                overrides={"/plots/progress": styles["/plots/progress"]},
            ),
            *[rrb.TextLogView(origin=f"/robots/{rid}", name=f"{rid} traffic") for rid in robot_ids],
        ),
        row_shares=[2] * len(guarantees) + [1, 4],
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(*left, row_shares=[3, 1][: len(left)]),
            right,
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def series_styles(robot_ids: Sequence[str]) -> dict[str, rr.SeriesLines]:
    """Plot path -> the name and colour of its line (blueprint overrides): a robot's lines have
    its floor-map colour (the radius plus the step's growth lighter), the slacks it must stay
    under are grey."""
    styles: dict[str, rr.SeriesLines] = {}
    for rid, c in palette.robot_colors(robot_ids).items():
        light = tuple(int(v + (255 - v) * 0.5) for v in c)
        for leaf, color, name in (
            ("radius", c, f"{rid} radius"),
            ("radius_plus_growth", light, "radius + growth of the step"),
            ("start_slack", palette.SLACK, "slack at the start"),
            ("target_slack", palette.WORKSPACE, "slack at the target"),
        ):
            styles[f"/plots/guarantee/{rid}/{leaf}"] = rr.SeriesLines(colors=[color], names=[name])
    styles["/plots/progress"] = rr.SeriesLines(colors=[palette.PATH], names=["steps done / steps"])
    return styles


def send_layout(
    rec: rr.RecordingStream, layout: rrb.Blueprint, *, make_active: bool, make_default: bool
) -> None:
    """`rec.send_blueprint(layout, ...)`, without leaving a stream running per call.

    rerun 0.46's send_blueprint logs the layout into an in-memory stream of its own, sends that,
    and never stops the stream: one native thread and its buffers per call, for the process's
    life (a process that runs many sessions grew ~2 threads and ~10 MB per run). The same steps
    here, and the layout's stream is disconnected once its contents are sent."""
    stream = rr.RecordingStream._from_native(
        bindings.new_blueprint(
            application_id=get_application_id(recording=rec),
            make_default=False,
            make_thread_default=False,
            default_enabled=True,
        )
    )
    try:
        stream.set_time("blueprint", sequence=0)
        layout.to_blueprint()._log_to_stream(stream)
        memory = stream.memory_recording()
        bindings.send_blueprint(
            memory.storage, make_active, make_default, recording=rec.to_native()
        )
    finally:
        stream.disconnect()
