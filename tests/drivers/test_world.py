"""The pymunk world: pushing, stalling, floor friction, sensors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from shapely.geometry import Point
from shapely.geometry import Polygon as ShapelyPolygon

from drivers.sim.fleet import default_robot_starts
from drivers.sim.world import GRAVITY_MPS2, World, WorldParams, convex_pieces
from plans.geometry import to_world
from plans.scene import Polygon, Scene

TRIANGLE = ((-0.5, -0.288675), (0.5, -0.288675), (0.0, 0.57735))


def open_floor(**overrides) -> Scene:
    fields = dict(
        name="floor",
        robot_radius_m=0.2,
        object=Polygon("triangle", TRIANGLE),
        workspace=(0.0, 0.0, 8.0, 6.0),
        obstacles=(),
        start=(4.0, 3.0, 0.0),
        goal=(6.0, 3.0, 0.0),
    )
    fields.update(overrides)
    return Scene(**fields)


def object_shape(world: World) -> ShapelyPolygon:
    return ShapelyPolygon(to_world(world.object_pose(), np.asarray(TRIANGLE)))


#: The triangle turned so that its edge 0 faces -x (at x = 4 - 0.2887), apex pointing +x.
FACING_PLUS_X = (4.0, 3.0, -math.pi / 2)
#: Three robots just behind that edge, heading +x.
PUSHERS = [(3.5, 2.6, 0.0), (3.5, 3.0, 0.0), (3.5, 3.4, 0.0)]


def test_three_robots_push_the_object_forward_without_entering_it():
    scene = open_floor(start=FACING_PLUS_X)
    world = World(scene, PUSHERS)
    x0 = world.object_pose()[0]
    deepest = 0.0
    for _ in range(int(3.0 / world.params.step_s)):
        for i in range(3):
            world.drive(i, 0.3, 0.0)
        world.step()
        shape = object_shape(world)
        for i in range(3):
            x, y, _ = world.robot_pose(i)
            deepest = max(deepest, scene.robot_radius_m - shape.exterior.distance(Point(x, y)))
    assert world.object_pose()[0] - x0 > 0.8  # the robots drove 0.9 m minus a 1 cm gap
    assert deepest < 0.003  # contacts never overlap by more than 3 mm


def test_robots_stall_against_a_wall_instead_of_tunnelling():
    scene = open_floor()
    world = World(scene, [(0.5, 1.0, math.pi), (0.5, 3.0, math.pi), (0.5, 5.0, math.pi)])
    for _ in range(int(3.0 / world.params.step_s)):
        for i in range(3):
            world.drive(i, 1.0, 0.0)  # full hardware speed into the x = 0 wall
        world.step()
        # at most one step's travel (4 mm at 1 m/s) of overlap on impact, then held off the wall
        assert all(world.robot_pose(i)[0] > scene.robot_radius_m - 0.005 for i in range(3))
    assert all(world.robot_pose(i)[0] > scene.robot_radius_m - 0.001 for i in range(3))
    assert all(abs(world.robot_twist(i)[0]) < 0.01 for i in range(3))  # stalled, not creeping


def sideways_drift_m(params: WorldParams, shove_n: float, limp: bool = False) -> float:
    """How far a robot driving ahead at 0.2 m/s is pushed off its line (m) by `shove_n` to its
    left for one second."""
    world = World(open_floor(), [(2.0, 1.0, 0.0), (7.0, 5.0, 0.0), (7.0, 1.0, 0.0)], params)
    for _ in range(int(1.0 / params.step_s)):
        world.drive(0, 0.2, 0.0, limp=limp)
        world.robots[0].body.apply_force_at_local_point((0.0, shove_n))
        world.step()
    return world.robot_pose(0)[1] - 1.0


def test_tyres_hold_a_robot_on_its_line_against_a_shove_below_drive_plus_grip():
    params = WorldParams()
    held = params.drive_force_n + params.tyre_grip_n
    assert abs(sideways_drift_m(params, 0.8 * held)) < 0.002
    # beyond the grip it slides, and without the grip the drive alone cannot hold it
    assert sideways_drift_m(params, 1.2 * held) > 0.05
    assert sideways_drift_m(dataclasses.replace(params, tyre_grip_n=0.0), 0.8 * held) > 0.05
    assert sideways_drift_m(params, 0.8 * held, limp=True) > 0.05


def test_too_heavy_an_object_stalls_three_robots():
    world = World(open_floor(start=FACING_PLUS_X), PUSHERS, WorldParams(object_mass_kg=500.0))
    start = world.object_pose()
    for _ in range(int(1.0 / world.params.step_s)):
        for i in range(3):
            world.drive(i, 0.5, 0.0)
        world.step()
    assert all(abs(world.robot_twist(i)[0]) < 0.01 for i in range(3))
    # 3 x 80 N of drive against 0.15 * 500 kg * g of floor friction
    assert math.dist(start[:2], world.object_pose()[:2]) < 0.01


def test_a_sliding_object_stops_after_the_coulomb_distance():
    params = WorldParams()
    world = World(open_floor(), [(1.0, 1.0, 0.0), (1.0, 2.0, 0.0), (1.0, 5.0, 0.0)], params)
    v0 = 1.0
    world.object_body.velocity = (v0, 0.0)
    x0 = world.object_pose()[0]
    for _ in range(int(1.5 / params.step_s)):
        world.step()
    expected = v0**2 / (2 * params.object_floor_friction * GRAVITY_MPS2)
    assert world.object_pose()[0] - x0 == pytest.approx(expected, rel=0.05)
    assert world.at_rest()


def test_an_untouched_object_stays_put():
    world = World(open_floor(), [(1.0, 1.0, 0.0), (1.0, 2.0, 0.0), (1.0, 5.0, 0.0)])
    start = world.object_pose()
    for _ in range(240):
        world.step()
    assert world.object_pose() == pytest.approx(start, abs=1e-9)


def test_sonar_ranges_are_measured_from_the_robot_surface():
    world = World(open_floor(), [(1.0, 1.5, math.pi), (7.0, 5.0, 0.0), (7.0, 1.0, 0.0)])
    ranges = world.sonar_m(0)
    assert ranges[0] == pytest.approx(1.0 - 0.2, abs=1e-6)  # the x = 0 wall, straight ahead
    assert ranges[4] == pytest.approx(1.5 - 0.2, abs=1e-6)  # 90 degrees left of pi: the y = 0 wall
    assert ranges[8] == pytest.approx(world.params.sonar_max_range_m)  # behind: nothing in range


def test_a_bumper_presses_only_in_the_sector_that_touches():
    world = World(open_floor(), [(0.5, 3.0, math.pi), (7.0, 5.0, 0.0), (7.0, 1.0, 0.0)])
    for _ in range(480):
        world.drive(0, 0.5, 0.0)
        world.step()
    assert world.bumper_bits(0) == 0b000001
    assert world.bumper_bits(1) == 0


def test_non_convex_obstacles_are_split_into_convex_pieces_of_the_same_area():
    ell = np.array([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)], dtype=float)
    pieces = convex_pieces(ell)
    assert len(pieces) > 1
    assert sum(ShapelyPolygon(p).area for p in pieces) == pytest.approx(3.0)
    world = World(
        open_floor(
            obstacles=(Polygon("ell", tuple(map(tuple, ell + 3.0))),), start=(1.5, 1.5, 0.0)
        ),
        [(5.5, 4.5, math.pi), (7.0, 1.0, 0.0), (7.0, 5.5, 0.0)],
    )
    for _ in range(960):  # drive into the notch's inner corner
        world.drive(0, 0.5, 0.0)
        world.step()
    x, y, _ = world.robot_pose(0)
    assert ShapelyPolygon(ell + 3.0).distance(Point(x, y)) > 0.2 - 0.002


def test_default_robot_starts_touch_the_object_at_its_micad_contacts():
    scene = open_floor()
    starts = default_robot_starts(scene)
    shape = ShapelyPolygon(to_world(scene.start, np.asarray(TRIANGLE)))
    assert len(starts) == 3
    for p in starts:
        assert shape.exterior.distance(Point(p)) == pytest.approx(scene.robot_radius_m, abs=1e-6)
    with_starts = dataclasses.replace(scene, robots_start=((1.0, 1.0), (2.0, 1.0), (1.0, 2.0)))
    assert default_robot_starts(with_starts) == [(1.0, 1.0), (2.0, 1.0), (1.0, 2.0)]
