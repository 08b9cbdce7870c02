"""One robot as the executive drives it: its Scout link, its odometry pose, its straight-segment motions.

`RobotLink` wraps a `ScoutClient` with what the executive needs and nothing else:

- every request has a deadline (the client's own, and an outer `asyncio.wait_for` on top), and
  every driver error becomes a `RobotFault` naming the robot and what went wrong;
- `move_to(target)` is one step's motion: turn in place toward the target, poll until the base
  reports it stopped, drive the straight segment (recomputed from the pose after the turn), poll
  until stopped. `pr` is relative and replaces an unfinished `pr`, so the two motions never
  overlap (docs/protocol.md). The polls are the heartbeat: a robot that stops answering is
  noticed within one poll period plus one reply deadline; a link that breaks (the peer closes
  or resets it, a serial device goes away) is noticed at once, between polls too: the client's
  reader sees it and `on_lost(link, exc)` is called. A target within `ARRIVED_M` (one
  odometry tick on each axis) is reached: no turn, no drive;
- a motion is judged by its progress, not by a deadline: it may take as long as its odometry
  keeps closing in on the goal (a robot slowly pushing the object legitimately takes longer than
  its speed profile); it is stalled when the remaining distance (or angle) has not shrunk for
  `STALL_S` of robot time, and only a generous absolute bound (`MotionTiming`) ends a motion
  that creeps on forever;
- `stop()` sends st again when its reply was garbled, NAKed or lost (st is idempotent);
  `poll()` asks again once when the reply was garbled or NAKed (the robot answered: it is
  alive). A motion command is never sent twice: a `pr` whose reply was lost may have run;
- `pose` is the latest odometry the robot reported (world frame, because the executive defined
  the odometry origin with `define_pose`); `moved_m` / `turned_rad` add up the path it reported
  since `begin_step()` (position and heading increments between successive states), which is
  what the uncertainty disc grows by, including motions that were interrupted and redone.

Every command sent (its real bytes) and every reply decoded is published on the run's event
stream (runtime/events.py); the recorder keeps them under `robots/<id>/commands` and `/replies`.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TypeVar

from drivers.scout.client import (
    AccessRequest,
    CommandRejected,
    LinkLost,
    MotionTimeout,
    ProtocolError,
    ReplyTimeout,
    ScoutClient,
    ScoutError,
    ScoutState,
)
from drivers.scout.protocol import TENTH_DEGREE_RAD, TENTH_INCH_M, Command, m_to_tenth_inch
from drivers.scout.state import wrap_angle
from runtime.config import Limits, RobotConfig, Timeouts
from runtime.events import CommandSent, EventStream, ReplyReceived
from runtime.execution.fleet_client import scout_client
from runtime.execution.motion_thresholds import (
    ARRIVED_M,
    END_POLL_S,
    MIN_DRIVE_M,
    MIN_TURN_ARC_M,
    OUTSIDE_STOP_FACTOR,
    SETTLED_M,
    SETTLED_RAD,
    STALL_PROGRESS_M,
    STALL_PROGRESS_RAD,
    STALL_S,
)
from runtime.execution.robot_fault import FaultKind, Halted, RobotFault, without_robot_prefix

T = TypeVar("T")

#: Extra time (s) on top of the client's own deadline for the outer timeout of each request.
OUTER_DEADLINE_MARGIN_S = 0.5
#: How many times `stop()` sends st when the reply is garbled, NAKed or missing.
STOP_ATTEMPTS = 3
#: How many times `poll()` sends gs when the reply is garbled or NAKed.
POLL_ATTEMPTS = 2


def profile_time_s(distance: float, speed: float, accel: float) -> float:
    """Duration of a trapezoidal (or triangular) speed profile covering `distance` (robot time)."""
    d = abs(distance)
    if d >= speed * speed / accel:
        return d / speed + speed / accel
    return 2.0 * math.sqrt(d / accel)


@dataclass(frozen=True)
class MotionTiming:
    """The absolute bound on one motion (wall s), for a motion that keeps progressing: its speed
    profile times `bound_factor` plus `bound_extra_s` (robot time, times `time_scale` wall
    seconds per robot second: 1 for real robots, more for a simulator slower than real time),
    plus `slack_s` of wall time. Generous on purpose: a motion that stops progressing is ended
    much sooner, by the stall check (`STALL_S`)."""

    time_scale: float = 1.0
    slack_s: float = 2.0
    bound_factor: float = 4.0
    bound_extra_s: float = 10.0

    def _bound_s(self, profile_s: float) -> float:
        return (self.bound_factor * profile_s + self.bound_extra_s) * self.time_scale + self.slack_s

    def turn_deadline_s(self, angle_rad: float, limits: Limits) -> float:
        t = profile_time_s(angle_rad, limits.turn_speed_radps, limits.turn_accel_radps2)
        return self._bound_s(t)

    def drive_deadline_s(self, distance_m: float, limits: Limits) -> float:
        t = profile_time_s(distance_m, limits.speed_mps, limits.accel_mps2)
        return self._bound_s(t)


class RobotLink:
    """One robot: connection, set-up, motions, heartbeat, stop. Lives on the executive's loop.

    `poll_s` is the period (wall s) of state polls while a motion runs; `heartbeat_s` the period
    of polls while the robot waits (at the barrier, during gating). `on_state(link, state)` is
    called for every state the robot reports (the executive logs beliefs from it);
    `on_lost(link, exc)` the moment the link breaks (`LinkLost`), on the event loop; `events`
    (runtime/events.py) is told of every command and reply.
    """

    def __init__(
        self,
        robot: RobotConfig,
        url: str,
        timeouts: Timeouts,
        *,
        poll_s: float,
        timing: MotionTiming,
        events: EventStream | None = None,
        on_state: Callable[[RobotLink, ScoutState], None] | None = None,
        on_lost: Callable[[RobotLink, LinkLost], None] | None = None,
        client: ScoutClient | None = None,
    ):
        self.robot = robot
        self.id = robot.id
        self.url = url
        self.timeouts = timeouts
        self.poll_s = float(poll_s)
        self.heartbeat_s = float(timeouts.heartbeat_s)
        self.timing = timing
        self.events = events
        self.on_state = on_state
        if client is None:  # take the robot in the access handshake; reconnect() proves the token
            client = scout_client(
                robot, url, timeouts, AccessRequest(claim=True, token_file=robot.token_file)
            )
            client.on_traffic = self._traffic
        self.client = client
        self.on_lost = on_lost
        self.client.on_lost = self._link_lost
        self.pose: tuple[float, float, float] | None = None
        self.moving = False
        self.moved_m = 0.0
        self.turned_rad = 0.0
        self.halted = False
        self._halt_event = asyncio.Event()  # set while halted: wakes a motion's poll pause

    async def _call(
        self, what: str, coro: Awaitable[T], timeout_s: float, *, shield: bool = False
    ) -> T:
        """Run one driver call with a deadline.

        `shield` (single requests that move nothing: state polls, st): a caller that is cancelled
        (the executive stopping everything) leaves the request in flight to finish, so its reply
        is consumed by it and the next request (st) waits for the client's lock rather than being
        answered by a late reply. Motion calls are never shielded: they may be several requests
        (sp, ac, then pr), and nothing may reach the robot after the stop.
        """
        request = asyncio.ensure_future(coro)
        request.add_done_callback(_retrieve)
        waited = asyncio.shield(request) if shield else request
        try:
            return await asyncio.wait_for(waited, timeout_s + OUTER_DEADLINE_MARGIN_S)
        except TimeoutError:
            raise RobotFault(
                self.id,
                FaultKind.LINK,
                f"no answer to {what} within {timeout_s + OUTER_DEADLINE_MARGIN_S:g} s",
            ) from None
        except MotionTimeout as exc:
            raise RobotFault(self.id, FaultKind.MOTION, str(exc)) from None
        except ScoutError as exc:  # lost, silent, garbled, NAK, or a setting it cannot take
            if isinstance(exc, CommandRejected) and not shield:
                # a command of the holder's NAKed: only a listener holding a stop from another
                # connection does that (drivers/scout/access.py, "A stop holds")
                raise RobotFault(
                    self.id,
                    FaultKind.STOPPED,
                    f"its {what} was refused: its listener holds a stop from another "
                    "connection (`fleet stop`/`scout stop` elsewhere)",
                ) from None
            raise RobotFault(
                self.id, FaultKind.LINK, f"{what}: {without_robot_prefix(exc, self.id)}", exc
            ) from None

    def took(self, state: ScoutState) -> ScoutState:
        """Take a reported state: move the pose and add up the path since the last one."""
        pose = (state.x_m, state.y_m, state.heading_rad)
        if self.pose is not None:
            self.moved_m += math.hypot(pose[0] - self.pose[0], pose[1] - self.pose[1])
            self.turned_rad += abs(wrap_angle(pose[2] - self.pose[2]))
        self.pose = pose
        self.moving = state.moving
        if self.on_state is not None:
            self.on_state(self, state)
        return state

    async def connect(self) -> None:
        await self._call("connect", self.client.connect(), self.timeouts.connect_s)

    async def configure(self, watchdog_s: int) -> None:
        """Arm the watchdog and send the motion limits (drive and in-place turn)."""
        r = self.timeouts.reply_s
        await self._call("set_watchdog", self.client.set_watchdog(watchdog_s), r)
        await self._send_limits()

    async def _send_limits(self) -> None:
        """Send the robot's drive and in-place turn limits (at set-up, and again after a
        press-turn's per-wheel limits)."""
        lim = self.robot.limits
        await self._call(
            "set_limits",
            self.client.set_limits(
                lim.speed_mps, lim.accel_mps2, lim.turn_speed_radps, lim.turn_accel_radps2
            ),
            2 * self.timeouts.reply_s,
        )

    async def define_pose(self, x_m: float, y_m: float, heading_rad: float) -> ScoutState:
        """Make the robot's odometry read this world pose. The path counters are not touched: a
        redefinition is not a motion."""
        state = await self._call(
            "define_pose", self.client.define_pose(x_m, y_m, heading_rad), 2 * self.timeouts.reply_s
        )
        self.pose = None  # the jump is not a motion
        return self.took(state)

    def halt(self) -> None:
        """From now on every motion command is refused (`Halted`); st and polls still go out. A
        motion waiting for its next poll ends at once (`Halted`), not a poll period later."""
        self.halted = True
        self._halt_event.set()

    def release(self) -> None:
        self.halted = False
        self._halt_event.clear()

    async def _pause(self, seconds: float) -> None:
        """Wait `seconds` (the poll period), or until the link is halted. `asyncio.timeout`, not
        `wait_for`: a cancellation arriving as the wait ends is not lost (Python 3.11)."""
        if self.halted:
            return
        try:
            async with asyncio.timeout(seconds):
                await self._halt_event.wait()
        except TimeoutError:
            pass

    def _may_move(self) -> None:
        if self.halted:
            raise Halted(self.id)

    def begin_step(self) -> None:
        self.moved_m = 0.0
        self.turned_rad = 0.0

    async def poll(self) -> ScoutState:
        """One heartbeat: the robot's state (a garbled or NAKed reply is asked again once: the
        robot answered; a silent one is a fault at once)."""
        return self.took(
            await self._retrying(
                "state", self.client.state, POLL_ATTEMPTS, (ProtocolError, CommandRejected)
            )
        )

    async def _retrying(
        self, what: str, request: Callable[[], Awaitable[T]], attempts: int, retry_on: tuple
    ) -> T:
        """A request that moves nothing (gs, st), sent again when it failed with `retry_on`."""
        for attempt in range(1, attempts + 1):
            try:
                return await self._call(what, request(), self.timeouts.reply_s, shield=True)
            except RobotFault as fault:
                if attempt == attempts or not isinstance(fault.cause, retry_on):
                    raise
                if self.events is not None:
                    self.events.publish(ReplyReceived(self.id, f"{what}: {fault}; asking again"))
        raise AssertionError("unreachable")

    async def turn_toward(
        self, target: tuple[float, float], *, contact_ok: bool = False
    ) -> str | None:
        """Turn in place toward `target` and wait until the base has stopped (the first half of
        `move_to`; alone, the turn before a fix between the turn and the drive). Returns None or
        why the turn stopped short (see `move_to` for `contact_ok`)."""
        if self.pose is None:
            await self.poll()
        tx, ty = float(target[0]), float(target[1])
        x, y, h = self.pose  # type: ignore[misc]
        if math.hypot(tx - x, ty - y) < ARRIVED_M:
            return None
        angle = wrap_angle(math.atan2(ty - y, tx - x) - h)
        if 0.5 * self.robot.track_width_m * abs(angle) < MIN_TURN_ARC_M:
            return None  # rounds to pr(0, 0) on the wire
        self._may_move()
        goal_h = h + angle
        return await self._motion(
            "turn",
            self.client.turn(angle),
            self.timing.turn_deadline_s(angle, self.robot.limits),
            contact_ok,
            lambda st: abs(wrap_angle(goal_h - st.heading_rad)),
            SETTLED_RAD,
            STALL_PROGRESS_RAD,
            lambda a, b: abs(angle) - abs(wrap_angle(b.heading_rad - a.heading_rad)),
        )

    async def move_to(self, target: tuple[float, float], *, contact_ok: bool = False) -> str | None:
        """Turn in place toward `target`, then drive straight to it (waiting for each to end).

        A stalled motion (pressing on something it cannot move) is a MOTION fault, unless
        `contact_ok` (the closing grasp, where touching the object is the point): then the robot
        is stopped where it pressed and the rest of the motion is dropped. Returns None, or the
        reason the robot stopped short of the target.
        """
        if self.pose is None:
            await self.poll()
        tx, ty = float(target[0]), float(target[1])
        if math.hypot(tx - self.pose[0], ty - self.pose[1]) < ARRIVED_M:  # type: ignore[index]
            return None
        stalled = await self.turn_toward(target, contact_ok=contact_ok)
        if stalled:
            return stalled
        # Switch to the drive's wheel limits first, then take the pose the drive starts from:
        # a robot standing still can be shoved meanwhile (the object pushed by another robot),
        # and `pr` is relative. Drive to the point of the heading line closest to the target
        # (never backwards: a robot shoved past its target has arrived as near as it can).
        await self._call("set limits", self.client.use_limits("drive"), 2 * self.timeouts.reply_s)
        await self.poll()
        x, y, h = self.pose  # type: ignore[misc]
        distance = (tx - x) * math.cos(h) + (ty - y) * math.sin(h)
        if distance >= MIN_DRIVE_M:
            self._may_move()
            gx, gy = x + distance * math.cos(h), y + distance * math.sin(h)
            return await self._motion(
                "drive",
                self.client.drive(distance),
                self.timing.drive_deadline_s(distance, self.robot.limits),
                contact_ok,
                lambda st: math.hypot(gx - st.x_m, gy - st.y_m),
                SETTLED_M,
                STALL_PROGRESS_M,
                lambda a, b: distance - math.hypot(b.x_m - a.x_m, b.y_m - a.y_m),
            )
        return None

    async def press_turn(
        self,
        angle_rad: float,
        press_m: float,
        *,
        wheel_speed_mps: float,
        wheel_accel_mps2: float,
        together: asyncio.Barrier | None = None,
        settled_s: float = 0.2,
        arrived_rad: float = 0.005,
    ) -> str | None:
        """Turn in place by `angle_rad` (counter-clockwise positive) while pushing ahead by up to
        `press_m`: one `pr` of wheel travels (right, left) = (press + w/2 angle, press - w/2 angle) whose
        per-wheel speeds and accelerations (`sp`, `ac`) are in the same proportion, the faster
        wheel at `wheel_speed_mps` and `wheel_accel_mps2`: both wheels follow one profile, so
        the robot turns at a steady rate while its wheels press forward all along.

        Held by an object, the robot does not advance, so the push never completes; the wheels'
        position loops then bring the turn to its end by themselves (each wheel brakes on its
        own remaining travel, which includes the same unreached push), and go on pushing
        straight ahead. The motion is done when the heading is within `arrived_rad` of the turn
        the wheels' whole ticks make (a push alone: when the position has not changed for
        `settled_s` of robot time), or when the base reports it ended: then st, wait until
        stopped, and send the fleet's wheel limits again. Its end is the firmware's, not this poll's, so it does not depend on how
        soon a poll sees it. Returns None, or why it stopped short (no progress for `STALL_S`, or
        still going after the `MotionTiming` bound of its profile: stopped, not a fault).
        `together`: a barrier awaited just before the `pr` and again once done (pushing on at
        1/10 in/s and polling meanwhile), so robots pressing on one object start at once and
        stop at once (one that pushes on while the others have stopped shoves the object). What it drove and turned
        adds to `moved_m` / `turned_rad`."""
        if self.pose is None:
            await self.poll()
        half = 0.5 * self.robot.track_width_m
        wheels = (press_m + half * angle_rad, press_m - half * angle_rad)  # (right, left), m
        big = max(abs(w) for w in wheels)
        share = [abs(w) / max(big, 1e-9) for w in wheels]  # both wheels follow one profile
        r = self.timeouts.reply_s
        self._may_move()
        await self._call(
            "press-turn speeds",
            self.client.set_wheel_speeds(*(wheel_speed_mps * f for f in share)),
            r,
        )
        await self._call(
            "press-turn accelerations",
            self.client.set_wheel_accels(*(wheel_accel_mps2 * f for f in share)),
            r,
        )
        if together is not None:
            await together.wait()
        self._may_move()
        right, left = (m_to_tenth_inch(w) for w in wheels)
        # the turn the wheels' whole ticks make
        goal_h = self.pose[2] + (right - left) * TENTH_INCH_M / (2.0 * half)  # type: ignore[index]
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        bound_s = self.timing._bound_s(profile_time_s(big, wheel_speed_mps, wheel_accel_mps2))
        turning = right != left
        state = self.took(await self._call("press-turn", self.client.move_wheels(*wheels), r))

        ended = _PressTurnEnd(goal_h, turning, t0 + bound_s, bound_s, settled_s, arrived_rad)
        state, short = await self._press_until_done(state, ended)
        if together is not None:
            state = await self._hold_until_all_done(state, together)
        if state.moving:
            state = await self.stop()
        while state.moving and loop.time() - t0 <= bound_s:  # the stop runs out
            await self._pause(min(self.poll_s, END_POLL_S))
            state = await self.poll()
        await self._send_limits()
        return short

    async def _press_until_done(
        self, state: ScoutState, end: _PressTurnEnd
    ) -> tuple[ScoutState, str | None]:
        """Poll a press-turn until its turn has ended (or a push alone stands against the
        object), it stalls, or it outlives its bound. Returns the last state and why it stopped
        short (None: it ended)."""
        loop = asyncio.get_running_loop()
        ref, best, still = state, end.left_of(state), state
        while state.moving:
            left = end.left_of(state)
            if end.turning and left <= end.arrived_rad:
                break  # the wheels have brought the turn to its end (and push straight on)
            if not end.turning and _elapsed_ms(still, state) >= 1000 * end.settled_s:
                break  # a push alone: standing against the object
            if loop.time() > end.deadline:  # the grasp holds already: stop, say so, no fault
                return state, (
                    f"press-turn still moving after {end.bound_s:.1f} s, "
                    f"{math.degrees(left):.1f} deg short of its heading: stopped"
                )
            if left < best - STALL_PROGRESS_RAD:
                ref, best = state, left
            elif end.turning and _elapsed_ms(ref, state) > 1000 * STALL_S:
                if left > SETTLED_RAD:  # within SETTLED_RAD: as near as it gets
                    return state, (
                        f"press-turn stalled {math.degrees(left):.1f} deg short of "
                        f"its heading at ({state.x_m:.3f}, {state.y_m:.3f}) m"
                    )
                break
            await self._pause(min(self.poll_s, END_POLL_S))
            self._may_move()
            new = await self.poll()
            if _moved_on_wire(state, new):
                still = new
            state = new
        return state, None

    async def _hold_until_all_done(
        self, state: ScoutState, together: asyncio.Barrier
    ) -> ScoutState:
        """Press on until every robot of the press-turn is done, polled meanwhile; slowly, since a
        push on a turned heading drags the edge along. A broken barrier (another robot failed)
        raises here."""
        if state.moving:
            await self._call(
                "press-turn hold",
                self.client.set_wheel_speeds(TENTH_INCH_M, TENTH_INCH_M),
                self.timeouts.reply_s,
            )
        others = asyncio.ensure_future(together.wait())
        try:
            while not (await asyncio.wait({others}, timeout=END_POLL_S))[0]:
                self._may_move()
                state = await self.poll()
            others.result()
        finally:
            others.cancel()
        return state

    async def _motion(
        self,
        what: str,
        start: Awaitable[ScoutState],
        bound_s: float,
        contact_ok: bool,
        remaining: Callable[[ScoutState], float],
        settled_within: float,
        progress: float,
        short_of: Callable[[ScoutState, ScoutState], float],
    ) -> str | None:
        """Start a motion and poll until the base reports it ended (None). While it moves, it is
        progressing as long as `remaining(state)` (distance or angle to its goal) shrinks by
        `progress` within `STALL_S` of robot time; otherwise it is stalled: settled (within
        `settled_within` of its end: the position loop held off its last tick by a contact) ->
        stopped, None; else stopped and the reason returned when `contact_ok`, else a MOTION
        fault. A motion still progressing after `bound_s` (wall) is a MOTION fault too. Ended
        `short_of(first state, last)` short of the commanded motion with no st of ours: STOPPED."""
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        state = first = self.took(await self._call(what, start, 2 * self.timeouts.reply_s))
        ref, best = state, remaining(state)  # the last state that showed progress
        prev, wait_s, near_end = state, self.poll_s, False
        while state.moving:
            if loop.time() - t0 > bound_s:
                raise RobotFault(
                    self.id,
                    FaultKind.MOTION,
                    f"{what} still moving after {bound_s:.1f} s, more than "
                    f"{self.timing.bound_factor:g} times its speed profile + "
                    f"{self.timing.bound_extra_s:g} s, though progressing; last odometry "
                    f"({state.x_m:.3f}, {state.y_m:.3f}) m",
                )
            await self._pause(wait_s)  # the poll period: the state request is the heartbeat
            self._may_move()  # halted: the executive sends st; nothing more to watch here
            state = await self.poll()
            left = remaining(state)
            wait_s = self._next_poll_s(remaining(prev) - left, _elapsed_ms(prev, state), left)
            if near_end:  # the end was predicted: poll fast until the base reports it (its last
                wait_s = min(wait_s, END_POLL_S)  # creep shows no progress, yet it is ending)
            near_end = near_end or wait_s < self.poll_s
            prev = state
            if left < best - progress:
                ref, best = state, left
            elif state.moving and _elapsed_ms(ref, state) > 1000 * STALL_S:
                where = f"({state.x_m:.3f}, {state.y_m:.3f}) m"
                if left <= settled_within:
                    await self.stop()
                    return None
                if not contact_ok:
                    raise RobotFault(
                        self.id,
                        FaultKind.MOTION,
                        f"{what} stalled at {where}: pressing on something "
                        f"it cannot move for {STALL_S:g} s",
                    )
                await self.stop()
                return f"{what} stalled at {where} against the object: in contact, stopped there"
        left = short_of(first, state)  # how far short of the commanded motion it ended
        if not (contact_ok or self.halted) and left > OUTSIDE_STOP_FACTOR * settled_within:
            short = f"{left:.3f} m" if what == "drive" else f"{math.degrees(left):.1f} deg"
            raise RobotFault(
                self.id,
                FaultKind.STOPPED,
                f"its {what} stopped {short} short of its goal, at ({state.x_m:.3f}, "
                f"{state.y_m:.3f}) m, with no st from this run (`fleet stop`/`scout stop` "
                "elsewhere, the bridge or an e-stop)",
            )
        return None

    def _next_poll_s(self, progress: float, elapsed_ms: int, left: float) -> float:
        """Wall seconds until the next poll of a running motion: the poll period, or sooner when
        the motion is predicted to end before it (`left` at the rate of the last poll interval:
        a lower bound on the time left, since a motion near its end only slows down), then every
        `END_POLL_S` until the base reports the stop. So the end of a motion (and the fix after
        it) is seen within about END_POLL_S instead of half a poll period on average."""
        fast_s = min(END_POLL_S, self.poll_s)
        if progress <= 0.0 or elapsed_ms <= 0:
            return self.poll_s
        left_s = left / (progress / (elapsed_ms / 1000.0)) * self.timing.time_scale
        return min(self.poll_s, max(fast_s, left_s))

    async def stop(self) -> ScoutState:
        """st(): decelerate to rest and drop any unfinished motion. st is idempotent, so an st
        whose reply was garbled, NAKed or did not come (a garbled request is dropped by the
        robot) is sent again, up to `STOP_ATTEMPTS` times; a lost link is not retried here."""
        return self.took(
            await self._retrying(
                "stop",
                self.client.stop,
                STOP_ATTEMPTS,
                (ProtocolError, CommandRejected, ReplyTimeout),
            )
        )

    async def reconnect(self, timeout_s: float) -> ScoutState:
        """Reopen the link (re-arms the watchdog and limits); the robot's state after it."""
        state = await self._call(
            "reconnect",
            self.client.reconnect(),
            min(timeout_s, self.timeouts.connect_s + 4 * self.timeouts.reply_s),
        )
        self.moving = state.moving
        return state

    async def close(self) -> None:
        await self.client.close()

    def _link_lost(self, exc: LinkLost) -> None:
        if self.events is not None:
            self.events.publish(
                ReplyReceived(self.id, f"link lost: {without_robot_prefix(exc, self.id)}")
            )
        if self.on_lost is not None:
            self.on_lost(self, exc)

    @property
    def connected(self) -> bool:
        return self.client.connected

    def _traffic(self, direction: str, name: str, value: object) -> None:
        events = self.events
        if events is None:
            return
        if direction == "tx" and isinstance(value, Command):
            events.publish(CommandSent(self.id, str(value), raw=value.encode()))
        elif isinstance(value, ScoutState):
            reply = ReplyReceived(
                self.id,
                f"{name}: ({value.x_m:.4f}, {value.y_m:.4f}) m {value.heading_rad:.4f} rad "
                f"v {value.v_mps:.3f} m/s w {value.omega_radps:.3f} rad/s"
                f"{' moving' if value.moving else ''}",
                # a few values only: each costs rerun ~25 us, and states come at 100s/s
                fields={
                    "x_m": value.x_m,
                    "y_m": value.y_m,
                    "heading_rad": value.heading_rad,
                    "v_mps": value.v_mps,
                    "moving": value.moving,
                    "robot_time_ms": value.robot_time_ms,
                },
            )
            events.publish(reply)
        else:
            events.publish(ReplyReceived(self.id, f"{name}: {value}"))


def _retrieve(fut: asyncio.Future) -> None:
    if not fut.cancelled():
        fut.exception()  # seen here when the caller was cancelled; it raised to the caller otherwise


@dataclass(frozen=True)
class _PressTurnEnd:
    """When a press-turn is done: its heading goal (rad), whether it turns at all, its deadline
    (loop time, s) and bound (s), and the two end tests' tolerances (s, rad)."""

    goal_h: float
    turning: bool
    deadline: float
    bound_s: float
    settled_s: float
    arrived_rad: float

    def left_of(self, st: ScoutState) -> float:
        return abs(wrap_angle(self.goal_h - st.heading_rad))


def _moved_on_wire(a: ScoutState, b: ScoutState) -> bool:
    """Whether the reported pose changed by more than the wire's noise between two states."""
    return (a.x_m, a.y_m) != (b.x_m, b.y_m) or abs(
        wrap_angle(a.heading_rad - b.heading_rad)
    ) > 1.5 * TENTH_DEGREE_RAD


def _elapsed_ms(a: ScoutState, b: ScoutState) -> int:
    """Robot-clock milliseconds from state `a` to state `b` (the clock wraps at 2^32 ms)."""
    return (b.robot_time_ms - a.robot_time_ms) % (1 << 32)
