"""The rerun recording of a run: one `.rrd` file, written as the run goes.

Entity paths (`micad review`, runtime/records/review.py, reads them back, so they are a contract):

    world/workspace, world/obstacles           static outlines
    world/plan/path                            static: the object's planned path (x, y)
    world/plan/micads                          static: the MICaDs at every step's object pose
    world/object/nominal, world/object/micads  the object and its MICaDs at the current step
    world/robots/<id>/believed                 believed pose (arrow) and uncertainty disc;
                                               AnyValues x_m, y_m, heading_rad, radius_m (float64)
    world/robots/<id>/body                     the robot's body (its radius) at the believed pose
    world/robots/<id>/slack                    the slack circle its disc must fit (before a step)
    world/robots/<id>/target                   the step's target
    world/robots/<id>/fix                      the last fix asked for (accepted or not) and its bound
    fixes/<id>                                 every fix request: TextLog (why) + AnyValues status
                                               (accepted, rejected, none), phase (before-step,
                                               after-turn), step, radius_before_m, radius_after_m,
                                               fix_robot_id, fix_x_m, fix_y_m, fix_bound_m
    guarantee/<id>                             the check before each step: AnyValues radius_m,
                                               growth_m, start_slack_m, target_slack_m, margin_m,
                                               held, claim, decision
    robots/<id>/commands, robots/<id>/replies  TextLog (+ AnyValues of decoded replies)
    events                                     TextLog + AnyValues kind (event, state, step,
                                               fix-accepted, fix-rejected, fix-none, summary, ...)
    state                                      StateChange: the task state (queued, underway, ...)
    cameras/<id>/status                        TextLog: a camera found moved, and why
    plots/disc_radius/<id>, plots/progress     Scalars (progress = steps done / steps;
                                               AnyValues steps_done, steps beside it)
    plots/guarantee/<id>/{radius,radius_plus_growth,start_slack,target_slack}
                                               Scalars: radius vs slack before each step (m)
    sim/object, sim/robots/<id>                simulated ground truth (never read by the executive)
    summary                                    static AnyValues of the run's end (when it ended)

Recording properties: `micad`: run_name, robots, started_utc first (written when the recorder
is made, so even a run killed at once is identified), then plan_name, plan_hash, scene, steps,
step_kinds (each step's kind, in order), margin_m, ... (`log_plan`).

Timelines: `step` (sequence, the plan step being executed) and `time` (duration in seconds
since the run began, on the recorder's clock). rerun keeps the current time per thread, so every
method sets both timelines right before it logs: any thread (the simulated world's ground-truth
logger, say) may call any method; it logs at the step set last with `set_step`.

What a run records comes from its event stream (runtime/events.py): `follow(events)` maps each
event to its `log_*` call; the session logs the simulator's ground truth and the summary.

Units: metres and radians; the 2D view shows rerun's screen axes (y down). To the file at `path`
and, with `stream_url` (runtime/records/web_viewer.py), live to a viewer too: a viewer gone
mid-run costs the live view only (one warning). Layout: blueprint.py; colours: palette.py.
"""

from __future__ import annotations

import json
import math
import threading
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import rerun as rr
import rerun_bindings

from plans.geometry import to_world
from runtime import events as ev
from runtime.records import palette
from runtime.records.blueprint import blueprint, send_layout

if TYPE_CHECKING:
    from plans.plan import Plan

APPLICATION_ID = "micad"
PROPERTIES = "micad"
#: rerun's batcher writes at least this often (s). Completed steps and state changes are flushed
#: at once anyway; a longer tick makes fewer, larger chunks: 1.6 MB/min at 2 s against 5.5 MB/min
#: at rerun's default 0.2 s for three robots polled at 5 Hz.
FLUSH_TICK_S = 2.0
#: Longest wait (s) for the recording to reach the file on flush and close.
FLUSH_TIMEOUT_S = 10.0
#: Text log levels rerun knows.
LEVELS = ("TRACE", "DEBUG", "INFO", "WARN", "ERROR", "CRITICAL")
#: Opacity (0..255) of a robot's body drawn at its believed pose (its disc and arrow show on it).
BODY_ALPHA = 170

Pose = Sequence[float]  # (x_m, y_m, theta_rad)
Point = Sequence[float]  # (x_m, y_m)


def closed(vertices: np.ndarray) -> np.ndarray:
    """A polygon's outline as a line strip that returns to its first vertex."""
    return np.vstack([vertices, vertices[:1]])


class Recorder:
    """Writes one run to `path` (`.rrd`). Call `close()` on every exit path (or use `with`).

    `clock` gives seconds (monotonic); the `time` timeline is `clock() - start_s`. A resumed run
    passes `start_s = clock() - last_time_s` so that its time line continues, and `start_step`
    (the step it resumes at) so that what it logs before that step begins is not put at step 0.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        run_name: str,
        robot_ids: Sequence[str],
        clock: Callable[[], float] = time.monotonic,
        start_s: float | None = None,
        start_step: int = 0,
        application_id: str = APPLICATION_ID,
        flush_tick_s: float = FLUSH_TICK_S,
        stream_url: str | None = None,
        camera_ids: Sequence[str] = (),
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.robot_ids = tuple(robot_ids)
        self.run_name = run_name
        self.clock = clock
        self.start_s = clock() if start_s is None else float(start_s)
        self._lock = threading.Lock()
        self._step = int(start_step)
        self._closed = False
        self._object: np.ndarray | None = None  # object polygon (object frame), from log_plan
        self._micads: tuple[np.ndarray, float] | None = None  # centres (object frame), radius
        self._robot_radius_m = 0.2
        self._camera_ids = list(camera_ids)
        self._colors = palette.robot_colors(self.robot_ids)
        self._believed: dict[str, tuple[float, float]] = {}
        self.stream_url = stream_url
        self._stream_lost = False
        self._rec = rr.RecordingStream(
            application_id,
            recording_id=uuid.uuid4(),
            batcher_config=rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=flush_tick_s)),
        )
        if stream_url is None:
            self._rec.save(self.path)
        else:  # one recording, two places: the file (complete) and the live viewer
            self._rec.set_sinks(rr.FileSink(str(self.path)), rr.GrpcSink(stream_url))
        self._rec.send_recording_name(run_name)
        self._blueprint_sent = False
        self._log_identity()

    def _log_identity(self) -> None:
        """The run's identity (run name, robots, when it began), first and written to the file
        at once: a run killed within its first second still leaves a recording that says which
        run it was (`log_plan` adds the plan to the same properties later)."""
        with self._lock:
            if self._closed:
                return
            self._rec.send_property(
                PROPERTIES,
                rr.AnyValues(
                    run_name=self.run_name,
                    robots=list(self.robot_ids),
                    started_utc=datetime.now(UTC).isoformat(timespec="seconds"),
                ),
            )
            self._flush_locked(FLUSH_TIMEOUT_S)

    @property
    def step(self) -> int:
        return self._step

    def set_step(self, step: int) -> None:
        """Every later log call (from any thread) lands on timeline `step` = `step`."""
        self._step = int(step)

    def time_s(self) -> float:
        """Seconds since the run began (recorder clock)."""
        return self.clock() - self.start_s

    def _log(
        self, path: str, *archetypes: Any, time_s: float | None = None, step: int | None = None
    ) -> None:
        with self._lock:
            if self._closed:
                return  # a late log from another thread after close: nothing to write to
            self._rec.set_time("step", sequence=self._step if step is None else int(step))
            self._rec.set_time("time", duration=self.time_s() if time_s is None else float(time_s))
            self._rec.log(path, *archetypes)

    def _log_static(self, path: str, *archetypes: Any) -> None:
        with self._lock:
            if not self._closed:
                self._rec.log(path, *archetypes, static=True)

    def log_camera_view(
        self,
        camera_id: str,
        *,
        jpeg: bytes,
        blobs_px: np.ndarray,
        rejected_px: np.ndarray,
        leds_px: np.ndarray,
        led_labels: Sequence[str],
        time_s: float,
        step: int,
    ) -> None:
        """One camera's frame of a frame set the localizer used: the JPEG-encoded image, the
        accepted blobs, the rejected ones (strays) and the blobs matched to robots' LEDs (in the
        robot's colour; labels `robot_id:led`), under `cameras/<camera_id>/`, on the step and
        time of the frame. A camera the blueprint does not show yet is added to it."""
        base = f"cameras/{camera_id}"
        if camera_id not in self._camera_ids:
            self._camera_ids.append(camera_id)
            self._resend_blueprint()
        led_colors = [self._color(label.split(":", 1)[0]) for label in led_labels]
        parts = {
            "image": rr.EncodedImage(contents=jpeg, media_type="image/jpeg"),
            "blobs": rr.Points2D(np.reshape(blobs_px, (-1, 2)), radii=6.0, colors=[palette.BLOB]),
            "rejected": rr.Points2D(
                np.reshape(rejected_px, (-1, 2)), radii=6.0, colors=[palette.PROBLEM]
            ),
            "leds": rr.Points2D(
                np.reshape(leds_px, (-1, 2)),
                radii=3.0,
                labels=list(led_labels),
                colors=led_colors or None,
            ),
        }
        for leaf, archetype in parts.items():
            self._log(f"{base}/{leaf}", archetype, time_s=time_s, step=step)

    def log_camera_status(self, camera_id: str, status: str, reason: str) -> None:
        """A camera's health changed (`cameras/<id>/status`), and an event line saying why."""
        self._log(f"cameras/{camera_id}/status", rr.TextLog(f"{status}: {reason}", level="WARN"))
        self.log_event(reason, level="WARN", kind="camera", camera=camera_id, status=status)

    def log_localization(self, summary: Mapping[str, Any], *, time_s: float, step: int) -> None:
        """What one frame set gave: fixes per robot, refusals, cameras missing (text + JSON)."""
        self._log(
            "localizer/frame_sets",
            rr.TextLog(json.dumps(summary, sort_keys=True), level="INFO"),
            time_s=time_s,
            step=step,
        )

    def log_plan(self, plan: Plan, *, plan_name: str) -> None:
        """Workspace, obstacles, planned path and the MICaDs along it; the recording properties."""
        scene = plan.scene
        self._object = np.asarray(scene.object.vertices, dtype=float)
        self._micads = (np.asarray(plan.micads.centers, dtype=float), float(plan.micads.radius_m))
        self._robot_radius_m = float(scene.robot_radius_m)
        with self._lock:
            if self._closed:
                return
            self._rec.send_property(
                PROPERTIES,
                rr.AnyValues(
                    plan_name=plan_name,
                    plan_hash=plan.hash,
                    scene=scene.name,
                    steps=len(plan.steps),
                    step_kinds=[str(s.kind) for s in plan.steps],
                    robots=list(self.robot_ids),
                    run_name=self.run_name,
                    margin_m=float(plan.margin_m),
                    micad_radius_m=float(plan.micads.radius_m),
                    robot_radius_m=self._robot_radius_m,
                ),
            )
        x0, y0, x1, y1 = scene.workspace
        self._log_static(
            "world/workspace",
            rr.LineStrips2D(
                [closed(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float))],
                colors=[palette.WORKSPACE],
            ),
        )
        if scene.obstacles:
            self._log_static(
                "world/obstacles",
                rr.LineStrips2D(
                    [closed(o.array()) for o in scene.obstacles],
                    labels=[o.name for o in scene.obstacles],
                    colors=[palette.OBSTACLE],
                ),
            )
        if plan.path:
            self._log_static(
                "world/plan/path",
                rr.LineStrips2D(
                    [np.asarray([(p[0], p[1]) for p in plan.path], dtype=float)],
                    colors=[palette.PATH],
                ),
            )
        centres = (
            np.vstack([to_world(s.object, self._micads[0]) for s in plan.steps])
            if plan.steps
            else np.zeros((0, 2))
        )
        r = self._micads[1]
        self._log_static(
            "world/plan/micads",
            rr.Ellipses2D(
                centers=centres,
                half_sizes=np.full((len(centres), 2), r),
                colors=[palette.robot_rgb(i) + (60,) for i in range(len(centres))],
                line_radii=0.002,
            ),
        )
        self._send_blueprint()

    def _send_blueprint(self) -> None:
        # Sent after the plan, not when the file is opened: the blueprint is ~30 kB, and a file cut
        # short (SIGKILL) should hold the recording's properties and plan first.
        with self._lock:
            if not self._blueprint_sent and not self._closed:
                self._flush_locked(FLUSH_TIMEOUT_S)
                self._send_blueprint_locked()

    def _resend_blueprint(self) -> None:
        """The layout again, now with a camera it did not show (once it was sent at all)."""
        with self._lock:
            if self._blueprint_sent and not self._closed:
                self._send_blueprint_locked()

    def _send_blueprint_locked(self) -> None:
        send_layout(
            self._rec,
            blueprint(self.robot_ids, self._camera_ids),
            make_active=self.stream_url is not None,  # a live viewer opens on it at once
            make_default=True,
        )
        self._blueprint_sent = True

    def log_step(
        self,
        step: int,
        *,
        object_pose: Pose,
        targets: Sequence[Point],
        kind: str = "push",
        steps: int | None = None,
    ) -> None:
        """Step `step` begins: the nominal object pose, its MICaDs and each robot's target
        (`targets[i]` for `robot_ids[i]`)."""
        self.set_step(step)
        pose = tuple(float(v) for v in object_pose)
        parts: list[Any] = [rr.AnyValues(x_m=pose[0], y_m=pose[1], theta_rad=pose[2])]
        if self._object is not None:
            parts.append(
                rr.LineStrips2D([closed(to_world(pose, self._object))], colors=[palette.OBJECT])
            )
        self._log("world/object/nominal", *parts)
        if self._micads is not None:
            c = to_world(pose, self._micads[0])
            self._log(
                "world/object/micads",
                rr.Ellipses2D(
                    centers=c,
                    half_sizes=np.full((len(c), 2), self._micads[1]),
                    colors=[palette.robot_rgb(i) for i in range(len(c))],
                ),
            )
        if len(targets) != len(self.robot_ids):
            raise ValueError(f"{len(targets)} targets for {len(self.robot_ids)} robots")
        for rid, t in zip(self.robot_ids, targets):
            self.log_target(rid, t)
        of = f"/{steps}" if steps is not None else ""
        self.log_event(f"step {step}{of} ({kind}) begins", kind="step", step_kind=kind)

    def log_progress(self, steps_done: int, steps: int, *, flush: bool = True) -> None:
        """`steps_done` of `steps` completed (after the barrier); flushes to the file by default so
        a killed run keeps every completed step in its recording."""
        self._log(
            "plots/progress",
            rr.Scalars(steps_done / steps if steps else 0.0),
            rr.AnyValues(steps_done=int(steps_done), steps=int(steps)),
        )
        if flush:
            self.flush()

    def log_target(self, robot_id: str, target: Point) -> None:
        x, y = (float(v) for v in target)
        self._log(
            f"world/robots/{robot_id}/target",
            rr.Points2D([[x, y]], radii=0.01, colors=[self._color(robot_id)], labels=[robot_id]),
            rr.AnyValues(x_m=x, y_m=y),
        )

    def log_belief(self, robot_id: str, pose: Pose, radius_m: float) -> None:
        """The believed pose (x_m, y_m, heading_rad) and uncertainty disc of one robot, and its
        body there (a disc of the robot's radius in its colour, under the rest)."""
        x, y, th = (float(v) for v in pose)
        r = float(radius_m)
        arrow = self._robot_radius_m
        color = self._color(robot_id)
        self._believed[robot_id] = (x, y)
        self._log(
            f"world/robots/{robot_id}/body",
            rr.Points2D(
                [[x, y]],
                radii=self._robot_radius_m,
                colors=[color + (BODY_ALPHA,)],
                labels=[robot_id],
                show_labels=False,
                draw_order=5.0,
            ),
        )
        self._log(
            f"world/robots/{robot_id}/believed",
            rr.Ellipses2D(centers=[[x, y]], half_sizes=[[r, r]], colors=[color]),
            rr.Arrows2D(
                origins=[[x, y]],
                vectors=[[arrow * math.cos(th), arrow * math.sin(th)]],
                colors=[color],
            ),
            rr.AnyValues(x_m=x, y_m=y, heading_rad=th, radius_m=r),
        )
        self._log(f"plots/disc_radius/{robot_id}", rr.Scalars(r))

    def log_fix(
        self,
        robot_id: str,
        status: str,
        reason: str,
        *,
        fix_xy: Point | None = None,
        bound_m: float | None = None,
    ) -> None:
        """What became of a fix request (`status`: accepted, rejected, none, held, pause) and why.
        Rejections are warnings in the event log."""
        level = {"accepted": "INFO", "rejected": "WARN", "pause": "ERROR"}.get(status, "DEBUG")
        fields: dict[str, Any] = {"robot_id": robot_id}
        if fix_xy is not None:
            x, y = (float(v) for v in fix_xy)
            b = float(bound_m or 0.0)
            self._log(
                f"world/robots/{robot_id}/fix",
                rr.Points2D([[x, y]], radii=0.008, colors=[self._color(robot_id)]),
                rr.Ellipses2D(
                    centers=[[x, y]], half_sizes=[[b, b]], colors=[self._color(robot_id)]
                ),
                rr.AnyValues(x_m=x, y_m=y, bound_m=b, status=status),
            )
            fields.update(fix_x_m=x, fix_y_m=y, fix_bound_m=b)
        self.log_event(
            f"{robot_id}: fix {status}: {reason}", level=level, kind=f"fix-{status}", **fields
        )

    def log_fix_attempt(self, attempt: Mapping[str, Any]) -> None:
        """One fix request (`runtime.execution.gating.FixAttempt.to_dict()`): under `fixes/<robot id>`,
        and as an event with the fix drawn in the world (`log_fix`)."""
        rid = str(attempt["robot_id"])
        status = str(attempt["status"])
        fix = attempt.get("fix") or {}
        values: dict[str, Any] = {
            "status": status,
            "phase": str(attempt.get("phase", "")),
            # not `step`: a component of that name would shadow the step timeline on read-back
            "plan_step": int(attempt.get("step", self._step)),
            "radius_before_m": float(attempt.get("radius_before_m", math.nan)),
            "radius_after_m": float(attempt.get("radius_after_m", math.nan)),
        }
        if fix:
            values.update(
                fix_robot_id=str(fix["robot_id"]),
                fix_x_m=float(fix["x_m"]),
                fix_y_m=float(fix["y_m"]),
                fix_heading_rad=float(fix["heading_rad"]),
                fix_bound_m=float(fix["bound_m"]),
                fix_time_s=float(fix["time_s"]),
            )
        level = {"accepted": "INFO", "rejected": "WARN"}.get(status, "DEBUG")
        text = f"{rid}: fix {status} ({values['phase']}): {attempt.get('reason', '')}"
        self._log(
            f"fixes/{rid}",
            rr.TextLog(text, level=level),
            rr.AnyValues(**values),
            step=values["plan_step"],
        )
        self.log_fix(
            rid,
            status,
            str(attempt.get("reason", "")),
            fix_xy=(fix["x_m"], fix["y_m"]) if fix else None,
            bound_m=fix.get("bound_m") if fix else None,
        )

    def log_guarantee(self, robot_id: str, check: Mapping[str, Any], *, kind: str = "") -> None:
        """The guarantee of one robot before a step (`runtime.execution.gating.Check.to_dict()`): values
        under `guarantee/<id>`, radius vs slack plots under `plots/guarantee/<id>/`, and the
        slack at the start as a circle around the believed position (the disc must fit in it)."""
        r = float(check["radius_m"])
        g = float(check["growth_m"])
        values: dict[str, Any] = {
            "radius_m": r,
            "growth_m": g,
            "margin_m": float(check["margin_m"]),
            "held": bool(check["held"]),
            "claim": str(check["claim"]),
            "decision": kind,
            "hard_cap_m": float(check["hard_cap_m"]),
        }
        base = f"plots/guarantee/{robot_id}"
        self._log(f"{base}/radius", rr.Scalars(r))
        self._log(f"{base}/radius_plus_growth", rr.Scalars(r + g))
        for key in ("start_slack_m", "target_slack_m"):
            v = check.get(key)
            if v is not None:
                values[key] = float(v)
                self._log(f"{base}/{key[:-2]}", rr.Scalars(float(v)))
        self._log(f"guarantee/{robot_id}", rr.AnyValues(**values))
        slack = values.get("start_slack_m")
        at = self._believed.get(robot_id)
        if slack is not None and at is not None and math.isfinite(slack) and slack > 0:
            self._log(
                f"world/robots/{robot_id}/slack",
                rr.Ellipses2D(
                    centers=[at],
                    half_sizes=[[slack, slack]],
                    colors=[self._color(robot_id)],
                    line_radii=0.003,
                ),
            )

    def log_command(self, robot_id: str, text: str, *, raw: bytes | None = None) -> None:
        """A command sent to a robot, as text (`turn(0.5236 rad)`) and optionally its bytes."""
        self._log(f"robots/{robot_id}/commands", rr.TextLog(_with_raw(text, raw), level="DEBUG"))

    def log_reply(
        self,
        robot_id: str,
        text: str,
        *,
        fields: Mapping[str, Any] | None = None,
        raw: bytes | None = None,
    ) -> None:
        """A reply from a robot; `fields` (numbers, strings, booleans) are stored as values too."""
        parts: list[Any] = [rr.TextLog(_with_raw(text, raw), level="DEBUG")]
        values = {k: v for k, v in (fields or {}).items() if isinstance(v, (bool, int, float, str))}
        if values:
            parts.append(rr.AnyValues(**values))
        self._log(f"robots/{robot_id}/replies", *parts)

    def log_event(
        self, text: str, *, level: str = "INFO", kind: str = "event", **fields: Any
    ) -> None:
        """A line of the event log; `kind` and `fields` (plain values) are stored for review."""
        if level not in LEVELS:
            raise ValueError(f"level {level!r} is not one of {LEVELS}")
        values = {k: v for k, v in fields.items() if v is not None}
        self._log("events", rr.TextLog(text, level=level), rr.AnyValues(kind=kind, **values))

    def log_state(self, from_state: str | None, to_state: str, reason: str) -> None:
        """A task state change (Open-RMF-like: queued, underway, paused, completed, failed,
        canceled) with its reason; flushed to the file at once."""
        level = {"failed": "ERROR", "paused": "WARN", "canceled": "WARN"}.get(to_state, "INFO")
        self._log("state", rr.StateChange(state=to_state))
        self.log_event(
            f"state {from_state or '-'} -> {to_state}: {reason}",
            level=level,
            kind="state",
            from_state=from_state or "",
            to_state=to_state,
            reason=reason,
        )
        self.flush()  # the reason for a pause or failure must survive whatever happens next

    def log_summary(self, summary: Mapping[str, Any]) -> None:
        """The run's end (state, steps done, errors...): static values under `summary` and an event.
        Nested mappings are flattened with dots (`sim.object_final_error_m`)."""
        flat = {
            k: v for k, v in _flatten(summary).items() if isinstance(v, (bool, int, float, str))
        }
        self._log_static("summary", rr.AnyValues(**flat))
        self.log_event("summary: " + ", ".join(f"{k}={v}" for k, v in flat.items()), kind="summary")

    def log_sim_object(self, pose: Pose, *, time_s: float | None = None) -> None:
        x, y, th = (float(v) for v in pose)
        parts: list[Any] = [rr.AnyValues(x_m=x, y_m=y, theta_rad=th)]
        if self._object is not None:
            parts.append(
                rr.LineStrips2D(
                    [closed(to_world((x, y, th), self._object))], colors=[palette.TRUTH]
                )
            )
        self._log("sim/object", *parts, time_s=time_s)

    def log_sim_robot(self, robot_id: str, pose: Pose, *, time_s: float | None = None) -> None:
        x, y, th = (float(v) for v in pose)
        r = self._robot_radius_m
        self._log(
            f"sim/robots/{robot_id}",
            rr.Ellipses2D(centers=[[x, y]], half_sizes=[[r, r]], colors=[palette.TRUTH]),
            rr.Arrows2D(
                origins=[[x, y]],
                vectors=[[r * math.cos(th), r * math.sin(th)]],
                colors=[palette.TRUTH],
            ),
            rr.AnyValues(x_m=x, y_m=y, heading_rad=th),
            time_s=time_s,
        )

    def follow(self, events: ev.EventStream) -> None:
        """Record what `events` carries, at the entity paths of the module docstring (the
        journal's own events too: a completed step is a row of beliefs and progress)."""
        handlers: dict[type, Callable[[Any], None]] = {
            ev.PlanStarted: lambda e: self.log_plan(e.plan, plan_name=e.plan_name),
            ev.StepStarted: lambda e: self.log_step(
                e.step, object_pose=e.object_pose, targets=e.targets, kind=e.kind, steps=e.steps
            ),
            ev.StepCompleted: self._step_completed,
            ev.CommandSent: lambda e: self.log_command(e.robot_id, e.text, raw=e.raw),
            ev.ReplyReceived: lambda e: self.log_reply(
                e.robot_id, e.text, fields=e.fields, raw=e.raw
            ),
            ev.BeliefChanged: lambda e: self.log_belief(e.robot_id, e.pose, e.radius_m),
            ev.FixAttempted: lambda e: self.log_fix_attempt(e.attempt.to_dict()),
            ev.GateDecided: self._gate_decided,
            ev.StateChanged: lambda e: self.log_state(e.from_state, e.to_state, e.reason),
            ev.EventMessage: lambda e: self.log_event(
                e.text, level=e.level, kind=e.kind, **e.fields
            ),
            ev.RunEnded: lambda e: self.flush(),
            ev.CameraStatus: lambda e: self.log_camera_status(e.camera_id, e.status, e.reason),
        }
        for kind, handler in handlers.items():
            events.subscribe(handler, kind)

    def _step_completed(self, event: ev.StepCompleted) -> None:
        """After the barrier: each robot's belief, then the progress (flushed to the file)."""
        for b in event.beliefs:
            self.log_belief(b.robot_id, (b.x_m, b.y_m, b.heading_rad), b.radius_m)
        self.log_progress(event.step + 1, event.steps)

    def _gate_decided(self, event: ev.GateDecided) -> None:
        d = event.decision
        if d.pause:
            self.log_fix(d.robot_id, "pause", d.reason)
        self.log_guarantee(d.check.robot_id, d.check.to_dict(), kind=d.kind)

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> None:
        """Push everything logged so far to the file (blocks until written, at most `timeout_s`;
        rerun raises past it)."""
        with self._lock:
            if not self._closed:
                self._flush_locked(timeout_s)

    def _flush_locked(self, timeout_s: float) -> None:
        """Flush every sink. With a live stream, the viewer going away (rerun raises for the gRPC
        sink, the file sink is flushed all the same) ends the live view, not the run: said once
        in the event log, and later flushes ignore that sink's error."""
        try:
            self._rec.flush(timeout_sec=timeout_s)
        except RuntimeError as exc:
            if self.stream_url is None or "grpc" not in str(exc).lower():
                raise
            if not self._stream_lost:
                self._stream_lost = True
                self._rec.log(
                    "events",
                    rr.TextLog(f"live view lost ({self.stream_url}): {exc}", level="WARN"),
                    rr.AnyValues(kind="live-view-lost"),
                )

    def close(self) -> None:
        """Flush and close the file (writes rerun's footer). Idempotent; safe on every exit path."""
        self._send_blueprint()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._flush_locked(FLUSH_TIMEOUT_S)
            finally:
                self._rec.disconnect()
                # rerun frees a stream's threads and buffers once no Python object holds it and
                # orphans are swept (the layout's own stream: blueprint.send_layout)
                self._rec = None
                rerun_bindings.flush_and_cleanup_orphaned_recordings()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _color(self, robot_id: str) -> tuple[int, int, int]:
        return self._colors.get(robot_id, palette.robot_rgb(0))


def _with_raw(text: str, raw: bytes | None) -> str:
    return text if raw is None else f"{text}  [{raw.hex(' ')}]"


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}  # {"a": {"b": 1}} -> {"a.b": 1}
    for k, v in d.items():
        out.update(_flatten(v, f"{prefix}{k}.") if isinstance(v, Mapping) else {prefix + k: v})
    return out
