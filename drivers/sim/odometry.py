"""Simulated wheel encoders and the dead reckoning a Scout's firmware does with them.

The error model (all per robot, drawn once from a seeded generator, except slip):

* wheel radius mismatch: a wheel's true radius is (1 + e) times what the firmware believes, so
  it rolls (1 + e) times farther than its encoder reports;
* track error: the true wheel track is (1 + e_t) times the firmware's, so turns are misjudged;
* random slip: each wheel's encoder reading wanders from its ground travel as a random walk
  with standard deviation `slip_std_m_per_sqrt_m` * sqrt(distance rolled).

Encoders count wheel rotation. When a Scout pushes against something it cannot move, the
model's choice is that the motors stall (force-limited) rather than the tyres spinning, so the
wheels roll only as far as the robot really goes: odometry then reports the short distance it
actually moved, not the distance commanded. Sideways sliding (being shoved) is invisible to
the encoders, as on a real differential drive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OdometryErrors:
    """Odometry error parameters of one robot (dimensionless factors; slip in m per sqrt(m))."""

    right_radius_error: float = 0.0
    left_radius_error: float = 0.0
    track_error: float = 0.0
    slip_std_m_per_sqrt_m: float = 0.0

    @classmethod
    def none(cls) -> OdometryErrors:
        return cls()

    @classmethod
    def sample(
        cls,
        rng: np.random.Generator,
        *,
        radius_std: float = 0.001,
        track_std: float = 0.005,
        slip_std_m_per_sqrt_m: float = 0.001,
    ) -> OdometryErrors:
        """Draw a robot's errors: radius and track errors ~ N(0, std) (0.1 % and 0.5 % by default:
        a Scout whose wheel radii and track were calibrated; slip 1 mm per sqrt(m)). Chosen with
        the fleet's default disc growth (runtime/config.py, docs/operator-guide.md) so that the
        uncertainty disc bounds the drift on plans of a few metres."""
        return cls(
            right_radius_error=float(rng.normal(0.0, radius_std)),
            left_radius_error=float(rng.normal(0.0, radius_std)),
            track_error=float(rng.normal(0.0, track_std)),
            slip_std_m_per_sqrt_m=slip_std_m_per_sqrt_m,
        )


class Odometry:
    """Encoders and dead reckoning of one base, in firmware (believed) units: metres, radians.

    `roll(dt, ground_right_m, ground_left_m)` takes how far each wheel's contact point truly
    moved along the wheel's direction in one step; the encoders turn that into counts with the
    error model and the firmware integrates its pose with its believed track.
    """

    def __init__(self, track_width_m: float, errors: OdometryErrors, rng: np.random.Generator):
        self.track_width_m = track_width_m  # what the firmware believes
        self.errors = errors
        self.rng = rng
        self.encoder_right_m = 0.0
        self.encoder_left_m = 0.0
        self.x_m = 0.0
        self.y_m = 0.0
        self.heading_rad = 0.0
        self.v_mps = 0.0  # filtered measured velocities
        self.omega_radps = 0.0

    @property
    def true_track_width_m(self) -> float:
        return self.track_width_m * (1.0 + self.errors.track_error)

    def surface_speeds(self, right_cmd_mps: float, left_cmd_mps: float) -> tuple[float, float]:
        """True rim speeds of wheels the firmware spins at the commanded (encoder) speeds."""
        return (
            right_cmd_mps * (1.0 + self.errors.right_radius_error),
            left_cmd_mps * (1.0 + self.errors.left_radius_error),
        )

    def body_velocity(self, right_cmd_mps: float, left_cmd_mps: float) -> tuple[float, float]:
        """(v_mps, omega_radps) the wheels would give the body if nothing resisted."""
        r, l = self.surface_speeds(right_cmd_mps, left_cmd_mps)
        return 0.5 * (r + l), (r - l) / self.true_track_width_m

    def ground_travel(self, v_mps: float, omega_radps: float, dt: float) -> tuple[float, float]:
        """How far each true wheel contact point moves along the heading for a body twist."""
        half = 0.5 * self.true_track_width_m * omega_radps
        return (v_mps + half) * dt, (v_mps - half) * dt

    def roll(self, dt: float, ground_right_m: float, ground_left_m: float) -> None:
        e = self.errors
        dr = ground_right_m / (1.0 + e.right_radius_error)
        dl = ground_left_m / (1.0 + e.left_radius_error)
        # Draw slip only while rolling, so a run's drift depends on its motions, not on idle time.
        if e.slip_std_m_per_sqrt_m > 0.0 and max(abs(ground_right_m), abs(ground_left_m)) > 1e-9:
            s = e.slip_std_m_per_sqrt_m
            dr += s * math.sqrt(abs(ground_right_m)) * float(self.rng.standard_normal())
            dl += s * math.sqrt(abs(ground_left_m)) * float(self.rng.standard_normal())
        self.encoder_right_m += dr
        self.encoder_left_m += dl
        ds = 0.5 * (dr + dl)
        dth = (dr - dl) / self.track_width_m
        mid = self.heading_rad + 0.5 * dth
        self.x_m += ds * math.cos(mid)
        self.y_m += ds * math.sin(mid)
        self.heading_rad += dth
        # The reported velocities are measured, smoothed over ~50 ms like a firmware would.
        a = min(1.0, dt / 0.05)
        self.v_mps += a * (ds / dt - self.v_mps)
        self.omega_radps += a * (dth / dt - self.omega_radps)

    def define(
        self, x_m: float | None = None, y_m: float | None = None, heading_rad: float | None = None
    ) -> None:
        if x_m is not None:
            self.x_m = x_m
        if y_m is not None:
            self.y_m = y_m
        if heading_rad is not None:
            self.heading_rad = heading_rad
