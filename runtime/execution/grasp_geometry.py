"""The grasp's geometry for the settle (runtime/execution/grasp_settle.py): the three contacts,
their gaps and the object rotation they reveal, the robots' press arcs and the check that a press
keeps the final step's contact claim.

Free functions on numpy arrays; the settle's derivation (S(theta) = rho_bar (sec(theta) - 1),
the robot turns phi_i = h_i theta / r) is in grasp_settle.py's docstring.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from plans.geometry import inward_normals, to_world
from plans.plan import Plan
from runtime.execution.uncertainty import Belief

#: A robot presses only when its heading points into its edge within this angle (rad).
MAX_PRESS_ANGLE_RAD = math.radians(35.0)
#: The plan's rotation over its last steps (rad) below which it predicts no lag direction.
LAG_MIN_RAD = math.radians(0.5)
LAG_STEPS = 5
#: Directions (count) at which the edge of an uncertainty disc is checked.
DISC_DIRECTIONS = 24


@dataclass(frozen=True)
class GraspGeometry:
    """The final grasp in the world frame (metres): contacts g_i (the robot centres at the
    immobilizing grasp), outward unit normals u_i and unit tangents t_i (u rotated +90 deg) of
    the grasped edges, the normal point P, rho_i = |g_i - P|, h_i = rho_i - r (P to edge i),
    the weights lambda_i (sum lambda_i u_i = 0, sum 1) and the robot radius r."""

    contacts: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    normal_point: np.ndarray
    rho_m: np.ndarray
    edge_distance_m: np.ndarray
    weights: np.ndarray
    robot_radius_m: float

    @property
    def rho_bar_m(self) -> float:
        return float(self.weights @ self.rho_m)


def grasp_geometry(plan: Plan) -> GraspGeometry:
    """The geometry of `plan`'s final grasp at its last step's object pose."""
    pose = plan.steps[-1].object
    m = plan.micads
    inward = inward_normals(plan.scene.object.array())[list(m.edges)]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    u = -(inward @ np.array([[c, s], [-s, c]]))  # rotated into the world, pointing out
    g = to_world(pose, np.asarray(m.contacts, dtype=float))
    p = to_world(pose, np.asarray(m.normal_point, dtype=float))
    rho = np.linalg.norm(g - p, axis=1)
    lam = np.array([abs(_cross(u[(i + 1) % 3], u[(i + 2) % 3])) for i in range(3)])
    r = float(plan.scene.robot_radius_m)
    return GraspGeometry(
        contacts=g,
        normals=u,
        tangents=np.stack([-u[:, 1], u[:, 0]], axis=1),
        normal_point=p,
        rho_m=rho,
        edge_distance_m=rho - r,
        weights=lam / lam.sum(),
        robot_radius_m=r,
    )


def contact_gaps_m(geom: GraspGeometry, positions) -> np.ndarray:
    """How far each robot stands outside its contact along the edge's outward normal (m)."""
    d = np.asarray(positions, dtype=float)[:, :2] - geom.contacts
    return np.einsum("ij,ij->i", d, geom.normals)


def mean_gap_m(geom: GraspGeometry, positions) -> float:
    """S: the lambda-weighted mean gap (m), free of the object's translation at first order."""
    return float(geom.weights @ contact_gaps_m(geom, positions))


def gap_of_rotation_m(geom: GraspGeometry, theta_rad) -> np.ndarray:
    """S(theta) = rho_bar (sec(theta) - 1): the mean gap of an object rotated by theta about P."""
    return geom.rho_bar_m * (1.0 / np.cos(np.asarray(theta_rad, dtype=float)) - 1.0)


def rotation_of_gap_rad(geom: GraspGeometry, mean_gap: float) -> float:
    """|theta| (rad) of a mean gap (the inverse of `gap_of_rotation_m`; 0 for S <= 0)."""
    rb = geom.rho_bar_m
    return math.acos(rb / (rb + max(float(mean_gap), 0.0)))


def fit_rotation(
    geom: GraspGeometry, gaps_m: Sequence[float], turned_rad: Sequence[float]
) -> tuple[float, float, float]:
    """(theta_0 rad, offset c m, rms residual m) of S_k = S(theta_0 + D_k) + c, least squares
    over theta_0 in +-45 deg, from mean gaps S_k measured after the object was turned by D_k in
    all (D_0 = 0). Two points determine theta_0 uniquely (S(theta + D) - S(theta) is monotonic
    in theta for D != 0)."""
    s = np.asarray(gaps_m, dtype=float)
    d = np.asarray(turned_rad, dtype=float)
    if s.size < 2 or s.shape != d.shape:
        raise ValueError("fit_rotation needs two or more (gap, turned) points")

    def cost(th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        model = gap_of_rotation_m(geom, th[:, None] + d[None, :])
        c = np.mean(s[None, :] - model, axis=1)
        return np.sum((s[None, :] - model - c[:, None]) ** 2, axis=1), c

    lim = math.radians(45.0) - float(np.max(np.abs(d)))
    grid = np.linspace(-lim, lim, 1801)
    for _ in range(3):  # refine around the best grid point
        e, c = cost(grid)
        k = int(np.argmin(e))
        step = grid[1] - grid[0]
        best = (float(grid[k]), float(c[k]), float(e[k]))
        grid = np.linspace(grid[k] - step, grid[k] + step, 41)
    return best[0], best[1], math.sqrt(best[2] / s.size)


def robot_turns_rad(geom: GraspGeometry, object_turn_rad: float) -> np.ndarray:
    """The robot turns (rad) that turn the object by `object_turn_rad` about P (no slip):
    phi_i = -h_i * turn / r."""
    return -geom.edge_distance_m * float(object_turn_rad) / geom.robot_radius_m


def object_turn_rad(geom: GraspGeometry, robot_turns) -> float:
    """The object's turn (rad) that robot turns `robot_turns` (rad) make without slipping: the
    mean of -r phi_i / h_i."""
    phi = np.asarray(robot_turns, dtype=float)
    return float(np.mean(-geom.robot_radius_m * phi / geom.edge_distance_m))


def lag_sign(plan: Plan, steps: int = LAG_STEPS) -> int:
    """The sign the object's rotation error is expected to have at the grasp: it lags behind the
    plan's rotation over its last push steps (-1, +1), or 0 when those do not rotate."""
    poses = [s.object for s in plan.steps if s.kind == "push"][-steps:]
    if len(poses) < 2:
        return 0
    turn = sum(math.remainder(b[2] - a[2], 2 * math.pi) for a, b in zip(poses, poses[1:]))
    return 0 if abs(turn) < LAG_MIN_RAD else (-1 if turn > 0 else 1)


def press_arc(x_m: float, y_m: float, heading_rad: float, press_m: float, turn_rad: float, n=9):
    """Points (n, 2) of the arc a press-turn drives when nothing stops it: forward `press_m`
    while turning by `turn_rad` at a steady rate."""
    f = np.linspace(0.0, 1.0, n)
    h = heading_rad + f * turn_rad
    if abs(turn_rad) < 1e-9:
        dx, dy = f * press_m * math.cos(heading_rad), f * press_m * math.sin(heading_rad)
    else:
        k = press_m / turn_rad  # arc radius (signed)
        dx = k * (np.sin(h) - math.sin(heading_rad))
        dy = k * (math.cos(heading_rad) - np.cos(h))
    return np.stack([x_m + dx, y_m + dy], axis=1)


def inward_dropped(geom: GraspGeometry, i: int, points) -> np.ndarray:
    """`points` (n, 2) with their inward part (toward the object, across edge i's contact line)
    removed: the object stops a robot that moves inward, so only the error along the edge and
    outward counts (plans/slack.py's contact claim, runtime/execution/gating.py's grasp)."""
    d = np.asarray(points, dtype=float).reshape(-1, 2) - geom.contacts[i]
    along = d @ geom.tangents[i]
    out = np.maximum(d @ geom.normals[i], 0.0)
    return geom.contacts[i] + along[:, None] * geom.tangents[i] + out[:, None] * geom.normals[i]


def disc_slack_m(
    geom: GraspGeometry, i: int, centre, radius_m: float, slack_at: Callable[[np.ndarray], float]
) -> float:
    """The least slack (m) of an uncertainty disc of robot i (centre, radius) with its inward
    part dropped (`inward_dropped`): >= 0 when every point the robot may truly be at keeps the
    final step's claim (a robot pressing on its edge cannot be inside the object)."""
    a = np.linspace(0.0, 2.0 * math.pi, DISC_DIRECTIONS, endpoint=False)
    edge = np.asarray(centre, dtype=float)[:2] + radius_m * np.stack([np.cos(a), np.sin(a)], 1)
    points = inward_dropped(geom, i, np.vstack([np.asarray(centre, dtype=float)[:2], edge]))
    return float(min(slack_at(q) for q in points))


@dataclass(frozen=True)
class PressCheck:
    """Whether robot `robot` may press-turn by `turn_rad` pushing `press_m` (m): its disc
    (`radius_m`) where it stands and, grown by the model's `growth_m`, at every point of the
    unobstructed press arc must keep the final step's claim: `start_slack_m` and `arc_slack_m`
    are the least slack of those discs (>= 0 needed). `reason` says why not (empty: certified)."""

    robot: int
    turn_rad: float
    press_m: float
    radius_m: float
    growth_m: float
    start_slack_m: float
    arc_slack_m: float
    hard_cap_m: float
    reason: str = ""

    @property
    def ok(self) -> bool:
        return not self.reason


def check_press(
    geom: GraspGeometry,
    i: int,
    belief: Belief,
    turn_rad: float,
    press_m: float,
    *,
    model,
    slack_at: Callable[[np.ndarray], float],
    hard_cap_m: float,
) -> PressCheck:
    """The guarantee for robot i's press-turn from `belief` (see the module docstring).
    `slack_at(q)` is the final step's target slack (m) at a point q (plans/slack.py)."""
    growth = model.step_growth(belief.heading_bound_rad, press_m, abs(turn_rad))[0]
    r = belief.radius_m
    arc = press_arc(belief.x_m, belief.y_m, belief.heading_rad, press_m, turn_rad)
    start = disc_slack_m(geom, i, arc[0], r, slack_at)
    least = min(disc_slack_m(geom, i, q, r + growth, slack_at) for q in arc)
    inward = -geom.normals[i]
    reason = ""
    for h in (belief.heading_rad, belief.heading_rad + turn_rad) if press_m > 0.0 else ():
        off = math.acos(max(-1.0, min(1.0, math.cos(h) * inward[0] + math.sin(h) * inward[1])))
        if off > MAX_PRESS_ANGLE_RAD:
            reason = f"heading {math.degrees(off):.0f} deg off its edge's inward normal"
    if not reason and start < 0.0:
        reason = (
            f"its {1000 * r:.2f} mm disc reaches {-1000 * start:.2f} mm past the contact "
            "claim where it stands"
        )
    elif not reason and least < 0.0:
        reason = (
            f"its disc grown to {1000 * (r + growth):.2f} mm reaches {-1000 * least:.2f} mm "
            "past the contact claim along the press arc"
        )
    elif not reason and r + growth > hard_cap_m:
        reason = f"disc {1000 * (r + growth):.2f} mm past the hard cap {1000 * hard_cap_m:.1f} mm"
    return PressCheck(i, turn_rad, press_m, r, growth, start, least, hard_cap_m, reason)


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def closes_grasp(plan: Plan, k: int) -> bool:
    """True for the steps whose targets are the grasp contacts: the last approach step (to g(0))
    and the final grasp (g(1)). There a robot that stalls pressing on the object has arrived: the
    object is not exactly at its nominal pose, so its contact comes a little early."""
    steps = plan.steps
    if steps[k].kind == "grasp":
        return True
    return steps[k].kind == "approach" and (k + 1 == len(steps) or steps[k + 1].kind != "approach")
