"""The fleet file (`micad-fleet/1`): which robots to drive, how, and how far to trust odometry.

A fleet has exactly three robots; robot i drives the plan's `robots[i]` targets. Only `format`,
`robots` and each robot's `id` and `url` are required; everything else has the defaults of
`DEFAULT_FLEET_YAML` (the fleet `micad run PLAN` uses without `--fleet`).
`docs/operator-guide.md` describes every key. Units: metres, radians, seconds.

To add a section (the cameras of the localizer stage), add its key to `_OPTIONAL_KEYS`, a reader
`_read_<section>` and a field of `Fleet`.

`rig` (optional): the path of the lab's camera rig file (`micad-rig/1`), relative to the fleet
file; only checked to be a path here (`Fleet.rig_path`), loaded by whoever needs the cameras.

`token_file` (optional, per robot or in `defaults`; socket:// robots only): the path of the file
holding the secret a `micad scout-bridge --token-file` asks its controller to prove, relative to
the fleet file; only the path is kept (and recorded), the secret never leaves its file.

Two robots may not share an address: URLs are compared after canonicalising them, without any
network access. socket:// hosts: IPv4 literals in every spelling the C library accepts (`127.1`,
`0177.0.0.1`, `2130706433`), IPv6 literals (compressed, IPv4-mapped), and `localhost`; every
loopback address (127.0.0.0/8, ::1, localhost, and 0.0.0.0 / ::, which reach this computer too)
counts as one host, so `localhost:47511` and `127.0.0.1:47511` are one robot. Other host names
are compared case-insensitively without a trailing dot but not resolved: two names (or a name
and an address) for one robot are not caught. Ports are numbers (`047511` is 47511). Serial
devices are compared after resolving symbolic links (`/dev/serial/by-id/...`).
"""

from __future__ import annotations

import ipaddress
import os
import re
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from drivers.scout import defaults as scout
from plans.fields import (
    ID_PATTERN,
    Bounds,
    DataFileError,
    FieldReader,
    key_path,
    load_yaml,
    parse_yaml,
)
from runtime.execution.uncertainty import OdometryErrorModel

FLEET_FORMAT = "micad-fleet/1"
RIG_FORMAT = "micad-rig/1"
ROBOT_COUNT = 3
SIM_URL = "sim"
#: Wheel speed limit of a Scout (docs/operator-guide.md); a faster setting is a unit mistake.
MAX_WHEEL_SPEED_MPS = 1.0
#: The physical range of every number of a fleet file (the unit in each message): a value
#: outside is a unit mistake or a typo (a track of 1e-300 m stalls a run, a fix timeout of
#: 1e308 s overflows the clock), refused before anything starts.
FLEET_BOUNDS: dict[str, Bounds] = {
    "track_width_m": Bounds(0.1, 1.0, "m", "a wheel track in metres; a Scout's is 0.345"),
    "speed_mps": Bounds(0.01, MAX_WHEEL_SPEED_MPS, "m/s", "a Scout's wheel speed limit"),
    "accel_mps2": Bounds(0.01, 5.0, "m/s^2"),
    "turn_speed_radps": Bounds(0.01, 2 * MAX_WHEEL_SPEED_MPS / 0.1, "rad/s"),
    "turn_accel_radps2": Bounds(0.01, 50.0, "rad/s^2"),
    # odometry: uncertainty growth (runtime/execution/uncertainty.py)
    "growth_per_m": Bounds(0.0, 1.0, "m/m"),
    "growth_per_rad": Bounds(0.0, 1.0, "m/rad"),
    "growth_per_step_m": Bounds(0.0, 1.0, "m"),
    "heading_per_rad": Bounds(0.0, 1.0, "rad/rad"),
    "heading_per_m": Bounds(0.0, 1.0, "rad/m"),
    "initial_m": Bounds(0.0, 1.0, "m"),
    "initial_heading_rad": Bounds(0.0, 3.15, "rad"),
    # gating
    "budget_m": Bounds(1e-4, 1.0, "m"),
    "hard_cap_m": Bounds(1e-4, 1.0, "m"),
    "fix_timeout_s": Bounds(0.01, 3600.0, "s"),
    "placement_tolerance_m": Bounds(1e-3, 1.0, "m", "how far from its start a robot may stand"),
    # timeouts
    "reply_s": Bounds(0.01, 60.0, "s"),
    "connect_s": Bounds(0.01, 3600.0, "s"),
    "motion_slack_s": Bounds(0.01, 3600.0, "s"),
    "heartbeat_s": Bounds(0.01, 10.0, "s"),
}
#: conf_tm takes whole seconds in one byte (0 would disable the watchdog, which we never want).
WATCHDOG_RANGE_S = (1, 255)
BUDGET_FROM_PLAN = "plan"
_SERIAL_PATTERN = re.compile(r"/dev/\S+|COM[0-9]+")
#: What every loopback (and unspecified) address canonicalises to.
_THIS_HOST = "<this computer>"

# The Scout's own defaults (port, baud, wheel order, limits) come from drivers/scout/defaults.py.
DEFAULT_FLEET_YAML = f"""\
# The built-in fleet: three simulated Scouts (micad run PLAN without --fleet).
format: micad-fleet/1
robots:
  - {{id: scout-1, url: sim}}
  - {{id: scout-2, url: sim}}
  - {{id: scout-3, url: sim}}
defaults:                      # every robot's settings unless the robot says otherwise
  wheel_order: {scout.WHEEL_ORDER}     # vm/pr wheel order (Nomadic's header: right wheel first)
  track_width_m: 0.345         # distance between the wheels (ROTATION_CONSTANT 0.118597 in/deg)
  limits:
    speed_mps: {scout.SPEED_MPS}               # straight-line wheel speed
    accel_mps2: {scout.ACCEL_MPS2}
    turn_speed_radps: {scout.TURN_SPEED_RADPS}        # in-place turn rate
    turn_accel_radps2: {scout.TURN_ACCEL_RADPS2}
odometry:                      # uncertainty-disc growth per step (runtime/execution/uncertainty.py)
  growth_per_m: 0.006          # m of error along the path per m driven
  growth_per_rad: 0.0005       # m the centre moves per rad turned in place (wheel mismatch)
  growth_per_step_m: 0.0       # m per step
  heading_per_rad: 0.02        # rad of heading error per rad turned (track width error)
  heading_per_m: 0.025         # rad of heading error per m driven (wheel mismatch, slip)
  initial_m: 0.0018            # placement error at the first step (>= the 1/10 in rounding)
  initial_heading_rad: 0.0035  # heading placement error at the first step (0.2 deg)
gating:
  budget_m: plan               # ask for a fix past this radius; `plan` = the plan's margin_m
  hard_cap_m: 0.1              # pause the run past this radius
  fix_timeout_s: 1.0           # how long to wait for the localizer
  placement_tolerance_m: 0.05  # with a rig: how far from its start a robot may stand
timeouts:
  reply_s: 1.0                 # deadline of each request to a robot
  connect_s: 5.0               # deadline to open a robot's link
  motion_slack_s: 2.0          # extra wall time on a motion's bound (4x profile + 10 s)
  heartbeat_s: 0.1             # state polled this often during motions (how soon a stop is seen)
  watchdog_s: 2                # Scout watchdog (conf_tm, whole seconds): stops a robot we lost
"""


class FleetError(DataFileError):
    """A fleet file that cannot be used; the message names file, key path and expectation."""


@dataclass(frozen=True)
class Limits:
    """Motion limits of one robot: straight-line speed (m/s) and acceleration (m/s^2), in-place
    turn rate (rad/s) and angular acceleration (rad/s^2)."""

    speed_mps: float
    accel_mps2: float
    turn_speed_radps: float
    turn_accel_radps2: float


@dataclass(frozen=True)
class RobotConfig:
    """One robot: `url` is `sim`, a serial device (`/dev/ttyUSB0`, `COM3`) or `socket://host:port`;
    `baud` applies to serial devices only."""

    id: str
    url: str
    wheel_order: str
    track_width_m: float
    limits: Limits
    odometry: OdometryErrorModel
    baud: int = scout.BAUD
    #: The file holding the secret a token bridge asks us to prove (`token_file:`); only its
    #: path is kept, the secret is read when a link opens (drivers/scout/handshake.py).
    token_file: Path | None = None

    @property
    def is_sim(self) -> bool:
        return self.url == SIM_URL

    @property
    def is_serial(self) -> bool:
        return bool(_SERIAL_PATTERN.fullmatch(self.url))


@dataclass(frozen=True)
class GatingConfig:
    """Fix gating: `budget_m` None means "the plan's margin" (`budget_m: plan` in the file)."""

    budget_m: float | None
    hard_cap_m: float
    fix_timeout_s: float
    #: How far (m) from its start (an approach step's) a robot may stand when a session begins.
    placement_tolerance_m: float = 0.05

    def budget_for(self, plan_margin_m: float, source: str = "<fleet>") -> float:
        """The budget (m) for a plan with safety margin `plan_margin_m`; FleetError when the hard
        cap is below it (the run would pause at the first fix request)."""
        budget = plan_margin_m if self.budget_m is None else self.budget_m
        if self.hard_cap_m < budget:
            raise FleetError(
                f"{source}: gating.hard_cap_m: {self.hard_cap_m} m is below the budget "
                f"{budget} m (budget_m: {'plan margin' if self.budget_m is None else budget}); "
                f"expected hard_cap_m >= budget"
            )
        return budget


@dataclass(frozen=True)
class Timeouts:
    """Deadlines (s): per request, per connection, slack per motion, heartbeat period, and the
    Scout watchdog (whole seconds)."""

    reply_s: float
    connect_s: float
    motion_slack_s: float
    heartbeat_s: float
    watchdog_s: int


@dataclass(frozen=True)
class Fleet:
    robots: tuple[RobotConfig, ...]
    gating: GatingConfig
    timeouts: Timeouts
    source: str = field(default="<fleet>", compare=False)
    #: The camera rig file (`micad-rig/1`), resolved against the fleet file's folder; not loaded.
    rig_path: Path | None = None

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(r.id for r in self.robots)

    @property
    def is_sim(self) -> bool:
        """True when every robot is simulated (a fleet is all-sim or all-hardware)."""
        return all(r.is_sim for r in self.robots)

    def robot(self, robot_id: str) -> RobotConfig:
        for r in self.robots:
            if r.id == robot_id:
                return r
        raise KeyError(robot_id)

    def budget_for(self, plan_margin_m: float) -> float:
        return self.gating.budget_for(plan_margin_m, self.source)


def load_fleet(path: str | Path) -> Fleet:
    """Read and validate a fleet file; raises FleetError naming file, key path and expectation."""
    return fleet_from_dict(load_yaml(path, FleetError, "fleet"), str(path))


def default_fleet() -> Fleet:
    """Three simulated Scouts with the default settings."""
    return fleet_from_dict(
        parse_yaml(DEFAULT_FLEET_YAML, "<default fleet>", FleetError), "<default fleet>"
    )


_DEFAULTS: dict[str, Any] = parse_yaml(DEFAULT_FLEET_YAML, "<default fleet>", FleetError)
_REQUIRED_KEYS = ("format", "robots")
_OPTIONAL_KEYS = ("defaults", "odometry", "gating", "timeouts", "rig")
_ROBOT_SETTINGS = ("wheel_order", "track_width_m", "limits", "baud", "odometry", "token_file")


def fleet_from_dict(data: Any, source: str) -> Fleet:
    r = FieldReader(source, FleetError)
    if data is None:
        r.fail("", f"empty; expected a {FLEET_FORMAT} mapping")
    r.expect_format(data, FLEET_FORMAT)
    d = r.mapping(data, "", required=_REQUIRED_KEYS, optional=_OPTIONAL_KEYS)
    if d["format"] != FLEET_FORMAT:
        r.fail("format", f"expected {FLEET_FORMAT!r}, got {d['format']!r}")

    odometry = _read_odometry(r, d.get("odometry"), "odometry", _DEFAULTS["odometry"])
    defaults = r.section(d.get("defaults"), "defaults", optional=_ROBOT_SETTINGS)
    if "odometry" in defaults:
        r.fail(
            "defaults.odometry",
            "set the fleet-wide error model in the top-level `odometry` section",
        )
    items = r.sequence(d["robots"], "robots", length=ROBOT_COUNT)
    robots = tuple(
        _read_robot(r, item, key_path("robots", i), defaults, odometry)
        for i, item in enumerate(items)
    )
    _check_robots(r, robots)
    gating = _read_gating(r, d.get("gating"), "gating")
    timeouts = _read_timeouts(r, d.get("timeouts"), "timeouts")
    rig = _read_rig_path(r, d["rig"], "rig", source) if "rig" in d else None
    return Fleet(robots=robots, gating=gating, timeouts=timeouts, source=source, rig_path=rig)


def _read_rig_path(r: FieldReader, value: Any, path: str, source: str) -> Path:
    return _read_path(r, value, path, source, f"a {RIG_FORMAT} file")


def _read_path(r: FieldReader, value: Any, path: str, source: str, what: str) -> Path:
    """A file's path, relative to the fleet file's folder (not opened here)."""
    text = r.string(value, path)
    if any(ord(c) < 32 or ord(c) == 127 for c in text) or text != text.strip():
        r.fail(path, f"expected the path of {what}, got {text!r}")
    file = Path(text).expanduser()
    if not file.is_absolute() and not source.startswith("<"):
        file = Path(source).parent / file
    return file


def _section(r: FieldReader, value: Any, path: str, defaults: dict[str, Any]) -> dict[str, Any]:
    """An optional section whose keys default to `defaults`."""
    return {**defaults, **r.section(value, path, optional=list(defaults))}


def _read_odometry(
    r: FieldReader, value: Any, path: str, base: dict[str, Any]
) -> OdometryErrorModel:
    s = _section(r, value, path, base)
    return OdometryErrorModel(
        **{
            k: r.number(s[k], key_path(path, k), non_negative=True, bounds=FLEET_BOUNDS[k])
            for k in base
        }
    )


def _read_robot(
    r: FieldReader, value: Any, path: str, defaults: dict[str, Any], odometry: OdometryErrorModel
) -> RobotConfig:
    d = r.mapping(value, path, required=("id", "url"), optional=_ROBOT_SETTINGS)
    source = r.source

    # A setting the robot leaves out comes from `defaults`; its key path then names where it came from.
    def setting(key: str) -> tuple[Any, str]:
        if key in d:
            return d[key], key_path(path, key)
        if key in defaults:
            return defaults[key], key_path("defaults", key)
        return _DEFAULTS["defaults"].get(key), key_path(path, key)

    rid = r.string(d["id"], key_path(path, "id"))
    if not ID_PATTERN.fullmatch(rid):  # fullmatch: `$` would also match before a newline
        r.fail(
            key_path(path, "id"),
            f"expected letters, digits, '-' or '_' (it names files and "
            f"recording entities), got {rid!r}",
        )
    url = _read_url(r, d["url"], key_path(path, "url"))
    wheel_order = r.string(*setting("wheel_order"), choices=scout.WHEEL_ORDERS)
    track_value, track_path = setting("track_width_m")
    track = r.number(track_value, track_path, positive=True, bounds=FLEET_BOUNDS["track_width_m"])
    layers = [
        (defaults.get("limits"), "defaults.limits"),
        (d.get("limits"), key_path(path, "limits")),
    ]
    limits = _read_limits(r, layers, track)

    baud_value, baud_path = setting("baud")
    baud = scout.BAUD
    if baud_value is not None:
        if not _SERIAL_PATTERN.fullmatch(url) and "baud" in d:
            r.fail(key_path(path, "baud"), f"applies to serial devices only, not to {url!r}")
        baud = r.integer(baud_value, baud_path)
        if baud not in scout.BAUD_RATES:
            r.fail(
                baud_path, f"expected one of {list(scout.BAUD_RATES)} (a Scout's rates), got {baud}"
            )

    model = odometry
    if "odometry" in d:
        model = _read_odometry(r, d["odometry"], key_path(path, "odometry"), odometry.__dict__)
    token_value, token_path = setting("token_file")
    token_file = None
    if token_value is not None:
        if not url.startswith("socket://"):
            r.fail(token_path, f"applies to socket:// robots (a scout-bridge), not to {url!r}")
        token_file = _read_path(r, token_value, token_path, source, "a token file")
    return RobotConfig(
        id=rid,
        url=url,
        wheel_order=wheel_order,
        track_width_m=track,
        limits=limits,
        odometry=model,
        baud=baud,
        token_file=token_file,
    )


def _read_url(r: FieldReader, value: Any, path: str) -> str:
    url = r.string(value, path)
    expected = "expected `sim`, a serial device (/dev/ttyUSB0, COM3) or socket://host:port"
    if any(c.isspace() or not c.isprintable() for c in url):  # urlsplit drops \n, \t silently
        r.fail(path, f"{expected}, without spaces or control characters; got {url!r}")
    if url == SIM_URL or _SERIAL_PATTERN.fullmatch(url):
        return url
    if url.startswith("socket://"):
        try:
            parts = urlsplit(url)
            port = parts.port
        except ValueError:  # `socket://[::1` (unbalanced bracket), a port that is not a number
            parts, port = None, None
        if parts is None or not parts.hostname or port is None or not 1 <= port <= 65535:
            r.fail(path, f"expected socket://host:port with a port in 1..65535, got {url!r}")
        if parts.path or parts.query or parts.fragment or parts.username:
            r.fail(path, f"expected socket://host:port and nothing else, got {url!r}")
        if not re.fullmatch(r"[A-Za-z0-9._:%-]+", parts.hostname):
            r.fail(path, f"expected a host name or address in socket://host:port, got {url!r}")
        return url
    r.fail(path, f"{expected}, got {url!r}")


def canonical_address(url: str) -> tuple[str, ...]:
    """What `url` connects to, for comparing robots' addresses without network access (the
    rules are in the module docstring): ("tcp", host, port) or ("serial", device)."""
    if url.startswith("socket://"):
        parts = urlsplit(url)
        return ("tcp", _canonical_host(parts.hostname or ""), str(parts.port))
    if url.startswith("/dev/"):
        return ("serial", os.path.realpath(url))
    return ("serial", url.upper())


def _canonical_host(host: str) -> str:
    host = host.lower().rstrip(".")
    if host == "localhost" or host.endswith(".localhost"):
        return _THIS_HOST
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        try:  # the C library's IPv4 spellings: 127.1, 0177.0.0.1, 0x7f.0.0.1, 2130706433
            ip = ipaddress.ip_address(socket.inet_ntoa(socket.inet_aton(host)))
        except OSError:
            return host  # a name: compared as written, not resolved
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    if ip.is_loopback or ip.is_unspecified:
        return _THIS_HOST
    return str(ip)


def _read_limits(r: FieldReader, layers: list[tuple[Any, str]], track_width_m: float) -> Limits:
    """Limits from the built-in defaults, overridden key by key by each (mapping, path) layer."""
    keys = list(_DEFAULTS["defaults"]["limits"])
    chosen = {k: (v, "limits") for k, v in _DEFAULTS["defaults"]["limits"].items()}
    for value, path in layers:
        if value is not None:
            for k, v in r.mapping(value, path, required=(), optional=keys).items():
                chosen[k] = (v, key_path(path, k))
    v = {k: r.number(value, path, positive=True) for k, (value, path) in chosen.items()}
    turn_path = chosen["turn_speed_radps"][1]
    max_turn = 2 * MAX_WHEEL_SPEED_MPS / track_width_m
    if v["turn_speed_radps"] > max_turn:
        r.fail(
            turn_path,
            f"expected at most {max_turn:.2f} rad/s (both wheels at {MAX_WHEEL_SPEED_MPS} m/s "
            f"on a {track_width_m} m track; is it in degrees?), got {v['turn_speed_radps']}",
        )
    for k, (value, path) in chosen.items():
        r.number(value, path, bounds=FLEET_BOUNDS[k])
    return Limits(**v)


def _check_robots(r: FieldReader, robots: tuple[RobotConfig, ...]) -> None:
    for i, robot in enumerate(robots):
        for j in range(i):
            if robots[j].id == robot.id:
                r.fail(
                    key_path(key_path("robots", i), "id"),
                    f"id {robot.id!r} is used by robots[{j}] too",
                )
            if not robot.is_sim and canonical_address(robots[j].url) == canonical_address(
                robot.url
            ):
                same = "" if robots[j].url == robot.url else f" (as {robots[j].url!r}: one address)"
                r.fail(
                    key_path(key_path("robots", i), "url"),
                    f"{robot.url!r} is used by robots[{j}] too{same}",
                )
    sims = [r_.is_sim for r_ in robots]
    if any(sims) and not all(sims):
        i = sims.index(not sims[0], 1)
        r.fail(
            key_path(key_path("robots", i), "url"),
            "expected all robots `sim` or none (a simulated robot cannot push a real object)",
        )


def _read_gating(r: FieldReader, value: Any, path: str) -> GatingConfig:
    s = _section(r, value, path, _DEFAULTS["gating"])

    def positive(key: str) -> float:
        return r.number(s[key], key_path(path, key), positive=True, bounds=FLEET_BOUNDS[key])

    budget: float | None = None
    if s["budget_m"] != BUDGET_FROM_PLAN:
        if isinstance(s["budget_m"], str):
            r.fail(
                key_path(path, "budget_m"),
                f"expected a number of metres or {BUDGET_FROM_PLAN!r}, got {s['budget_m']!r}",
            )
        budget = positive("budget_m")
    cap = positive("hard_cap_m")
    if budget is not None and cap < budget:
        r.fail(key_path(path, "hard_cap_m"), f"expected at least budget_m ({budget} m), got {cap}")
    timeout = positive("fix_timeout_s")
    tolerance = positive("placement_tolerance_m")
    return GatingConfig(
        budget_m=budget, hard_cap_m=cap, fix_timeout_s=timeout, placement_tolerance_m=tolerance
    )


def _read_timeouts(r: FieldReader, value: Any, path: str) -> Timeouts:
    s = _section(r, value, path, _DEFAULTS["timeouts"])
    v = {
        k: r.number(s[k], key_path(path, k), positive=True, bounds=FLEET_BOUNDS[k])
        for k in ("reply_s", "connect_s", "motion_slack_s", "heartbeat_s")
    }
    wd_path = key_path(path, "watchdog_s")
    watchdog = r.integer(s["watchdog_s"], wd_path)
    lo, hi = WATCHDOG_RANGE_S
    if not lo <= watchdog <= hi:
        r.fail(wd_path, f"expected whole seconds in {lo}..{hi} (conf_tm), got {watchdog}")
    # The heartbeat (one request, answered within reply_s) is what keeps the watchdog from firing
    # during a motion: a watchdog that can expire between two heartbeats stops the robot mid-step.
    if watchdog <= v["heartbeat_s"] + v["reply_s"]:
        r.fail(
            wd_path,
            f"expected more than heartbeat_s + reply_s ({v['heartbeat_s'] + v['reply_s']:g} s), "
            f"or the watchdog stops robots between heartbeats; got {watchdog}",
        )
    return Timeouts(**v, watchdog_s=watchdog)


def fleet_to_dict(fleet: Fleet) -> dict[str, Any]:
    """The fleet in `micad-fleet/1` form with every setting explicit (for the run folder)."""
    return {
        "format": FLEET_FORMAT,
        "robots": [_robot_dict(x) for x in fleet.robots],
        "gating": {
            "budget_m": BUDGET_FROM_PLAN
            if fleet.gating.budget_m is None
            else fleet.gating.budget_m,
            "hard_cap_m": fleet.gating.hard_cap_m,
            "fix_timeout_s": fleet.gating.fix_timeout_s,
            "placement_tolerance_m": fleet.gating.placement_tolerance_m,
        },
        "timeouts": dict(fleet.timeouts.__dict__),
        **({"rig": str(fleet.rig_path.resolve())} if fleet.rig_path is not None else {}),
    }


def _robot_dict(robot: RobotConfig) -> dict[str, Any]:
    out = {
        "id": robot.id,
        "url": robot.url,
        "wheel_order": robot.wheel_order,
        "track_width_m": robot.track_width_m,
        "limits": dict(robot.limits.__dict__),
        "odometry": dict(robot.odometry.__dict__),
    }
    if robot.is_serial:
        out["baud"] = robot.baud
    if robot.token_file is not None:  # the path only: the secret stays in its file
        out["token_file"] = str(robot.token_file.resolve())
    return out
