"""The motion firmware of a simulated Scout: two wheel controllers fed by their own encoders.

Each wheel runs one of: idle, position (a `pr` target, reached with a trapezoidal profile on
its encoder reading), velocity (`vm`), stopping (`st` or the watchdog: decelerate to rest) or
limp (`lp`: no drive). Speeds and accelerations are per wheel, set by `sp`/`ac` (or their mv
modes) in wheel (encoder) units, capped by the hardware limits below. A motion is over when
every wheel is idle; a wheel held back by an obstacle keeps pushing (force-limited by the
world) and its motion never ends until `st`, which is what a real position loop does.

Wheel order on the wire is Nomadic's: the first argument of pr/vm/sp/ac/mv is the right wheel.
"""

from __future__ import annotations

import math

from drivers.scout.protocol import (
    MV_AC,
    MV_IGNORE,
    MV_LP,
    MV_PR,
    MV_SP,
    MV_VM,
    Command,
    tenth_inch_to_m,
)
from drivers.sim.odometry import Odometry

#: A Scout's wheels do not go faster than this (open-source drivers cap at 1 m/s).
HARDWARE_MAX_SPEED_MPS = 1.0
HARDWARE_MAX_ACCEL_MPS2 = 3.0
#: Factory settings until sp/ac say otherwise.
DEFAULT_SPEED_MPS = 0.5
DEFAULT_ACCEL_MPS2 = 1.0
#: A position move is done when the encoder is this close to its target (0.5 mm).
POSITION_TOLERANCE_M = 0.0005

IDLE, POSITION, VELOCITY, STOPPING, LIMP = "idle", "position", "velocity", "stopping", "limp"
#: Motor status byte: bit 0 left wheel moving, bit 1 right wheel moving, bits 2-3 battery
#: level (0b10 = high); the ROS drivers' reading of a Scout's byte.
MOTOR_LEFT_MOVING, MOTOR_RIGHT_MOVING, MOTOR_BATTERY_HIGH = 0x01, 0x02, 0x08


class UnsupportedCommand(ValueError):
    """A command the simulated base does not implement (the robot answers NAK)."""


def _approach(value: float, goal: float, step: float) -> float:
    if value < goal:
        return min(goal, value + step)
    return max(goal, value - step)


class Wheel:
    """One wheel's controller; `u_mps` is the commanded rim speed in encoder units."""

    def __init__(self) -> None:
        self.mode = IDLE
        self.target_m = 0.0
        self.velocity_mps = 0.0
        self.u_mps = 0.0
        self.speed_mps = DEFAULT_SPEED_MPS
        self.accel_mps2 = DEFAULT_ACCEL_MPS2

    @property
    def moving(self) -> bool:
        return self.mode not in (IDLE, LIMP)

    def move_by(self, encoder_m: float, delta_m: float) -> None:
        self.mode, self.target_m = POSITION, encoder_m + delta_m

    def run_at(self, velocity_mps: float) -> None:
        self.mode = VELOCITY
        self.velocity_mps = max(-HARDWARE_MAX_SPEED_MPS, min(HARDWARE_MAX_SPEED_MPS, velocity_mps))

    def stop(self) -> None:
        if self.mode != LIMP:
            self.mode = STOPPING if self.u_mps != 0.0 else IDLE

    def limp(self) -> None:
        self.mode, self.u_mps = LIMP, 0.0

    def control(self, dt: float, encoder_m: float, measured_mps: float) -> float:
        """Advance one step; returns the commanded rim speed (encoder m/s)."""
        a = self.accel_mps2
        if self.mode == POSITION:
            rem = self.target_m - encoder_m
            if abs(rem) <= POSITION_TOLERANCE_M and abs(self.u_mps) <= 2.0 * a * dt:
                self.mode, self.u_mps = IDLE, 0.0
                return 0.0
            brake = math.sqrt(2.0 * a * max(abs(rem) - 0.5 * POSITION_TOLERANCE_M, 0.0))
            goal = math.copysign(min(self.speed_mps, brake, abs(rem) / dt), rem)
            self.u_mps = _approach(self.u_mps, goal, a * dt)
        elif self.mode == VELOCITY:
            self.u_mps = _approach(self.u_mps, self.velocity_mps, a * dt)
        elif self.mode == STOPPING:
            self.u_mps = _approach(self.u_mps, 0.0, a * dt)
            if self.u_mps == 0.0:
                self.mode = IDLE
        elif self.mode == LIMP:
            self.u_mps = measured_mps  # free-rolling: the wheel goes wherever it is pushed
        else:
            self.u_mps = 0.0
        return self.u_mps


class DiffDriveBase:
    """Firmware of one simulated Scout base: wheel controllers, limits and odometry."""

    def __init__(self, odometry: Odometry):
        self.odometry = odometry
        self.right = Wheel()
        self.left = Wheel()
        self._measured = (0.0, 0.0)

    # ---------------------------------------------------------------------- commands

    def execute(self, cmd: Command) -> None:
        """Apply a motion or pose command; raises `UnsupportedCommand` for what it cannot do."""
        o = self.odometry
        a = cmd.args
        if cmd.name == "pr":
            self.right.move_by(o.encoder_right_m, tenth_inch_to_m(a[0]))
            self.left.move_by(o.encoder_left_m, tenth_inch_to_m(a[1]))
        elif cmd.name == "vm":
            self.right.run_at(tenth_inch_to_m(a[0]))
            self.left.run_at(tenth_inch_to_m(a[1]))
        elif cmd.name == "sp":
            self._set_speed(self.right, a[0])
            self._set_speed(self.left, a[1])
        elif cmd.name == "ac":
            self._set_accel(self.right, a[0])
            self._set_accel(self.left, a[1])
        elif cmd.name == "st":
            self.right.stop()
            self.left.stop()
        elif cmd.name == "lp":
            self.right.limp()
            self.left.limp()
        elif cmd.name == "mv":
            self._mv(self.right, o.encoder_right_m, a[0], a[1])
            self._mv(self.left, o.encoder_left_m, a[2], a[3])
        elif cmd.name == "dp":
            o.define(x_m=tenth_inch_to_m(a[0]), y_m=tenth_inch_to_m(a[1]))
        elif cmd.name == "da":
            o.define(heading_rad=math.radians(a[0] / 10.0))
        elif cmd.name == "zr":
            o.define(0.0, 0.0, 0.0)
        else:
            raise UnsupportedCommand(f"{cmd.name} is not a motion command")

    def _mv(self, wheel: Wheel, encoder_m: float, mode: int, value: int) -> None:
        if mode == MV_IGNORE:
            return
        if mode == MV_VM:
            wheel.run_at(tenth_inch_to_m(value))
        elif mode == MV_PR:
            wheel.move_by(encoder_m, tenth_inch_to_m(value))
        elif mode == MV_LP:
            wheel.limp()
        elif mode == MV_AC:
            self._set_accel(wheel, value)
        elif mode == MV_SP:
            self._set_speed(wheel, value)
        else:  # pa, torque, motor-test modes: a Scout base has no use for them here
            raise UnsupportedCommand(f"mv mode {mode} is not supported")

    @staticmethod
    def _set_speed(wheel: Wheel, tenth_in_per_s: int) -> None:
        wheel.speed_mps = min(
            HARDWARE_MAX_SPEED_MPS, max(tenth_inch_to_m(1), tenth_inch_to_m(abs(tenth_in_per_s)))
        )

    @staticmethod
    def _set_accel(wheel: Wheel, tenth_in_per_s2: int) -> None:
        wheel.accel_mps2 = min(
            HARDWARE_MAX_ACCEL_MPS2, max(tenth_inch_to_m(1), tenth_inch_to_m(abs(tenth_in_per_s2)))
        )

    def stop(self) -> None:
        self.right.stop()
        self.left.stop()

    # ----------------------------------------------------------------------- physics

    @property
    def moving(self) -> bool:
        return self.right.moving or self.left.moving

    @property
    def limp(self) -> bool:
        return self.right.mode == LIMP and self.left.mode == LIMP

    def moving_axes(self, right: bool, left: bool) -> bool:
        return (right and self.right.moving) or (left and self.left.moving)

    @property
    def motor_flags(self) -> int:
        flags = MOTOR_BATTERY_HIGH
        if self.left.moving:
            flags |= MOTOR_LEFT_MOVING
        if self.right.moving:
            flags |= MOTOR_RIGHT_MOVING
        return flags

    def control(self, dt: float) -> tuple[float, float]:
        """One control step: the body twist (v_mps, omega_radps) the wheels are trying to make."""
        o = self.odometry
        ur = self.right.control(dt, o.encoder_right_m, self._measured[0])
        ul = self.left.control(dt, o.encoder_left_m, self._measured[1])
        return o.body_velocity(ur, ul)

    def sense(self, dt: float, v_mps: float, omega_radps: float) -> None:
        """Feed the body's true twist after the physics step: the encoders roll with it."""
        gr, gl = self.odometry.ground_travel(v_mps, omega_radps, dt)
        self.odometry.roll(dt, gr, gl)
        e = self.odometry.errors
        self._measured = (
            gr / dt / (1.0 + e.right_radius_error),
            gl / dt / (1.0 + e.left_radius_error),
        )
