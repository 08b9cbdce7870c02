"""The robot side of the Ndirect protocol: a simulated Scout answering its controller.

`SimScout.respond(frame)` answers one well-framed packet the way the fact sheet says a Scout
does: a full state packet carrying the command's own type for every state command, the short
replies for get_sn/get_rc/get_rv/get_bp/get_ra, NAK (type 8) for a type a Scout does not
accept or a payload of the wrong size, and nothing at all for bytes that are not a frame (the
transport drops those). Motion goes to the simulated base (`drivers/sim/base.py`); sonar and
bumpers come from the physics world.

Time: robot-internal physics (motion, odometry, the state packet's clock) runs on simulated
time; what a controller measures with its own clock runs on wall time: the conf_tm watchdog
and ws's timeout (docs/protocol.md, "Time in the simulator").

Watchdog (conf_tm, s): armed each time the robot finishes answering its holder, disarmed when
the holder's next command arrives (other connections' reads do not count: `respond(...,
heartbeat=False)`); it fires (stops the base, logs) when the holder stays silent that long.
While a ws is pending the controller is waiting on the robot, so the watchdog is not running.

ws(t, s, r, timeout): answers with a state packet (type 31) once the selected wheels (t: right,
s: left; r, the turret, does not exist) have finished their motion, or after `timeout` seconds
(0: at once).
"""

from __future__ import annotations

import asyncio
import logging
import math

from drivers.scout import defaults
from drivers.scout.protocol import (
    INCH_M,
    BumperReply,
    Command,
    ConfigurationReply,
    Frame,
    Nak,
    ProtocolError,
    RaReply,
    SonarReply,
    StatePacket,
    VelocityReply,
    decode_command,
    m_to_tenth_inch,
    rad_to_tenth_degree,
)
from drivers.sim.base import DiffDriveBase, UnsupportedCommand

log = logging.getLogger("micad.sim")

#: Raw voltage bytes reported (230: 11.29 V CPU, 12.09 V motors; a charged battery).
VOLTAGE_RAW = 230
NO_ECHO_IN = 255


def _s16(v: int) -> int:
    return max(-32767, min(32767, v))


class SimScout:
    """One simulated Scout: protocol answers, watchdog, sensors. Lives on the sim thread's loop.

    `world` must offer `time_s`, `sonar_m(index)` and `bumper_bits(index)`.
    """

    def __init__(self, index: int, base: DiffDriveBase, world, name: str | None = None):
        self.index = index
        self.base = base
        self.world = world
        self.name = name or f"scout-{index}"
        self.controller = None  # the holder's link (else the newest), for fault injection
        self.watchdog_s = 0
        self.watchdog_fired = 0  # how often the watchdog stopped the base
        self.sonar_rate = 0
        self.sonar_order: tuple[int, ...] = tuple(range(16))
        self.baud = defaults.BAUD
        self.commands_received = 0
        self._watchdog: asyncio.TimerHandle | None = None
        self._motion_waiters: list[tuple[bool, bool, asyncio.Future]] = []

    # --------------------------------------------------------------------- protocol

    async def respond(self, frame: Frame, heartbeat: bool = True) -> bytes:
        """The reply to one frame (always exactly one packet). `heartbeat`: the frame comes from
        the controller holding the robot, so it counts for the watchdog (a reader's gs must not
        keep the robot going when its holder has gone silent)."""
        if heartbeat:
            self._disarm_watchdog()
        self.commands_received += 1
        try:
            cmd = decode_command(frame)
        except ProtocolError as exc:
            log.info("%s: NAK: %s", self.name, exc)
            reply = Nak().encode()
        else:
            try:
                reply = await self._answer(cmd)
            except UnsupportedCommand as exc:
                log.info("%s: NAK: %s", self.name, exc)
                reply = Nak().encode()
        if heartbeat:
            self._arm_watchdog()
        return reply

    async def _answer(self, cmd: Command) -> bytes:
        name = cmd.name
        if name == "ws":
            await self._wait_stopped(cmd)
        elif name == "conf_tm":
            self.watchdog_s = cmd.args[0]
        elif name == "conf_sn":
            self.sonar_rate = cmd.args[0]
            order = []
            for s in cmd.args[1:]:
                if s == 255:
                    break
                order.append(s)
            self.sonar_order = tuple(order)
        elif name == "conf_ser":
            self.baud = cmd.args[1]
        elif name == "get_sn":
            return SonarReply(self._sonar_in(), self._time_ms()).encode()
        elif name == "get_rc":
            p = self._state(cmd.type)
            return ConfigurationReply(p.x, p.y, p.steer, p.turret).encode()
        elif name == "get_rv":
            p = self._state(cmd.type)
            return VelocityReply(p.vtrans, p.vsteer, p.vturret).encode()
        elif name == "get_bp":
            return BumperReply(self.world.bumper_bits(self.index), self._time_ms()).encode()
        elif name == "get_ra":
            return RaReply().encode()
        elif name != "gs":
            self.base.execute(cmd)
        return self._state(cmd.type).encode()

    def _time_ms(self) -> int:
        return int(self.world.time_s * 1000.0) & 0xFFFFFFFF

    def _sonar_in(self) -> tuple[int, ...]:
        ranges = self.world.sonar_m(self.index)
        out = [NO_ECHO_IN] * 16
        for s in self.sonar_order:
            if 0 <= s < 16:
                out[s] = max(0, min(NO_ECHO_IN, int(ranges[s] / INCH_M)))
        return tuple(out)

    def _state(self, packet_type: int) -> StatePacket:
        o = self.base.odometry
        return StatePacket(
            type=packet_type,
            sonar_in=self._sonar_in(),
            bumpers=self.world.bumper_bits(self.index),
            x=_s16(m_to_tenth_inch(o.x_m)),
            y=_s16(m_to_tenth_inch(o.y_m)),
            steer=rad_to_tenth_degree(o.heading_rad % (2.0 * math.pi)) % 3600,
            turret=0,
            vtrans=_s16(m_to_tenth_inch(o.v_mps)),
            vsteer=_s16(rad_to_tenth_degree(o.omega_radps)),
            vturret=0,
            compass=0,
            motor=self.base.motor_flags,
            time_ms=self._time_ms(),
            cpu_raw=VOLTAGE_RAW,
            motor_raw=VOLTAGE_RAW,
        )

    # ---------------------------------------------------------------- ws and watchdog

    async def _wait_stopped(self, cmd: Command) -> None:
        t, s, _r, timeout_s = cmd.args
        right, left = bool(t), bool(s)
        if timeout_s == 0 or not self.base.moving_axes(right, left):
            return
        fut = asyncio.get_running_loop().create_future()
        waiter = (right, left, fut)
        self._motion_waiters.append(waiter)
        try:
            await asyncio.wait_for(fut, timeout_s)
        except TimeoutError:
            pass
        finally:
            self._motion_waiters.remove(waiter)

    @property
    def waiting(self) -> bool:
        """True while a ws waits for the end of a motion (checked by the physics loop)."""
        return bool(self._motion_waiters)

    def check_motion(self) -> None:
        """Called after physics steps while `waiting`: release each ws whose motion has ended
        (a holder that came back on a new connection may wait beside its old one)."""
        for right, left, fut in self._motion_waiters:
            if not fut.done() and not self.base.moving_axes(right, left):
                fut.set_result(None)

    def _arm_watchdog(self) -> None:
        if self.watchdog_s:
            self._watchdog = asyncio.get_running_loop().call_later(
                self.watchdog_s, self._watchdog_fire
            )

    def _disarm_watchdog(self) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
            self._watchdog = None

    def _watchdog_fire(self) -> None:
        self._watchdog = None
        self.watchdog_fired += 1
        # a controller that left its robot at rest (a run that ended) is no news: say it only
        # when the watchdog really stopped a motion
        level = logging.WARNING if self.base.moving_axes(True, True) else logging.INFO
        log.log(
            level,
            "%s: watchdog: no command for %d s, stopping the base",
            self.name,
            self.watchdog_s,
        )
        self.base.stop()

    def shutdown(self) -> None:
        self._disarm_watchdog()
        for _r, _l, fut in self._motion_waiters:
            if not fut.done():
                fut.cancel()
