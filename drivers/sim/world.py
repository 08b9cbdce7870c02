"""The physical world of the simulation (pymunk, top-down, metres, kilograms, seconds).

* The object is a dynamic convex polygon resting on the floor. pymunk has no floor, so floor
  friction is two velocity constraints to the static body with force limits (max_bias 0, so they
  only ever resist motion): a pivot at the centre of mass limited to the Coulomb force
  mu m g, and a gear limited to the Coulomb torque mu m g <|r|> (mean distance of the
  footprint from the centre of mass, uniform pressure). The two limits act independently (a
  box-shaped limit surface instead of the true rounded one): good enough for quasi-static
  pushing. Defaults: a 3 kg styrofoam triangle on casters, mu = 0.15.
* Obstacles and the workspace walls (1 m thick boxes around the workspace, so nothing
  tunnels out) are static. Non-convex obstacles are split into triangles.
* Each robot is a dynamic disc of the scene's radius (23 kg). Its two driven wheels are one
  kinematic "control" body per robot whose twist is set each step to what the wheels are trying
  to do; a pivot and a gear constraint drag the robot after it with at most the motors' force
  and torque (80 N, 14 N m). So a robot that pushes something too heavy, or a wall, stalls at
  its force limit; the solver's contacts keep it from passing through. Sideways the tyres grip
  besides: a groove constraint along the heading holds the robot's centre on its line of travel
  with up to `tyre_grip_n` (150 N: tyre-floor friction of about 0.8 on a 23 kg robot is 180 N,
  and with the motors pushing at their 80 N the friction circle leaves about 160 N sideways).
  Without it a robot pressing at its motor limit (the final grasp) had no sideways hold left
  and was dragged along the object's edge, 14 mm in one simulated grasp, beyond its
  uncertainty disc. A limp robot's limits drop to rolling friction.
* Fixed step (240 Hz by default); the caller decides how steps map to wall time.

Ground truth (`ground_truth()`, poses) is for tests and loggers only; the robots' firmware sees
nothing but its own wheel travel (`robot_twist`), range rays (`sonar_m`) and contacts
(`bumper_bits`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from plans.scene import Scene, is_convex

GRAVITY_MPS2 = 9.81
SONAR_COUNT = 16
#: Bumper ring modelled as 6 sectors of 60 degrees, sector 0 centred on the front, counter-clockwise.
BUMPER_SECTORS = 6


@dataclass(frozen=True)
class WorldParams:
    """Physical constants of the simulated lab (SI units).

    Robot-object friction is pymunk's product robot_surface_friction * object_surface_friction
    (0.36 by default: a Scout's plastic bumper shell on a styrofoam edge; not measured). It
    decides how much rotation the final grasp can remove: the three grasp normals meet at one
    point P, so a rotation error theta about P is held only at second order, and the closing
    robots (pressing along their nominal normals) rotate the object back only while
    sin(theta) > mu h / rho (h: distance from P to an edge, rho: from P to a robot's centre at
    contact; plus a little for floor friction): about 12 deg at mu 0.36 on the lab triangle,
    5 deg at 0.15. Below that the contacts jam, whatever the closing speed or order
    (benchmarks/grasp.py replays the closing for several products).
    """

    step_s: float = 1.0 / 240.0
    robot_mass_kg: float = 23.0
    drive_force_n: float = 80.0
    drive_torque_nm: float = 14.0
    #: sideways tyre grip (N) beyond the drive constraint's
    tyre_grip_n: float = 150.0
    limp_force_n: float = 10.0
    limp_torque_nm: float = 1.5
    object_mass_kg: float = 3.0
    object_floor_friction: float = 0.15
    robot_surface_friction: float = 0.6
    object_surface_friction: float = 0.6
    wall_surface_friction: float = 0.8
    wall_thickness_m: float = 1.0
    solver_iterations: int = 20
    collision_slop_m: float = 0.0005
    sonar_max_range_m: float = 255 * 0.0254


@dataclass(frozen=True)
class GroundTruth:
    """Where everything really is: object pose (x_m, y_m, theta_rad), each robot's
    (x_m, y_m, heading_rad), at `sim_time_s` seconds of simulated time."""

    sim_time_s: float
    object_pose: tuple[float, float, float]
    robot_poses: tuple[tuple[float, float, float], ...]


def mean_distance_m(vertices: np.ndarray, point: np.ndarray, samples: int = 80) -> float:
    """Mean distance of a polygon's area from `point` (grid quadrature)."""
    poly = ShapelyPolygon(vertices)
    xmin, ymin, xmax, ymax = poly.bounds
    xs = np.linspace(xmin, xmax, samples + 2)[1:-1]
    ys = np.linspace(ymin, ymax, samples + 2)[1:-1]
    gx, gy = np.meshgrid(xs, ys)
    inside = shapely.contains_xy(poly, gx, gy)
    d = np.hypot(gx[inside] - point[0], gy[inside] - point[1])
    return float(d.mean()) if d.size else 0.0


def convex_pieces(vertices: np.ndarray) -> list[np.ndarray]:
    """A simple polygon as convex pieces (itself, or constrained Delaunay triangles)."""
    if is_convex(vertices):
        return [vertices]
    tris = shapely.constrained_delaunay_triangles(ShapelyPolygon(vertices))
    return [np.asarray(t.exterior.coords)[:-1] for t in tris.geoms]


class _Robot:
    def __init__(
        self,
        body: pymunk.Body,
        shape: pymunk.Circle,
        control: pymunk.Body,
        pivot: pymunk.PivotJoint,
        gear: pymunk.GearJoint,
        grip: pymunk.GrooveJoint,
    ):
        self.body, self.shape, self.control = body, shape, control
        self.pivot, self.gear, self.grip = pivot, gear, grip


class World:
    """pymunk space holding the object, obstacles, walls and three (or any number of) robots.

    `robot_poses` are (x_m, y_m, heading_rad); the object starts at `object_pose`
    (default: the scene's start).
    """

    def __init__(
        self, scene: Scene, robot_poses, params: WorldParams = WorldParams(), object_pose=None
    ):
        self.scene = scene
        self.params = params
        self.time_s = 0.0
        space = pymunk.Space()
        space.iterations = params.solver_iterations
        space.collision_slop = params.collision_slop_m
        space.damping = 1.0
        self.space = space
        self._add_walls()
        for obstacle in scene.obstacles:
            for piece in convex_pieces(obstacle.array()):
                shape = pymunk.Poly(space.static_body, [tuple(v) for v in piece])
                shape.friction, shape.elasticity = params.wall_surface_friction, 0.0
                space.add(shape)
        self.object_body = self._add_object(object_pose if object_pose is not None else scene.start)
        self.robots = [self._add_robot(i, pose) for i, pose in enumerate(robot_poses)]

    # ------------------------------------------------------------------------ building

    def _add_walls(self) -> None:
        xmin, ymin, xmax, ymax = self.scene.workspace
        w = self.params.wall_thickness_m
        boxes = [
            (xmin - w, ymin - w, xmin, ymax + w),
            (xmax, ymin - w, xmax + w, ymax + w),
            (xmin - w, ymin - w, xmax + w, ymin),
            (xmin - w, ymax, xmax + w, ymax + w),
        ]
        for x0, y0, x1, y1 in boxes:
            shape = pymunk.Poly(self.space.static_body, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            shape.friction, shape.elasticity = self.params.wall_surface_friction, 0.0
            self.space.add(shape)

    def _add_object(self, pose) -> pymunk.Body:
        p = self.params
        verts = self.scene.object.array()
        body = pymunk.Body()
        body.position = (float(pose[0]), float(pose[1]))
        body.angle = float(pose[2])
        shape = pymunk.Poly(body, [tuple(v) for v in verts])
        shape.mass = p.object_mass_kg
        shape.friction, shape.elasticity = p.object_surface_friction, 0.0
        self.space.add(body, shape)
        cog = np.asarray(tuple(body.center_of_gravity))
        force = p.object_floor_friction * p.object_mass_kg * GRAVITY_MPS2
        torque = force * mean_distance_m(verts, cog)
        pivot = pymunk.PivotJoint(self.space.static_body, body, (0.0, 0.0), tuple(cog))
        gear = pymunk.GearJoint(self.space.static_body, body, 0.0, 1.0)
        for joint, limit in ((pivot, force), (gear, torque)):
            joint.max_bias, joint.max_force = 0.0, limit
        self.space.add(pivot, gear)
        self.object_floor_force_n, self.object_floor_torque_nm = force, torque
        return body

    def _add_robot(self, index: int, pose) -> _Robot:
        p = self.params
        r = self.scene.robot_radius_m
        body = pymunk.Body(p.robot_mass_kg, pymunk.moment_for_circle(p.robot_mass_kg, 0.0, r))
        body.position = (float(pose[0]), float(pose[1]))
        body.angle = float(pose[2]) if len(pose) > 2 else 0.0
        shape = pymunk.Circle(body, r)
        shape.friction, shape.elasticity = p.robot_surface_friction, 0.0
        shape.filter = pymunk.ShapeFilter(group=index + 1)  # so its own sonar does not see it
        control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        control.position = body.position
        control.angle = body.angle
        pivot = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, 0.0))
        gear = pymunk.GearJoint(control, body, 0.0, 1.0)
        # the groove runs along the control body's x axis (the heading): only sideways motion
        # of the robot's centre is resisted; +-1 m is far beyond one step's travel
        grip = pymunk.GrooveJoint(control, body, (-1.0, 0.0), (1.0, 0.0), (0.0, 0.0))
        pivot.max_bias = gear.max_bias = grip.max_bias = 0.0
        pivot.max_force, gear.max_force = p.drive_force_n, p.drive_torque_nm
        grip.max_force = p.tyre_grip_n
        self.space.add(body, shape, control, pivot, gear, grip)
        return _Robot(body, shape, control, pivot, gear, grip)

    # ------------------------------------------------------------------------ stepping

    def drive(self, index: int, v_mps: float, omega_radps: float, limp: bool = False) -> None:
        """Set what robot `index`'s wheels try to do until the next call: move at `v_mps` along
        its heading while turning at `omega_radps`, with the motors' force limits (or, limp,
        only rolling resistance)."""
        rb = self.robots[index]
        th = rb.body.angle
        rb.control.position = rb.body.position
        rb.control.angle = th  # the grip's groove along the heading
        rb.control.velocity = (v_mps * math.cos(th), v_mps * math.sin(th))
        rb.control.angular_velocity = omega_radps
        p = self.params
        rb.pivot.max_force = p.limp_force_n if limp else p.drive_force_n
        rb.gear.max_force = p.limp_torque_nm if limp else p.drive_torque_nm
        rb.grip.max_force = 0.0 if limp else p.tyre_grip_n

    def step(self) -> None:
        self.space.step(self.params.step_s)
        self.time_s += self.params.step_s

    # ----------------------------------------------------------------------- sensing

    def robot_twist(self, index: int) -> tuple[float, float]:
        """(v_mps along the heading, omega_radps) of robot `index`: what its wheels roll with."""
        b = self.robots[index].body
        th = b.angle
        vx, vy = b.velocity
        return vx * math.cos(th) + vy * math.sin(th), b.angular_velocity

    def sonar_m(self, index: int, count: int = SONAR_COUNT) -> list[float]:
        """Ranges from the robot's surface along `count` rays evenly spaced counter-clockwise
        from its heading (one ray per transducer; beam width and specular echoes not modelled).
        `sonar_max_range_m` where nothing is in range."""
        rb = self.robots[index]
        r = self.scene.robot_radius_m
        max_r = self.params.sonar_max_range_m
        cx, cy = rb.body.position
        th = rb.body.angle
        out = []
        for k in range(count):
            a = th + 2.0 * math.pi * k / count
            c, s = math.cos(a), math.sin(a)
            start = (cx + r * c, cy + r * s)
            end = (cx + (r + max_r) * c, cy + (r + max_r) * s)
            hit = self.space.segment_query_first(start, end, 0.0, rb.shape.filter)
            out.append(max_r if hit is None else hit.alpha * max_r)
        return out

    def bumper_bits(self, index: int) -> int:
        """Bumper sectors pressed in the last step: bit k for sector k (60 degrees each, sector 0
        centred on the heading, counter-clockwise)."""
        rb = self.robots[index]
        body = rb.body
        bits = 0
        sector = 2.0 * math.pi / BUMPER_SECTORS

        def visit(arb: pymunk.Arbiter) -> None:
            nonlocal bits
            if arb.total_impulse.length <= 1e-9:
                return
            mine = arb.shapes[0].body is body
            for cp in arb.contact_point_set.points:
                px, py = cp.point_a if mine else cp.point_b
                a = math.atan2(py - body.position.y, px - body.position.x) - body.angle
                bits |= 1 << int(((a + 0.5 * sector) % (2.0 * math.pi)) // sector)

        body.each_arbiter(visit)
        return bits

    def at_rest(self, speed_mps: float = 1e-4, spin_radps: float = 1e-3) -> bool:
        """True when no body moves faster than the given thresholds."""
        for b in [self.object_body] + [rb.body for rb in self.robots]:
            if b.velocity.length > speed_mps or abs(b.angular_velocity) > spin_radps:
                return False
        return True

    # ----------------------------------------------------------------------- truth

    def object_pose(self) -> tuple[float, float, float]:
        b = self.object_body
        return (b.position.x, b.position.y, b.angle)

    def robot_pose(self, index: int) -> tuple[float, float, float]:
        b = self.robots[index].body
        return (b.position.x, b.position.y, b.angle)

    def ground_truth(self) -> GroundTruth:
        return GroundTruth(
            self.time_s,
            self.object_pose(),
            tuple(self.robot_pose(i) for i in range(len(self.robots))),
        )
