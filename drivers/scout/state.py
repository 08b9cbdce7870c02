"""What a Scout reports about itself, in SI units (the state packet, converted)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from drivers.scout.protocol import (
    CPU_VOLTS_RANGE,
    INCH_M,
    MOTOR_VOLTS_RANGE,
    StatePacket,
    tenth_degree_to_rad,
    tenth_inch_to_m,
    volts_from_raw,
)

#: Motor status bits 0 and 1: a wheel is moving (left, right in the ROS drivers' reading;
#: translation, steering in Nclient.h's; either way "a motion is in progress").
MOTOR_MOVING_MASK = 0b11


def wrap_angle(rad: float) -> float:
    """Angle in (-pi, pi]."""
    a = math.remainder(rad, 2.0 * math.pi)
    return math.pi if a == -math.pi else a


@dataclass(frozen=True)
class ScoutState:
    """One state packet in SI units (odometry as the robot integrates it, not ground truth).

    x_m, y_m: odometry position; heading_rad: odometry heading wrapped to (-pi, pi];
    v_mps / omega_radps: translational / rotational velocity the robot reports; bumpers: the
    24-bit bumper vector; sonar_m: 16 ranges (6.477 m = 255 in = no echo); motor_flags: the
    motor status byte (bits 0-1 = moving); battery_v / cpu_v: motor and CPU voltages;
    robot_time_ms: the robot clock (wraps after 49 days); reply_type: the command answered.
    """

    x_m: float
    y_m: float
    heading_rad: float
    v_mps: float
    omega_radps: float
    bumpers: int
    sonar_m: tuple[float, ...]
    motor_flags: int
    battery_v: float
    cpu_v: float
    robot_time_ms: int
    turret_rad: float = 0.0
    reply_type: int = 7

    @property
    def robot_time_s(self) -> float:
        return self.robot_time_ms / 1000.0

    @property
    def moving(self) -> bool:
        """True while the base reports a motion in progress (motor status bits 0-1)."""
        return bool(self.motor_flags & MOTOR_MOVING_MASK)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["robot_time_s"] = self.robot_time_s
        d["moving"] = self.moving
        return d

    @classmethod
    def from_packet(cls, p: StatePacket) -> ScoutState:
        return cls(
            x_m=tenth_inch_to_m(p.x),
            y_m=tenth_inch_to_m(p.y),
            heading_rad=wrap_angle(tenth_degree_to_rad(p.steer)),
            v_mps=tenth_inch_to_m(p.vtrans),
            omega_radps=tenth_degree_to_rad(p.vsteer),
            bumpers=p.bumpers,
            sonar_m=tuple(s * INCH_M for s in p.sonar_in),
            motor_flags=p.motor,
            battery_v=volts_from_raw(p.motor_raw, MOTOR_VOLTS_RANGE),
            cpu_v=volts_from_raw(p.cpu_raw, CPU_VOLTS_RANGE),
            robot_time_ms=p.time_ms,
            turret_rad=tenth_degree_to_rad(p.turret),
            reply_type=p.type,
        )
