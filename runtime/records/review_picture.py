"""The picture of `micad review RUN.rrd --png OUT.png`: what a recorded run did, top down.

Everything comes from the recording (`runtime/records/review.py` reads it; entity paths in
`runtime/records/recorder.py`): the workspace and obstacles, the planned object path, the object at the
first and the last step the run reached, each robot's believed track with its uncertainty disc
every few steps (the discs are a few millimetres on a floor of metres, so they are drawn
magnified, by the factor the legend gives), the fixes asked for (accepted: +, rejected: x), and
where the run stopped when it paused, failed or was canceled (a red square on each robot) and
why (the state changes, in a band of text below the drawing). In simulation, when the recording holds the
simulator's ground truth, the true robot tracks (dashed) and the true object at the end.

Top down, y up, axes in metres, the title inside the picture, the legend in the right margin.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from runtime.records.drawing import Canvas
    from runtime.records.review import Row, RunReview

#: Longest side of the workspace in the picture (px) unless a scale is given.
AUTO_SIZE_PX = 1400
#: Margins (px): left (y tick labels), top (title), bottom (x tick labels; the notes below
#: them). The right margin is as wide as the legend needs.
LEFT_PX, TOP_PX, BOTTOM_PX = 64, 56, 56
#: About this many uncertainty discs along each robot's track.
DISCS_PER_TRACK = 12
#: Discs are magnified to draw the median one about this large (px radius).
DISC_TARGET_PX = 12.0
STOP_STATES = ("paused", "failed", "canceled")


class NothingToDraw(ValueError):
    """The recording holds nothing to draw (killed before it logged its plan)."""


@dataclass(frozen=True)
class Track:
    """One robot's positions in log order: x_m, y_m (n,), the step of each and, for believed
    tracks, the uncertainty radius (m) of each."""

    robot_id: str
    xy_m: np.ndarray
    steps: tuple[int, ...]
    radius_m: tuple[float, ...] = ()


@dataclass(frozen=True)
class FixMark:
    robot_id: str
    x_m: float
    y_m: float
    status: str
    step: int


@dataclass(frozen=True)
class Stop:
    """Where the run stopped: its state, the step it was at, why, and each robot's believed
    position then (robot id -> (x_m, y_m))."""

    state: str
    step: int | None
    reason: str
    at: dict[str, tuple[float, float]]
    object_xy_m: tuple[float, float] | None = None  # the object's planned place then


@dataclass(frozen=True)
class RunPicture:
    """What the picture shows, read from a recording (metres)."""

    title: str
    bounds_m: tuple[float, float, float, float]
    workspace: np.ndarray | None
    obstacles: tuple[tuple[str, np.ndarray], ...]
    plan_path: np.ndarray | None
    object_first: np.ndarray | None  # outline at the first step logged
    object_last: np.ndarray | None  # outline at the last step logged
    true_object: np.ndarray | None  # the simulator's object at the end
    robot_ids: tuple[str, ...]
    believed: tuple[Track, ...]
    truth: tuple[Track, ...]
    fixes: tuple[FixMark, ...]
    stops: tuple[Stop, ...]
    notes: tuple[str, ...]
    robot_radius_m: float = 0.2
    disc_steps: frozenset[int] = field(default_factory=frozenset)
    disc_every: int = 1  # a disc every this many steps (and at the last)


def picture_of_run(
    rows: Sequence[Row], props: Mapping[str, Mapping[str, Any]], rv: RunReview
) -> RunPicture:
    """The picture's contents from the recording's rows and properties and its review."""
    import numpy as np

    from runtime.records.recorder import PROPERTIES
    from runtime.records.review import step_counts

    meta = props.get(PROPERTIES, {})
    ids = tuple(rv.robots) or tuple(
        sorted({r.entity.split("/")[2] for r in rows if r.entity.startswith("world/robots/")})
    )
    workspace = _first_strip(rows, "world/workspace")
    obstacles = _obstacles(rows)
    plan_path = _first_strip(rows, "world/plan/path")
    nominal = [r for r in rows if r.entity == "world/object/nominal" and _strips(r)]
    truth_object = [r for r in rows if r.entity == "sim/object" and _strips(r)]
    believed, truth = [], []
    for rid in ids:
        b = _track(rows, f"world/robots/{rid}/believed", rid, with_radius=True)
        if b is not None:
            believed.append(b)
        t = _track(rows, f"sim/robots/{rid}", rid)
        if t is not None:
            truth.append(t)
    fixes = tuple(
        FixMark(
            r.entity.split("/", 1)[1],
            float(r.values["fix_x_m"]),
            float(r.values["fix_y_m"]),
            str(r.values.get("status")),
            int(r.values.get("plan_step", r.step or 0)),
        )
        for r in rows
        if r.entity.startswith("fixes/") and "fix_x_m" in r.values
    )
    stops = _stops(rows, ids)
    pts = [a for a in (workspace, plan_path) if a is not None]
    pts += [o for _, o in obstacles] + [t.xy_m for t in (*believed, *truth)]
    if not pts:
        raise NothingToDraw(
            f"{rv.path}: nothing to draw: the recording holds no plan and no robot position"
            + (f" (the run was {rv.note})" if rv.note else "")
        )
    allpts = np.vstack(pts)
    if workspace is not None:
        bounds = tuple(float(v) for v in (*workspace.min(axis=0), *workspace.max(axis=0)))
    else:  # no workspace logged: what was seen, with room for the robots
        pad = float(meta.get("robot_radius_m", 0.2)) + 0.1
        lo, hi = allpts.min(axis=0) - pad, allpts.max(axis=0) + pad
        bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    counts = step_counts(rv)
    done = counts.progress(rv.steps_done) if counts else f"{rv.steps_done} steps done"
    title = (
        f"run {rv.run_name or '?'}: plan {rv.plan_name or '?'}"
        f"{f' (scene {rv.scene})' if rv.scene else ''}: {rv.state or 'state unknown'}, {done}, "
        f"{rv.duration_s:.1f} s"
    )
    steps_seen = sorted({s for t in believed for s in t.steps})
    k = max(1, math.ceil(len(steps_seen) / DISCS_PER_TRACK))
    disc_steps = frozenset(steps_seen[::k]) | ({steps_seen[-1]} if steps_seen else set())
    return RunPicture(
        title=title,
        bounds_m=bounds,  # type: ignore[arg-type]
        workspace=workspace,
        obstacles=obstacles,
        plan_path=plan_path,
        object_first=_strips(nominal[0])[0] if nominal else None,
        object_last=_strips(nominal[-1])[0] if nominal else None,
        true_object=_strips(truth_object[-1])[0] if truth_object else None,
        robot_ids=ids,
        believed=tuple(believed),
        truth=tuple(truth),
        fixes=fixes,
        stops=stops,
        notes=_notes(rv),
        robot_radius_m=float(meta.get("robot_radius_m", 0.2)),
        disc_steps=disc_steps,
        disc_every=k,
    )


def draw_run(picture: RunPicture, px_per_m: float | None = None) -> Canvas:
    """The picture drawn; `px_per_m` None: the longest side of the bounds is AUTO_SIZE_PX."""
    import numpy as np

    from runtime.records import drawing
    from runtime.records.drawing import (
        ROBOT_COLORS,
        Canvas,
        legend_width_px,
        notes_height_px,
        picture_size_px,
    )

    xmin, ymin, xmax, ymax = picture.bounds_m
    if px_per_m is None:
        px_per_m = AUTO_SIZE_PX / max(xmax - xmin, ymax - ymin)
    magnify = _disc_magnification(picture, px_per_m)
    entries = _legend(picture, magnify)
    right = legend_width_px(entries)
    # what happened, in words, in a band below the axes as wide as the picture and as tall as
    # the words need (the reason of a pause can be long)
    width, _ = picture_size_px(picture.bounds_m, px_per_m, (LEFT_PX, TOP_PX, right, BOTTOM_PX))
    notes = [(n, drawing.BLACK) for n in picture.notes]
    notes_width = width - LEFT_PX - 16
    bottom = BOTTOM_PX + (notes_height_px(notes, notes_width) if notes else 0)
    canvas = Canvas(
        picture.bounds_m,
        px_per_m=px_per_m,
        margin_px=(LEFT_PX, TOP_PX, right, bottom),
        scale="--px-per-m",
    )
    color = {rid: ROBOT_COLORS[i % len(ROBOT_COLORS)] for i, rid in enumerate(picture.robot_ids)}
    if picture.workspace is not None:
        canvas.polyline(picture.workspace, drawing.BLACK, 2, closed=True)
    for _, outline in picture.obstacles:
        canvas.polygon(outline, drawing.OBSTACLE_COLOR, fill=True)
        canvas.polygon(outline, (110, 110, 110), 1)
    for name, outline in picture.obstacles:
        canvas.polygon_label(outline, name)
    if picture.object_first is not None:
        canvas.polygon(picture.object_first, drawing.OBJECT_COLOR, fill=True)
        canvas.polygon(picture.object_first, drawing.BLACK, 1)
    if picture.object_last is not None:
        canvas.polygon(picture.object_last, drawing.BLACK, 2)
    if picture.plan_path is not None:
        canvas.polyline(picture.plan_path, drawing.PATH_COLOR, 2)
    if picture.true_object is not None:
        canvas.dashed_polyline(
            np.vstack([picture.true_object, picture.true_object[:1]]), drawing.TRUTH_COLOR, 2
        )
    for track in picture.believed:
        canvas.polyline(track.xy_m, color.get(track.robot_id, drawing.BLACK), 2)
    for rid, x, y, r in drawn_discs(picture):
        canvas.circle((x, y), r * magnify, color.get(rid, drawing.BLACK), 2)
    for track in picture.truth:
        canvas.dashed_polyline(track.xy_m, drawing.TRUTH_COLOR, 1, dash_px=6.0)
    for f in picture.fixes:
        if f.status == "rejected":
            canvas.marker((f.x_m, f.y_m), drawing.PROBLEM_COLOR, "cross", 6)
        else:
            canvas.marker((f.x_m, f.y_m), color.get(f.robot_id, drawing.BLACK), "plus", 5)
    middle = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
    start = picture.object_first.mean(axis=0) if picture.object_first is not None else middle
    for stop in picture.stops:  # labelled away from where the object was meant to be then
        for rid, at in stop.at.items():
            canvas.marker(at, drawing.PROBLEM_COLOR, "square", 5)
            canvas.label_beside(
                at,
                picture.robot_radius_m / 2,
                stop.object_xy_m if stop.object_xy_m is not None else middle,
                f"{rid}: {stop.state} at step {stop.step}",
                drawing.PROBLEM_COLOR,
                0.45,
            )
    for track in picture.believed:  # names beside each track's start, away from the object
        c = color.get(track.robot_id, drawing.BLACK)
        canvas.label_beside(track.xy_m[0], picture.robot_radius_m / 2, start, track.robot_id, c)
    canvas.title(picture.title)
    canvas.axes()
    canvas.legend(entries)
    if notes:
        canvas.notes(notes, (LEFT_PX, canvas.height_px - bottom + BOTTOM_PX - 4, notes_width))
    return canvas


def _legend(picture: RunPicture, magnify: float) -> list[tuple[str, tuple[int, int, int], str]]:
    from runtime.records import drawing
    from runtime.records.drawing import ROBOT_COLORS

    entries = [
        (f"{rid}: believed track", ROBOT_COLORS[i % len(ROBOT_COLORS)], "line")
        for i, rid in enumerate(picture.robot_ids)
    ]
    discs = [r for *_, r in drawn_discs(picture)]
    if discs:
        scale = "true size" if magnify == 1 else f"radius x{magnify:g}"
        entries.append(
            (
                f"uncertainty disc every {picture.disc_every} steps ({scale}; "
                f"{min(discs) * 1000:.1f} to {max(discs) * 1000:.1f} mm)",
                drawing.GREY,
                "disc",
            )
        )
    if picture.truth:
        entries.append(("true track (simulator)", drawing.TRUTH_COLOR, "dashed"))
    if picture.plan_path is not None:
        entries.append(("planned object path", drawing.PATH_COLOR, "line"))
    if picture.object_first is not None:
        entries.append(("object at the first step", drawing.OBJECT_COLOR, "fill"))
        entries.append(("object at the last step reached", drawing.BLACK, "line"))
    if picture.true_object is not None:
        entries.append(("true object at the end (simulator)", drawing.TRUTH_COLOR, "dashed"))
    accepted = sum(f.status != "rejected" for f in picture.fixes)
    rejected = len(picture.fixes) - accepted
    if picture.fixes:
        entries.append((f"fix accepted ({accepted})", drawing.BLACK, "plus"))
        entries.append((f"fix rejected ({rejected})", drawing.PROBLEM_COLOR, "cross"))
    if picture.stops:
        entries.append(("where the run stopped", drawing.PROBLEM_COLOR, "square"))
    if picture.obstacles:
        entries.append(("obstacle", drawing.OBSTACLE_COLOR, "fill"))
    return entries


def drawn_discs(picture: RunPicture) -> list[tuple[str, float, float, float]]:
    """The uncertainty discs drawn: (robot id, x_m, y_m, radius_m) at each robot's first belief
    of every step in `picture.disc_steps`."""
    out = []
    for track in picture.believed:
        shown: set[int] = set()
        for (x, y), step, r in zip(track.xy_m, track.steps, track.radius_m):
            if step in picture.disc_steps and step not in shown:
                shown.add(step)
                out.append((track.robot_id, float(x), float(y), float(r)))
    return out


def _disc_magnification(picture: RunPicture, px_per_m: float) -> float:
    """A 1-2-5 factor (at least 1) that draws the median disc about DISC_TARGET_PX in radius:
    discs of millimetres on a floor of metres would be invisible at true size."""
    import numpy as np

    radii = [r for *_, r in drawn_discs(picture) if r > 0]
    if not radii:
        return 1.0
    rough = DISC_TARGET_PX / (float(np.median(radii)) * px_per_m)
    if rough <= 1.0:
        return 1.0
    power = 10.0 ** math.floor(math.log10(rough))
    return max(k * power for k in (1.0, 2.0, 5.0) if k * power <= rough)


def _notes(rv: RunReview) -> tuple[str, ...]:
    lines = []
    if rv.truncated:
        lines.append("The recording was cut short (the run was killed); drawn: what was saved.")
    for c in rv.state_changes:
        if c["to"] in STOP_STATES or c["to"] == "completed":
            t = "" if c["time_s"] is None else f"{c['time_s']:.1f} s, "
            lines.append(f"{t}step {c['step']}: {c['to']}: {c['reason']}")
    if rv.fixes.get("asked"):
        lines.append("fixes: " + ", ".join(f"{k} {v}" for k, v in rv.fixes.items()))
    for f in rv.rejected_fixes[:3]:
        lines.append(f"step {f['step']}: {f['reason']}")
    if len(rv.rejected_fixes) > 3:
        lines.append(f"... and {len(rv.rejected_fixes) - 3} more rejected fixes")
    if rv.sim_final:
        lines.append(
            "simulation: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in rv.sim_final.items())
        )
    return tuple(lines)


def _stops(rows: Sequence[Row], ids: Sequence[str]) -> tuple[Stop, ...]:
    """Each pause, failure or cancel, with every robot's last believed position before it."""
    stops = []
    last: dict[str, tuple[float, float]] = {}
    where: tuple[float, float] | None = None
    for r in rows:
        if r.entity == "world/object/nominal" and "x_m" in r.values:
            where = (float(r.values["x_m"]), float(r.values["y_m"]))
        elif r.entity.startswith("world/robots/") and r.entity.endswith("/believed"):
            if "x_m" in r.values:
                last[r.entity.split("/")[2]] = (float(r.values["x_m"]), float(r.values["y_m"]))
        elif (
            r.entity == "events"
            and r.values.get("kind") == "state"
            and r.values.get("to_state") in STOP_STATES
        ):
            stops.append(
                Stop(
                    str(r.values["to_state"]),
                    r.step,
                    str(r.values.get("reason", "")),
                    {rid: last[rid] for rid in ids if rid in last},
                    where,
                )
            )
    return tuple(stops)


def _strips(row: Row) -> list[np.ndarray]:
    import numpy as np

    strips = row.values.get("LineStrips2D:strips") or []
    return [np.asarray(s, dtype=float).reshape(-1, 2) for s in strips if len(s) >= 2]


def _track(rows, entity: str, robot_id: str, *, with_radius: bool = False) -> Track | None:
    """The positions logged under `entity` as a Track (None when there are none); `with_radius`:
    with the uncertainty radius logged beside each (a believed track)."""
    import numpy as np

    rs = [r for r in rows if r.entity == entity and "x_m" in r.values]
    if not rs:
        return None
    return Track(
        robot_id,
        np.array([(r.values["x_m"], r.values["y_m"]) for r in rs], dtype=float),
        tuple(int(r.step or 0) for r in rs),
        tuple(float(r.values.get("radius_m", 0.0)) for r in rs) if with_radius else (),
    )


def _first_strip(rows: Sequence[Row], entity: str) -> np.ndarray | None:
    for r in rows:
        if r.entity == entity:
            strips = _strips(r)
            if strips:
                return strips[0]
    return None


def _obstacles(rows: Sequence[Row]) -> tuple[tuple[str, np.ndarray], ...]:
    for r in rows:
        if r.entity == "world/obstacles":
            strips = _strips(r)
            labels = r.values.get("LineStrips2D:labels") or []
            labels = [labels] if isinstance(labels, str) else list(labels)
            names = labels + [f"obstacle {i + 1}" for i in range(len(labels), len(strips))]
            return tuple(zip(names, strips))
    return ()


def _fmt(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)
