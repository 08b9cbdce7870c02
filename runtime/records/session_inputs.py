"""What a session of a run was run with: the fleet, the rig, and where the robots were.

Every session (the first run and each resume) keeps in its run folder

- `session-N/fleet.yaml`: the fleet as it was read (`runtime.config.fleet_to_dict`, every
  setting explicit), user names and passwords taken out of every URL: a record, never a secret;
- `session-N/rig.yaml`: the rig file as it was, URLs likewise without their credentials;
- an `inputs` record in the journal (runtime/records/journal.py): the fleet's and the rig's
  absolute paths (None: the built-in fleet, or no rig), the copies' names, and whether the
  robots were simulated in this process (`in-process`) or reached over their links (`wire`).

`micad run --resume DIR` reads the last session's record to resume with the same fleet and rig
(runtime/session.py); `micad review` names each session's.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from plans.fields import DataFileError, FieldReader, write_atomic

WIRE = "wire"
IN_PROCESS = "in-process"
#: `scheme://user:password@host`: the credentials a copy leaves out.
_CREDENTIALS = re.compile(r"(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*://)[^/@\s'\"]*@")


class InputsError(DataFileError):
    """A resume whose inputs are not the run's; the message says which and how to resume."""


@dataclass(frozen=True)
class SessionInputs:
    """One session's inputs (see the module docstring); paths absolute, copies relative to the
    run folder."""

    session: int
    robots: str  # WIRE or IN_PROCESS
    fleet_path: str | None
    fleet_copy: str
    rig_path: str | None
    rig_copy: str | None

    def to_json(self) -> dict[str, Any]:
        return {
            "session": self.session,
            "robots": self.robots,
            "fleet_path": self.fleet_path,
            "fleet_copy": self.fleet_copy,
            "rig_path": self.rig_path,
            "rig_copy": self.rig_copy,
        }

    def describe(self) -> str:
        """`fleet F (robots on the wire), rig R` for a person."""
        fleet = self.fleet_path or "the built-in fleet"
        where = "robots on the wire" if self.robots == WIRE else "robots simulated in-process"
        return f"fleet {fleet} ({where}), rig {self.rig_path or 'none (open loop)'}"


def without_credentials(text: str) -> str:
    """`text` with the `user:password@` part of every URL removed."""
    return _CREDENTIALS.sub(lambda m: m.group("scheme"), text)


def save_inputs(run_dir: Path, session: int, fleet: Any, rig_path: str | Path | None):
    """Write the copies of session `session` into `run_dir` and return its `SessionInputs`."""
    from runtime.config import fleet_to_dict

    folder = f"session-{session}"
    fleet_copy = f"{folder}/fleet.yaml"
    text = yaml.safe_dump(fleet_to_dict(fleet), sort_keys=False)
    write_atomic(run_dir / fleet_copy, without_credentials(text))
    rig_copy = None
    if rig_path is not None:
        rig_copy = f"{folder}/rig.yaml"
        rig_text = Path(rig_path).read_text(encoding="utf-8")
        write_atomic(run_dir / rig_copy, without_credentials(rig_text))
    source = str(fleet.source)
    return SessionInputs(
        session=session,
        robots=IN_PROCESS if fleet.is_sim else WIRE,
        fleet_path=None if source.startswith("<") else str(Path(source).resolve()),
        fleet_copy=fleet_copy,
        rig_path=None if rig_path is None else str(Path(rig_path).resolve()),
        rig_copy=rig_copy,
    )


def read_inputs(r: FieldReader, obj: dict) -> SessionInputs:
    """An `inputs` record of a journal (`r` names its file and line)."""
    keys = ("kind", "session", "robots", "fleet_path", "fleet_copy", "rig_path", "rig_copy")
    d = r.mapping(obj, "", required=keys, optional=("wall_time",))

    def path_or_none(key: str) -> str | None:
        return None if d[key] is None else r.string(d[key], key)

    return SessionInputs(
        session=r.integer(d["session"], "session", minimum=1),
        robots=r.string(d["robots"], "robots", choices=(WIRE, IN_PROCESS)),
        fleet_path=path_or_none("fleet_path"),
        fleet_copy=r.string(d["fleet_copy"], "fleet_copy"),
        rig_path=path_or_none("rig_path"),
        rig_copy=path_or_none("rig_copy"),
    )


@dataclass(frozen=True)
class ResumeInputs:
    """What a resume runs with: the run's plan copy (or the plan given), its fleet (loaded),
    its rig (or the updated one given), and notes for the operator (cameras changed)."""

    plan_path: Path
    fleet: Any  # runtime.config.Fleet
    rig_path: Path | None
    notes: tuple[str, ...] = ()


def resume_inputs(
    run_dir: Path, last: SessionInputs | None, plan_path: Path, fleet_path, fleet, rig_path
) -> ResumeInputs:
    """The inputs of a resume of `run_dir` whose last session ran with `last` (None: a run
    recorded before sessions kept their inputs), given the plan and what the operator named
    (each None when not named; `fleet` a loaded Fleet that wins over `fleet_path`). Refused
    (InputsError, one
    line) when it names another fleet, would switch between wire and in-process robots, or
    gives a rig with other cameras or robots."""
    from runtime.config import default_fleet, load_fleet

    plan = Path(plan_path)
    if last is None:
        if fleet is None:
            fleet = load_fleet(fleet_path) if fleet_path is not None else default_fleet()
        return ResumeInputs(plan, fleet, None if rig_path is None else Path(rig_path))
    if fleet is None:
        if fleet_path is not None and str(Path(fleet_path).resolve()) != last.fleet_path:
            raise InputsError(
                f"{run_dir}: the run drives the fleet {last.fleet_path or 'built in (simulated)'}"
                f", not {fleet_path}; resume with `micad run --resume {run_dir}`"
            )
        if last.fleet_path is None:
            fleet = default_fleet()
        elif not Path(last.fleet_path).is_file():
            raise InputsError(
                f"{last.fleet_path}: the run's fleet file is gone (its copy: "
                f"{run_dir / last.fleet_copy}); put it back to resume"
            )
        else:
            fleet = load_fleet(last.fleet_path)
    _same_robots(run_dir, last, fleet)
    notes: tuple[str, ...] = ()
    if rig_path is None:
        rig_path = last.rig_path
    elif last.rig_path is not None and str(Path(rig_path).resolve()) != last.rig_path:
        notes = _rig_update(run_dir, last.rig_path, rig_path)
    return ResumeInputs(plan, fleet, None if rig_path is None else Path(rig_path), notes)


def _same_robots(run_dir: Path, last: SessionInputs, fleet: Any) -> None:
    """Refuse a fleet whose robots are not those of the run (ids and addresses, and wire or
    in-process)."""
    from plans.fields import load_yaml
    from runtime.config import fleet_to_dict

    robots = IN_PROCESS if fleet.is_sim else WIRE
    if robots != last.robots:
        raise InputsError(
            f"{run_dir}: the run's robots are {last.robots} ({last.describe()}); this resume "
            f"would drive {robots} robots ({fleet.source}): resume with the run's fleet"
        )
    copy = load_yaml(run_dir / last.fleet_copy, InputsError)
    was = [(r["id"], r["url"]) for r in copy["robots"]]
    now = [(r["id"], without_credentials(r["url"])) for r in fleet_to_dict(fleet)["robots"]]
    if was != now:
        raise InputsError(
            f"{fleet.source}: robots {now} are not the run's {was} "
            f"({run_dir / last.fleet_copy}); resume with the fleet the run was started with"
        )


def _rig_update(run_dir: Path, was_path: str, now_path: str | Path) -> tuple[str, ...]:
    """An updated rig: the same cameras and robots as the run's, calibrations may differ.
    Returns the note naming the cameras that changed; InputsError otherwise."""
    from calibration.rig import load_rig

    if not Path(was_path).is_file():
        return (f"rig {now_path}: the run's rig {was_path} is gone; using the one given",)
    was, now = load_rig(was_path), load_rig(now_path)
    cams_was, cams_now = [c.id for c in was.cameras], [c.id for c in now.cameras]
    robots_was = sorted(p.robot_id for p in was.patterns)
    robots_now = sorted(p.robot_id for p in now.patterns)
    if cams_was != cams_now or robots_was != robots_now:
        raise InputsError(
            f"{now_path}: cameras {cams_now} and robots {robots_now} are not the run's "
            f"({was_path}: cameras {cams_was}, robots {robots_was}); a resume may update the "
            "rig's calibrations, not change its cameras"
        )
    changed = [c.id for c, d in zip(was.cameras, now.cameras) if _camera_key(c) != _camera_key(d)]
    what = f"cameras {', '.join(changed)} changed" if changed else "no camera changed"
    return (f"rig {now_path} instead of the run's {was_path}: {what}",)


def _camera_key(cam: Any) -> tuple:
    """What makes a rig camera the same: its calibration file's bytes, source, mount and
    settings."""
    return (
        Path(cam.calibration_path).read_bytes(),
        cam.source,
        cam.mount,
        sorted(cam.settings.items()),
    )
