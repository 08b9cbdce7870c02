"""The plan file model (`micad-plan/1`): what the planner writes and the executive loads.

`docs/plan-format.md` is the contract. This module holds the data classes and their file form:
`save_plan` / `load_plan` (YAML, atomic), `plan_to_dict` / `plan_from_dict`, and the content
hash. Loading validates every field and raises `PlanError` naming file, key path and problem;
saving validates first, so the planner can never write a file the executive would refuse.
"""

from __future__ import annotations

import enum
import hashlib
import json
import math
import os
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from plans.fields import DataFileError, FieldReader, key_path, load_yaml, write_atomic
from plans.micad import MicadMethod, Micads
from plans.path import ObjectPath, rotation_radius_m
from plans.scene import Scene, scene_from_dict

PLAN_FORMAT = "micad-plan/1"
UNITS = {"length": "m", "angle": "rad"}
#: How far (m, rad) a path end or a step's object may be from what the path and scene say.
CONSISTENCY_TOLERANCE = 1e-6
TOP_KEYS = ("format", "units", "planner", "scene", "micads", "margin_m", "path", "steps", "hash")


class PlanError(DataFileError):
    """A plan file that cannot be used; the message names file, key path and problem."""


class StepKind(enum.StrEnum):
    """What a step is for: APPROACH (robots on their way to the discs at p(0)), PUSH (Algorithm
    1 steps) or GRASP (the final immobilizing grasp g(1)). The values are the plan file's."""

    APPROACH = "approach"
    PUSH = "push"
    GRASP = "grasp"


@dataclass(frozen=True)
class Step:
    """One barrier step: every robot drives a straight segment to its target (world frame, m).

    `t` is the path parameter in [0, 1] of the object configuration `object` (x_m, y_m,
    theta_rad) the step is planned for; `kind` what it is for (a `StepKind`; its value is
    taken too). `robots[i]` is the target of the robot assigned to MICaD i (edge
    `micads.edges[i]`).
    """

    t: float
    object: tuple[float, float, float]
    robots: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    kind: StepKind

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", StepKind(self.kind))


@dataclass(frozen=True)
class Plan:
    """A validated plan. `steps[0]` is where the robots stand when a run begins.

    `planner` holds version (str), seed (int), created (ISO-8601 str), timings_s
    ({phase: seconds}) and optionally options ({name: scalar}).
    """

    scene: Scene
    micads: Micads
    margin_m: float
    path: tuple[tuple[float, float, float], ...]
    steps: tuple[Step, ...]
    planner: dict[str, Any]
    hash: str = ""
    source: str = field(default="<plan>", compare=False)


def object_path(plan: Plan) -> ObjectPath:
    """p(t) of the plan: its waypoints with the scene's rotation radius (see plans.path)."""
    return ObjectPath.from_waypoints(plan.path, rotation_radius_m(plan.scene))


# --- writing ------------------------------------------------------------------------------


def plan_content(plan: Plan) -> dict[str, Any]:
    """Everything of the plan file but `hash`, as plain YAML/JSON data (keys in file order)."""
    m = plan.micads
    planner: dict[str, Any] = {
        "version": plan.planner.get("version"),
        "seed": plan.planner.get("seed"),
        "created": plan.planner.get("created"),
        "timings_s": {
            str(k): _num(v) for k, v in dict(plan.planner.get("timings_s") or {}).items()
        },
    }
    if plan.planner.get("options"):
        planner["options"] = {str(k): _scalar(v) for k, v in dict(plan.planner["options"]).items()}
    return {
        "format": PLAN_FORMAT,
        "units": dict(UNITS),
        "planner": planner,
        "scene": _floats(plan.scene.to_dict()),
        "micads": {
            "edges": [int(e) for e in m.edges],
            "radius_m": _num(m.radius_m),
            "method": str(m.method),
            "centers": [[_num(x), _num(y)] for x, y in m.centers],
            "contacts": [[_num(x), _num(y)] for x, y in m.contacts],
            "normal_point": [_num(m.normal_point[0]), _num(m.normal_point[1])],
        },
        "margin_m": _num(plan.margin_m),
        "path": [[_num(v) for v in q] for q in plan.path],
        "steps": [
            {
                "t": _num(s.t),
                "object": [_num(v) for v in s.object],
                "robots": [[_num(x), _num(y)] for x, y in s.robots],
                "kind": str(s.kind),
            }
            for s in plan.steps
        ],
    }


def canonical_json(content: dict[str, Any]) -> str:
    """The hashed form: JSON, keys sorted, no spaces, floats in shortest round-trip form."""
    return json.dumps(
        content, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False
    )


def content_hash(content: dict[str, Any]) -> str:
    """sha256 (hex) of the canonical JSON of `content` (the plan without `hash`), UTF-8."""
    body = {k: v for k, v in content.items() if k != "hash"}
    return hashlib.sha256(canonical_json(body).encode("utf-8")).hexdigest()


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """The plan file's data, `hash` included (computed from the content, not `plan.hash`).
    Does not validate (see save_plan); a NaN raises ValueError from the JSON encoder."""
    content = plan_content(plan)
    content["hash"] = content_hash(content)
    return content


#: libyaml's emitter with PyYAML's safe representer (what yaml.safe_dump uses, written the same
#: way, a few times faster); PyYAML's own where libyaml is missing.
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def save_plan(plan: Plan, path: str | os.PathLike) -> Plan:
    """Validate `plan` and write it to `path` atomically (the old file survives any failure).

    Returns the plan as a reader will see it (hash filled in, `source` = path). Raises
    PlanError (naming the key) for an invalid plan; nothing is written then.
    """
    path = Path(path)
    written = plan_from_dict({**plan_content(plan), "hash": "0" * 64}, str(path), check_hash=False)
    content = plan_content(written)  # exactly what a reader will rebuild and hash
    digest = content_hash(content)
    data = {**content, "hash": digest}
    text = (
        f"# MICaD plan ({PLAN_FORMAT}); see docs/plan-format.md. Units: metres, radians.\n"
        + yaml.dump(
            data,
            Dumper=_DUMPER,
            sort_keys=False,
            default_flow_style=None,
            allow_unicode=True,
            width=120,
        )
    )
    write_atomic(path, text)
    return replace(written, hash=digest)


def _num(v: Any) -> Any:
    """Numbers as floats (so 1 and 1.0 hash alike); anything else unchanged, for the validator."""
    if isinstance(v, (bool, np.bool_)):
        return v
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    return v


def _floats(data: Any) -> Any:
    """Every number in nested lists/mappings as a float (the scene has no integer fields)."""
    if isinstance(data, dict):
        return {k: _floats(v) for k, v in data.items()}
    if isinstance(data, (list, tuple)):
        return [_floats(v) for v in data]
    return _num(data)


def _scalar(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    return v


# --- reading ------------------------------------------------------------------------------


def load_plan(path: str | os.PathLike) -> Plan:
    """Read and validate a plan file; raises PlanError naming file, key path and problem."""
    data = load_yaml(path, PlanError, "plan")
    return plan_from_dict(data, str(path))


def plan_from_dict(data: Any, source: str = "<plan>", *, check_hash: bool = True) -> Plan:
    """Validate plan data (as parsed from YAML) into a Plan; checks the hash unless told not to."""
    r = FieldReader(source, PlanError)
    if data is None:
        r.fail("", f"empty; expected a {PLAN_FORMAT} mapping")
    r.expect_format(data, PLAN_FORMAT)  # a scene (or fleet, rig ...) given for a plan: say so
    d = r.mapping(data, "", required=TOP_KEYS)
    if d["format"] != PLAN_FORMAT:
        r.fail("format", f"expected {PLAN_FORMAT!r}, got {d['format']!r}")
    units = r.mapping(d["units"], "units", required=list(UNITS))
    for k, unit in UNITS.items():
        if units[k] != unit:
            r.fail(key_path("units", k), f"expected {unit!r}, got {units[k]!r}")
    planner = _read_planner(r, d["planner"])
    scene = scene_from_dict(d["scene"], source, prefix="scene", error=PlanError)
    micads = _read_micads(r, d["micads"], scene)
    margin = r.number(d["margin_m"], "margin_m", non_negative=True)
    if margin >= micads.radius_m:
        r.fail(
            "margin_m",
            f"expected a margin smaller than the MICaD radius {micads.radius_m} m, got {margin}",
        )
    path = _read_path(r, d["path"], scene)
    steps = _read_steps(
        r, d["steps"], scene, ObjectPath.from_waypoints(path, rotation_radius_m(scene))
    )
    stored = r.string(d["hash"], "hash")
    if len(stored) != 64 or any(c not in "0123456789abcdef" for c in stored):
        r.fail("hash", f"expected 64 lowercase hex digits (sha256), got {stored!r}")
    plan = Plan(
        scene=scene,
        micads=micads,
        margin_m=margin,
        path=path,
        steps=steps,
        planner=planner,
        hash=stored,
        source=source,
    )
    if check_hash:
        actual = content_hash(plan_content(plan))
        if stored != actual:
            r.fail(
                "hash",
                f"does not match the content (content hashes to {actual}, file says {stored}): "
                "the plan was edited or damaged after planning; plan again",
            )
    return plan


def _read_planner(r: FieldReader, value: Any) -> dict[str, Any]:
    p = r.mapping(
        value, "planner", required=["version", "seed", "created", "timings_s"], optional=["options"]
    )
    out: dict[str, Any] = {
        "version": r.string(p["version"], "planner.version"),
        "seed": r.integer(p["seed"], "planner.seed", minimum=0),
    }
    created = r.string(p["created"], "planner.created")
    try:
        datetime.fromisoformat(created)
    except ValueError:
        r.fail("planner.created", f"expected an ISO-8601 date and time, got {created!r}")
    out["created"] = created
    timings = p["timings_s"]
    if not isinstance(timings, dict):
        r.fail(
            "planner.timings_s",
            f"expected a mapping of phase name to seconds, got {type(timings).__name__}",
        )
    out["timings_s"] = {}
    for k, v in timings.items():
        if not isinstance(k, str) or not k:
            r.fail("planner.timings_s", f"expected phase names as strings, got {k!r}")
        out["timings_s"][k] = r.number(v, key_path("planner.timings_s", k), non_negative=True)
    if p.get("options") is not None:
        opts = p["options"]
        if not isinstance(opts, dict):
            r.fail(
                "planner.options",
                f"expected a mapping of option name to value, got {type(opts).__name__}",
            )
        out["options"] = {}
        for k, v in opts.items():
            where = key_path("planner.options", str(k))
            if not isinstance(k, str) or not k:
                r.fail("planner.options", f"expected option names as strings, got {k!r}")
            if isinstance(v, float) and not math.isfinite(v):
                r.fail(where, f"expected a finite number, got {v}")
            if not isinstance(v, (str, int, float, bool)):
                r.fail(where, f"expected a string, number or boolean, got {type(v).__name__}")
            out["options"][k] = v
    return out


def _read_micads(r: FieldReader, value: Any, scene: Scene) -> Micads:
    m = r.mapping(
        value,
        "micads",
        required=["edges", "radius_m", "method", "centers", "contacts", "normal_point"],
    )
    n = len(scene.object.vertices)
    items = r.sequence(m["edges"], "micads.edges", length=3)
    edges = tuple(r.integer(e, key_path("micads.edges", i), minimum=0) for i, e in enumerate(items))
    for i, e in enumerate(edges):
        if e >= n:
            r.fail(
                key_path("micads.edges", i),
                f"expected an edge index below {n} (the object has {n} edges), got {e}",
            )
    if len(set(edges)) != 3:
        r.fail("micads.edges", f"expected three different edges, got {list(edges)}")
    radius = r.number(m["radius_m"], "micads.radius_m", positive=True)
    method = MicadMethod(
        r.string(m["method"], "micads.method", choices=[x.value for x in MicadMethod if x.found])
    )
    centers = _points(r, m["centers"], "micads.centers")
    contacts = _points(r, m["contacts"], "micads.contacts")
    normal = r.vector(m["normal_point"], "micads.normal_point", 2)
    return Micads(
        edges=edges,
        radius_m=radius,
        centers=centers,
        contacts=contacts,  # type: ignore[arg-type]
        normal_point=normal,
        method=method,
    )  # type: ignore[arg-type]


def _points(r: FieldReader, value: Any, path: str) -> tuple[tuple[float, float], ...]:
    items = r.sequence(value, path, length=3)
    return tuple(r.vector(p, key_path(path, i), 2) for i, p in enumerate(items))  # type: ignore[misc]


def _read_path(r: FieldReader, value: Any, scene: Scene) -> tuple[tuple[float, float, float], ...]:
    items = r.sequence(value, "path", min_length=2)
    path = tuple(r.vector(q, key_path("path", i), 3) for i, q in enumerate(items))
    tol = CONSISTENCY_TOLERANCE
    if max(abs(a - b) for a, b in zip(path[0], scene.start)) > tol:
        r.fail("path[0]", f"expected the scene's start {list(scene.start)}, got {list(path[0])}")
    end, goal = path[-1], scene.goal
    turns = (end[2] - goal[2]) / (2 * math.pi)
    if (
        max(abs(end[0] - goal[0]), abs(end[1] - goal[1])) > tol
        or abs(turns - round(turns)) * 2 * math.pi > tol
    ):
        r.fail(
            key_path("path", len(path) - 1),
            f"expected the scene's goal {list(goal)} (theta up to whole turns), got {list(end)}",
        )
    return path  # type: ignore[return-value]


def _read_steps(r: FieldReader, value: Any, scene: Scene, p: ObjectPath) -> tuple[Step, ...]:
    items = r.sequence(value, "steps", min_length=2)
    steps = []
    xmin, ymin, xmax, ymax = scene.workspace
    for i, item in enumerate(items):
        where = key_path("steps", i)
        s = r.mapping(item, where, required=["t", "object", "robots", "kind"])
        t = r.number(s["t"], key_path(where, "t"))
        if not 0.0 <= t <= 1.0:
            r.fail(key_path(where, "t"), f"expected a path parameter in [0, 1], got {t}")
        obj = r.vector(s["object"], key_path(where, "object"), 3)
        robots = _points(r, s["robots"], key_path(where, "robots"))
        for j, q in enumerate(robots):
            if not (xmin <= q[0] <= xmax and ymin <= q[1] <= ymax):
                r.fail(
                    key_path(key_path(where, "robots"), j),
                    f"robot target {list(q)} is outside the workspace {list(scene.workspace)}",
                )
        kind = StepKind(
            r.string(s["kind"], key_path(where, "kind"), choices=[k.value for k in StepKind])
        )
        expected = p.pose(t)
        if np.max(np.abs(np.asarray(obj) - expected)) > CONSISTENCY_TOLERANCE:
            r.fail(
                key_path(where, "object"),
                f"expected p({t}) = {[float(v) for v in expected]} from the path, got {list(obj)}",
            )
        steps.append(Step(t=t, object=obj, robots=robots, kind=kind))  # type: ignore[arg-type]
    if steps[0].kind != StepKind.APPROACH:
        r.fail(
            "steps[0].kind",
            "expected the first step to be an approach (robots at or on their way to g(0)), "
            f"got {steps[0].kind}",
        )
    for i, s in enumerate(steps):
        where = key_path("steps", i)
        if i and s.t < steps[i - 1].t:
            r.fail(
                key_path(where, "t"),
                f"expected t to be non-decreasing, got {s.t} after {steps[i - 1].t}",
            )
        if i == len(steps) - 1:
            if s.kind != StepKind.GRASP or s.t != 1.0:
                r.fail(
                    key_path(where, "kind"),
                    f"expected the last step to be the grasp at t = 1, got {s.kind} at t = {s.t}",
                )
        elif s.kind == StepKind.GRASP:
            r.fail(key_path(where, "kind"), "expected the grasp only as the last step")
        if s.kind == StepKind.APPROACH:
            if i and steps[i - 1].kind != StepKind.APPROACH:
                r.fail(
                    key_path(where, "kind"),
                    f"expected approach steps only at the start, got one after a {steps[i - 1].kind} step",
                )
            if s.t != 0.0:
                r.fail(key_path(where, "t"), f"expected t = 0 for an approach step, got {s.t}")
    return tuple(steps)
