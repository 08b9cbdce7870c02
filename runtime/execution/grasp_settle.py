"""The grasp settle: after the final grasp has closed, turn the object's leftover rotation out.

Why it is needed (drivers/sim/world.py, WorldParams): the three grasp normals meet at one point
P, so a rotation theta of the object about P is held only at second order. The robots closing
along their normals stop short of their contacts g_i, and with robot-object friction mu the
contacts jam instead of turning the object back (the object turns back only while
sin(theta) > mu h / rho). The object is left rotated by the lag it had in the last cage.

How (all three robots at once, `RobotLink.press_turn`): under a rotation about P every contact
point moves along its edge, by h_i theta (h_i: distance from P to edge i). A robot that turns in
place while its rim presses on the edge drags the edge along without slipping, by r phi_i (r:
robot radius), so robot turns phi_i = h_i theta / r (counter-clockwise robots turn the object
clockwise) turn the object by -theta about P, while the robots' centres stay at their contacts.
A turn alone presses on nothing (a stopped robot pushes only when pushed: its rim then drags
the object the wrong way only), so each robot's turn is one `pr` that also pushes ahead by its
believed gap plus `PRESS_EXTRA_M`, with the wheels' speeds in proportion so that the robot
presses all through the turn; the wheels' position loops end the turn by themselves (at any
simulation speed), the robots start together and stop together (one turning or pushing alone
rolls along its edge or shoves the object). Before the first stage every robot pushes straight
ahead until it stands against the object (the closing can leave one short of it).

What the robots can measure: only where they stand: odometry, 1/10 inch on the wire and
drifted over the closing's drive, or in closed loop a fix, good to about half a millimetre
(`_measure` asks every robot's; a few degrees are only a millimetre or two of S below). Each
robot's gap s_i (how far outside g_i it stands, along the edge's outward normal) follows
(rho_i + s_i) cos(theta) - u_i(theta) . t = rho_i for an object error (t, theta) about P; the
weights lambda_i with sum lambda_i u_i = 0 remove the translation t:

    S(theta) = sum lambda_i s_i / sum lambda_i = rho_bar (sec(theta) - 1)  (+ an offset c)

(rho_bar the same mean of rho_i = h_i + r). S gives |theta| only (it is even in theta) and is
offset by the believed positions' own error c. So the settle turns in stages and fits: after
stage k the object has been turned by D_k (from the robots' measured turns), and the mean gaps
S_k = rho_bar (sec(theta_0 + D_k) - 1) + c determine theta_0 (sign included) and c. The first
stage turns by the |theta| that S_0 suggests, in the direction the plan predicts (the object
lags behind the plan's last rotation, `lag_sign`), or counter-clockwise without a prediction. If
the robots are pushed back (S grows), the object turned away from its goal (a turn that way
also slips on the edges past mu h / rho, so its D is not trusted): the settle reverses, sized
from S, and fits anew from there. It stops when the fit puts the object within `RESOLVE_RAD`
(a follow-up stage turns by `FOLLOW_UP_SHARE` of the fitted residual).

The guarantee (runtime/execution/gating.py, plans/slack.py): the grasp's targets are the contacts, with the
"contact" claim: only the error along the edge and outward counts, because the object stops a
robot that moves inward. Each stage is certified per robot before it moves: its heading points
into its edge (within `MAX_PRESS_ANGLE_RAD`), and its uncertainty disc where it stands and,
grown by the fleet's error model for the stage's turn and push (`OdometryErrorModel.
step_growth`), all along the unobstructed press arc, keeps the final step's claim with the
disc's inward part dropped (`disc_slack_m`), within the hard cap. A robot whose disc does not
fit asks the localizer (closed loop) for a fix, judged and followed as the gate does
(`judge_fix`, `Belief.fixed`, odometry redefined); a push that still does not fit is
shortened, down to `MIN_PRESS_M`. A stage that cannot be certified is not driven: the settle
ends there with an event (the grasp is closed already; it is never paused for this). After
every stage each belief moves by what its robot reported (`Belief.moved`); in closed loop every
robot is fixed once more when the settle has moved anything (a robot dragged along its edge is
invisible to its odometry: a fix finds it, or, outside its disc, is refused and says so).

The executive never reads the simulator's truth: everything here comes from the robots' states.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from plans.plan import Plan
from runtime.execution.gating import FixPhase, FixStatus
from runtime.execution.grasp_geometry import (
    PressCheck,
    check_press,
    contact_gaps_m,
    fit_rotation,
    grasp_geometry,
    lag_sign,
    mean_gap_m,
    object_turn_rad,
    robot_turns_rad,
    rotation_of_gap_rad,
)
from runtime.execution.uncertainty import Belief

#: The faster wheel's speed (m/s) and acceleration (m/s^2) in a settle stage's press-turns
#: (the other robots' in proportion, so that all take the same time). A gentle acceleration
#: keeps the push slow once the turn has ended (the wheels then press straight ahead at about
#: sqrt(2 a push) until the stop).
WHEEL_SPEED_MPS = 0.02
WHEEL_ACCEL_MPS2 = 0.03
#: A robot more than `ALIGN_RAD` off facing its edge turns to face it first (alone), its faster
#: wheel at `ALIGN_WHEEL_SPEED_MPS` (m/s) and `ALIGN_WHEEL_ACCEL_MPS2` (m/s^2).
ALIGN_RAD = math.radians(3.0)
ALIGN_WHEEL_SPEED_MPS = 0.05
ALIGN_WHEEL_ACCEL_MPS2 = 0.15
#: Each robot pushes ahead by its believed gap plus `PRESS_EXTRA_M` (m), between `MIN_PRESS_M` and
#: `PRESS_M`: more than the gap the stage closes (the robots follow the edge as the object turns
#: back; a push that runs out leaves the robot behind, and its rim slips), and little more
#: (the wheels push on past the turn's end until the stop, and several robots pushing at once
#: shove the object by about their push).
PRESS_EXTRA_M = 0.0025
MIN_PRESS_M = 0.0025
PRESS_M = 0.012
PRESS_STEP_M = 0.001
#: Below this estimated rotation (rad) there is nothing to settle: the mean gap cannot tell it
#: from the odometry's 1/10 inch.
MIN_ROTATION_RAD = math.radians(1.5)
#: The first stage turns the object by at least this (rad): a stage must move the gaps by more
#: than the odometry resolves for the fit to tell the sign.
MIN_PROBE_RAD = math.radians(2.0)
#: One stage turns the object by at most this (rad).
MAX_STAGE_RAD = math.radians(15.0)
#: A residual the fit puts below this (rad) is left: the mean gaps are known to about a
#: millimetre (1/10 inch odometry, the robots' contact points shifting), which after a stage of
#: 5-10 deg puts the residual within about 1-1.5 deg; a correction smaller than that is as likely
#: to add as to remove.
RESOLVE_RAD = math.radians(2.0)
#: A follow-up stage turns by this share of the fitted residual (the fit's noise is of the
#: residual's size: a full correction would as often overshoot as not).
FOLLOW_UP_SHARE = 0.7
MAX_STAGES = 4
#: The mean gap growing by more than this (m) over the first stage: the object turned away.
WRONG_WAY_M = 0.0005
SETTLE = "settle"


@dataclass
class SettleReport:
    """What the settle did: its stages (mean gap, turns), the estimate, and why it ended."""

    stages: list[dict[str, Any]] = field(default_factory=list)
    ended: str = ""
    estimate_rad: float | None = None
    gaps_m: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class _Motion:
    """One robot's part of a stage: turn (rad), push (m), its faster wheel's speed (m/s) and
    acceleration (m/s^2)."""

    turn_rad: float
    press_m: float
    wheel_speed_mps: float
    wheel_accel_mps2: float


class GraspSettle:
    """The settle of one run's final grasp. `links` are the robots' `RobotLink`s, `beliefs` their
    beliefs after the grasp, `gate` the run's `Gate` (slack, error models, hard cap),
    `log_event(text, level=..., kind=..., **fields)` the recording's event log."""

    def __init__(
        self,
        plan: Plan,
        links: Sequence[Any],
        beliefs: Sequence[Belief],
        gate: Any,
        log_event: Callable[..., None],
    ):
        self.plan = plan
        self.links = list(links)
        self.beliefs = list(beliefs)
        self.gate = gate
        self.log_event = log_event
        self.geom = grasp_geometry(plan)
        self.step = len(plan.steps) - 1
        self.report = SettleReport()
        self.driven = False  # whether any robot moved
        self.fixed = [False] * len(self.links)  # an accepted fix since the robot last moved

    async def run(self) -> list[Belief]:
        """Settle the grasp; returns the beliefs after it (moved by every stage driven and, in
        closed loop, at accepted fixes asked once it has ended for every robot without one
        since it last moved: a robot the settle dragged along its edge, which its odometry
        cannot see, is found again)."""
        await self._settle()
        if self.driven and not self.gate.open_loop:
            stale = [i for i, ok in enumerate(self.fixed) if not ok]
            await asyncio.gather(*(self._fix(i) for i in stale))
        return self.beliefs

    async def _settle(self) -> list[Belief]:
        geom = self.geom
        if not await self._align() or not await self._press():
            return self._end(self.report.ended)
        s0 = await self._measure()
        magnitude = rotation_of_gap_rad(geom, s0)
        prior = lag_sign(self.plan)
        self._event(
            f"settle: every robot pressed on its edge; mean contact gap {1000 * s0:.2f} mm: "
            f"|rotation| about {math.degrees(magnitude):.1f} deg; the plan predicts "
            f"{'no direction' if prior == 0 else ('+' if prior > 0 else '-') + ' (lag)'}",
            mean_gap_mm=1000 * s0,
            rotation_deg=math.degrees(magnitude),
            prior=prior,
        )
        if magnitude < MIN_ROTATION_RAD:
            return self._end(
                f"no rotation to settle (below {math.degrees(MIN_ROTATION_RAD):.1f} deg)"
            )
        sign = prior or 1  # the error's presumed sign
        # without a prediction, a first stage of half the estimate: if it is the wrong way, the
        # object turns away by that much only before the gaps tell
        first = magnitude if prior else 0.5 * magnitude
        gaps, turned = [s0], [0.0]
        turn = -sign * min(max(first, MIN_PROBE_RAD), MAX_STAGE_RAD)
        for stage in range(MAX_STAGES):
            applied = await self._turn(stage, turn)
            if applied is None:
                return self._end(self.report.ended)
            turned.append(turned[-1] + applied)
            gaps.append(await self._measure())
            record = {
                "stage": stage,
                "turn_deg": math.degrees(turn),
                "applied_deg": math.degrees(applied),
                "mean_gap_mm": 1000 * gaps[-1],
            }
            if stage == 0 and gaps[-1] - gaps[0] > WRONG_WAY_M:
                # pushed back: the object turned away from its goal (and may have slipped, so
                # the turn is not what it turned): reverse, sized from the gap, fit from here
                sign = -sign
                gaps, turned = gaps[-1:], [0.0]
                turn = -sign * min(rotation_of_gap_rad(geom, gaps[0]), MAX_STAGE_RAD)
                self._stage_event(record, "the robots were pushed back: reversing")
                continue
            theta0, offset, _rms = fit_rotation(geom, gaps, turned)
            now = theta0 + turned[-1]
            self.report.estimate_rad = now
            record.update(estimate_deg=math.degrees(now), offset_mm=1000 * offset)
            if abs(now) <= RESOLVE_RAD:
                self._stage_event(record, "within what the gaps resolve")
                return self._end(f"settled: rotation estimated {math.degrees(now):+.1f} deg")
            turn = -math.copysign(min(FOLLOW_UP_SHARE * abs(now), MAX_STAGE_RAD), now)
            self._stage_event(record, f"estimated {math.degrees(now):+.1f} deg: turning on")
        est = self.report.estimate_rad
        return self._end(
            f"{MAX_STAGES} stages done"
            + ("" if est is None else f": rotation estimated {math.degrees(est):+.1f} deg")
        )

    async def _measure(self) -> float:
        """The mean gap (m) where the three robots stand (they stand still): from fresh states,
        and in closed loop from fixes for the robots whose fix is accepted. A few degrees are a
        millimetre or two of mean gap (`gap_of_rotation_m`), while odometry reports 1/10 inch and
        has drifted over the closing's drive; a fix is good to about half a millimetre."""
        await asyncio.gather(*(link.poll() for link in self.links))
        positions = np.array([link.pose[:2] for link in self.links], dtype=float)
        if not self.gate.open_loop:
            fixed = await asyncio.gather(*(self._fix(i) for i in range(len(self.links))))
            for i, ok in enumerate(fixed):
                if ok:
                    positions[i] = self.beliefs[i].x_m, self.beliefs[i].y_m
        s = mean_gap_m(self.geom, positions)
        self.report.gaps_m.append(s)
        return s

    async def _align(self) -> bool:
        """Every robot whose heading is more than `ALIGN_RAD` off its edge's inward normal (the
        closing drives toward g_i from where the robot believes it stands, and a turn that
        stalls on the object is left there) turns in place to face it, one robot at a time and
        pushing nothing: a robot turning alone against an object the others hold neither moves
        it nor itself. False when a turn cannot be certified."""
        turns = {}
        for i, link in enumerate(self.links):
            inward = -self.geom.normals[i]
            turn = math.remainder(math.atan2(inward[1], inward[0]) - link.pose[2], 2 * math.pi)
            if abs(turn) > ALIGN_RAD:
                turns[i] = turn
        certified = await self._certified(
            "turning to face the edges",
            lambda: (None, [self._check(i, turn, 0.0) for i, turn in turns.items()]),
        )
        if certified is None:
            return False
        for i, turn in turns.items():
            self.driven = True
            link, b = self.links[i], self.beliefs[i]
            m0, t0 = link.moved_m, link.turned_rad
            short = await link.press_turn(
                turn,
                0.0,
                wheel_speed_mps=ALIGN_WHEEL_SPEED_MPS,
                wheel_accel_mps2=ALIGN_WHEEL_ACCEL_MPS2,
            )
            self.beliefs[i] = b.moved(
                *link.pose,
                distance_m=link.moved_m - m0,
                angle_rad=link.turned_rad - t0,
                model=self.gate.models[i],
            )
            self._event(
                f"settle: {link.id} turned {math.degrees(turn):+.1f} deg in place to face its "
                "edge" + (f" ({short})" if short else ""),
                robot_id=link.id,
                turn_deg=math.degrees(turn),
            )
        return True

    async def _press(self) -> bool:
        """Every robot pushes ahead until it stands against the object: a robot the closing left
        short of it (the others pushed it away after it had stopped) is in contact again, so the
        gaps mean what `mean_gap_m` assumes. False when it cannot be certified."""
        return await self._drive("press", [0.0, 0.0, 0.0])

    async def _turn(self, stage: int, object_turn: float) -> float | None:
        """Drive one stage: the robots turn so that the object turns by `object_turn` (rad).
        Returns the object's turn as the robots' measured turns make it, or None when the stage
        cannot be certified."""
        heads = [link.pose[2] for link in self.links]
        if not await self._drive(f"stage {stage}", robot_turns_rad(self.geom, object_turn)):
            return None
        actual = [
            math.remainder(link.pose[2] - h0, 2 * math.pi) for link, h0 in zip(self.links, heads)
        ]
        return object_turn_rad(self.geom, actual)

    def _motions(self, turns) -> list[_Motion]:
        """The robots' parts of a stage turning by `turns` (rad): each pushes by its believed gap
        plus `PRESS_EXTRA_M`; the faster wheels' speeds in proportion to their travel, so that
        every robot's press-turn takes the same time (a robot turning alone rolls along its
        edge, which its odometry does not see)."""
        gaps = contact_gaps_m(self.geom, np.array([link.pose[:2] for link in self.links]))
        press = [min(PRESS_M, max(MIN_PRESS_M, float(g) + PRESS_EXTRA_M)) for g in gaps]
        travel = [
            max(abs(p + s * link.robot.track_width_m * t) for s in (-0.5, 0.5))
            for p, t, link in zip(press, turns, self.links)
        ]
        longest = max(travel)
        return [
            _Motion(float(t), p, WHEEL_SPEED_MPS * d / longest, WHEEL_ACCEL_MPS2 * d / longest)
            for t, p, d in zip(turns, press, travel)
        ]

    async def _drive(self, what: str, turns) -> bool:
        """Certify and drive one stage (every robot's `press_turn` at once); beliefs move by
        what each robot reports. False (nothing driven, `report.ended` says why) when a robot's
        part cannot be certified even with the shortest push."""
        gate = self.gate
        certified = await self._certified(what, lambda: self._certify(turns))
        if certified is None:
            return False
        motions, checks = certified
        for c in checks:
            rid = self.links[c.robot].id
            self.log_event(
                f"{rid}: settle {what} certified: turn {math.degrees(c.turn_rad):+.1f} deg "
                f"pushing up to {1000 * c.press_m:.1f} mm, disc {1000 * c.radius_m:.2f} + "
                f"{1000 * c.growth_m:.2f} mm, {1000 * c.arc_slack_m:.2f} mm inside the contact "
                "claim along the press arc",
                kind="settle-check",
                robot_id=rid,
                step=self.step,
                radius_m=c.radius_m,
                growth_m=c.growth_m,
                start_slack_m=c.start_slack_m,
                arc_slack_m=c.arc_slack_m,
            )
        before = [(link.moved_m, link.turned_rad) for link in self.links]
        self.driven = True
        self.fixed = [False] * len(self.links)
        together = asyncio.Barrier(len(self.links))
        shorts = await _at_once(
            [
                link.press_turn(
                    m.turn_rad,
                    m.press_m,
                    wheel_speed_mps=m.wheel_speed_mps,
                    wheel_accel_mps2=m.wheel_accel_mps2,
                    together=together,
                )
                for link, m in zip(self.links, motions)
            ],
            together,
        )
        for link, short in zip(self.links, shorts):
            if isinstance(short, str):
                self.log_event(f"{link.id}: {short}", level="WARN", kind=SETTLE, robot_id=link.id)
        for i, (link, (m0, t0)) in enumerate(zip(self.links, before)):
            self.beliefs[i] = self.beliefs[i].moved(
                *link.pose,
                distance_m=link.moved_m - m0,
                angle_rad=link.turned_rad - t0,
                model=gate.models[i],
            )
        return True

    async def _certified(self, what: str, certify: Callable[[], tuple[Any, list[PressCheck]]]):
        """`certify()` -> (motions, checks), asking fixes for the refused robots (as the gate
        does: the discs the grasp left may be too large for the press) and certifying again, up
        to the gate's `fix_attempts` times. None (`report.ended` says why) when a robot's part
        still cannot be certified."""
        asks = 0 if self.gate.open_loop else self.gate.fix_attempts
        for attempt in range(asks + 1):
            motions, checks = certify()
            refused = [c for c in checks if not c.ok]
            if not refused:
                return motions, checks
            if attempt < asks:
                await asyncio.gather(*(self._fix(c.robot) for c in refused))
        why = "; ".join(f"{self.links[c.robot].id}: {c.reason}" for c in refused)
        self.report.ended = f"{what} cannot be certified ({why}): not driven"
        return None

    def _check(self, i: int, turn_rad: float, press_m: float) -> PressCheck:
        return check_press(
            self.geom,
            i,
            self.beliefs[i],
            turn_rad,
            press_m,
            model=self.gate.models[i],
            slack_at=self._slack_at(i),
            hard_cap_m=self.gate.hard_cap_m,
        )

    def _certify(self, turns) -> tuple[list[_Motion], list[PressCheck]]:
        """Every robot's part of a stage turning by `turns` and its check; a push that cannot
        be certified is shortened, down to `MIN_PRESS_M`."""
        motions = self._motions(turns)
        checks = []
        for i, m in enumerate(motions):
            press = m.press_m
            while True:
                check = self._check(i, m.turn_rad, press)
                if check.ok or press - PRESS_STEP_M < MIN_PRESS_M - 1e-12:
                    break
                press -= PRESS_STEP_M
            checks.append(check)
            motions[i] = dataclasses.replace(m, press_m=press)
        return motions, checks

    async def _fix(self, i: int) -> bool:
        """Ask the localizer for robot i (it stands still) through the gate, and follow an
        accepted fix as the executive does: the belief moves to it and the robot's odometry is
        redefined there. True when the fix is accepted."""
        link = self.links[i]
        self.beliefs[i], attempt = await self.gate.ask(
            self.beliefs[i], self.step, FixPhase.SETTLE, None
        )
        ok = attempt.status == FixStatus.ACCEPTED
        self.fixed[i] = ok
        if ok:
            b = self.beliefs[i]
            await link.define_pose(b.x_m, b.y_m, b.heading_rad)
        self.log_event(
            f"{link.id}: settle fix {'accepted' if ok else 'not accepted'}: {attempt.reason}",
            # rejected: seen outside its disc, the disc did not hold
            level="WARN" if attempt.status == FixStatus.REJECTED else "INFO",
            kind="settle-fix",
            robot_id=link.id,
            step=self.step,
            accepted=ok,
            radius_m=self.beliefs[i].radius_m,
        )
        return ok

    def _slack_at(self, i: int) -> Callable[[np.ndarray], float]:
        """Robot i's slack (m) at a point for the final step's target: the contact claim."""
        s = self.gate.slack
        req = s.at(self.step, i).target_requirement
        return lambda q: req.slack_at(q, s.radius_m, s.contact_slack_m)

    def _stage_event(self, record: dict[str, Any], what: str) -> None:
        self.report.stages.append(record)
        est = record.get("estimate_deg")
        self._event(
            f"settle stage {record['stage']}: object turned {record['applied_deg']:+.1f} deg "
            f"(asked {record['turn_deg']:+.1f}), mean gap {record['mean_gap_mm']:.2f} mm"
            + ("" if est is None else f", rotation now {est:+.1f} deg")
            + f"; {what}",
            **record,
        )

    def _event(self, text: str, level: str = "INFO", **fields: Any) -> None:
        self.log_event(text, level=level, kind=SETTLE, step=self.step, **fields)

    def _end(self, why: str) -> list[Belief]:
        self.report.ended = why
        level = "WARN" if "cannot be certified" in why else "INFO"
        self._event(f"settle ended: {why}", level=level, ended=why)
        return self.beliefs


async def _at_once(coros: list, barrier: asyncio.Barrier) -> list:
    """Run the robots' press-turns together; when one fails, break the barrier the others may be
    waiting at (their pr never goes out), wait for them, and raise the first failure."""
    tasks = [asyncio.ensure_future(c) for c in coros]
    try:
        done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_EXCEPTION)
        if any(t.exception() is not None for t in done):
            await barrier.abort()
        results = await asyncio.gather(*tasks, return_exceptions=True)
    except asyncio.CancelledError:
        for t in tasks:
            t.cancel()
        raise
    for r in results:
        if isinstance(r, BaseException) and not isinstance(r, asyncio.BrokenBarrierError):
            raise r
    return results


async def settle_grasp(
    plan: Plan,
    links: Sequence[Any],
    beliefs: Sequence[Belief],
    gate: Any,
    log_event: Callable[..., None],
) -> list[Belief]:
    """Settle the final grasp of `plan` (see the module docstring); the beliefs after it."""
    return await GraspSettle(plan, links, beliefs, gate, log_event).run()
