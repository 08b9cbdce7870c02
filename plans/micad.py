"""Maximum independent capture discs (MICaDs), Section II and Appendix I of the paper."""

from __future__ import annotations

import enum
import itertools
from dataclasses import dataclass

import numpy as np

from plans.geometry import grown_edges, inward_normals, positively_span, project_to_line
from plans.homotopy import solve_all
from plans.ics import encloses


class MicadMethod(enum.StrEnum):
    """How an edge triple's MICaDs were found (Appendix I): in a plan file only DOUBLE_CONTACT
    or TRIPLE_CONTACT; a candidate may also be INFEASIBLE, or NOT_COMPUTED (no double-contact
    root, and triple contact skipped because a double-contact triple exists)."""

    DOUBLE_CONTACT = "double-contact"
    TRIPLE_CONTACT = "triple-contact"
    INFEASIBLE = "infeasible"
    NOT_COMPUTED = "not-computed"

    @property
    def found(self) -> bool:
        """Discs were found (what a plan may be made of)."""
        return self in (MicadMethod.DOUBLE_CONTACT, MicadMethod.TRIPLE_CONTACT)


@dataclass(frozen=True)
class Candidate:
    """One edge triple whose inward normals positively span the plane, and its MICaD radius."""

    edges: tuple[int, int, int]
    radius_m: float
    method: MicadMethod


@dataclass(frozen=True)
class Micads:
    """Three MICaDs in the object frame (metres).

    Edge i of the object runs from vertex i to vertex i+1 (CCW). `contacts[i]` is g_i, the point
    where disc i touches grown edge `edges[i]` (the robot centre at the immobilizing grasp);
    `centers[i]` is the disc centre; `normal_point` is (s, t), where the three inward normals at
    the contacts meet.
    """

    edges: tuple[int, int, int]
    radius_m: float
    centers: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    contacts: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    normal_point: tuple[float, float]
    method: MicadMethod
    candidates: tuple[Candidate, ...] = ()


#: A contact may sit this far (as a fraction of the edge) beyond an edge end and still count.
ON_EDGE_TOLERANCE = 1e-9
#: Angles per disc boundary of the enclosure check that caps triple-contact radii.
ENCLOSURE_GRID = 12
#: Bisection rounds of that cap.
ENCLOSURE_ROUNDS = 16


class MicadError(ValueError):
    """No edge triple of the object admits capture discs (e.g. a degenerate polygon)."""


@dataclass(frozen=True)
class EdgeTriple:
    """Three grown edges in the object frame with what the constructions need.

    `lines[i]` is (start, end) of grown edge i; `normals[i]` its inward unit normal; the grown
    object satisfies normals[i] . x >= offsets[i]."""

    edges: tuple[int, int, int]
    lines: np.ndarray  # (3, 2, 2)
    normals: np.ndarray  # (3, 2)
    offsets: np.ndarray  # (3,)


def edge_triple(vertices: np.ndarray, radius_m: float, edges: tuple[int, int, int]) -> EdgeTriple:
    g = grown_edges(vertices, radius_m)[list(edges)]
    n = inward_normals(vertices)[list(edges)]
    return EdgeTriple(
        edges=tuple(edges), lines=g, normals=n, offsets=np.einsum("ij,ij->i", n, g[:, 0])
    )


def capture_distance(tr: EdgeTriple, i: int, j: int) -> float:
    """R_ij of Definition 2: the smaller of d_ij and d_ji, where d_ij is the distance from
    (the line supporting) edge E_i to the endpoint V_j of E_j farthest from it."""

    def d(a: int, b: int) -> float:
        return float(np.max(tr.lines[b] @ tr.normals[a] - tr.offsets[a]))

    return min(d(i, j), d(j, i))


PAIRS = ((0, 1), (1, 2), (2, 0))


def contacts_for(tr: EdgeTriple, normal_point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Feet of the normals through `normal_point` on the three grown edge lines, and their
    parameters along the edges (0..1 means on the segment)."""
    feet, params = [], []
    for k in range(3):
        foot, u = project_to_line(normal_point, tr.lines[k, 0], tr.lines[k, 1])
        feet.append(foot)
        params.append(u)
    return np.array(feet), np.array(params)


def on_edges(params: np.ndarray) -> bool:
    return bool(np.all((params >= -ON_EDGE_TOLERANCE) & (params <= 1 + ON_EDGE_TOLERANCE)))


def immobilizing(tr: EdgeTriple, normal_point: np.ndarray) -> bool:
    """Whether the grasp at the feet of the normals through `normal_point` immobilizes the object:
    every foot lies on its edge segment and the point lies strictly inside all three edge
    half-planes. (With the point outside an edge line, rotating about it moves that edge away
    from its robot, and the object slips out to second order.)"""
    _, params = contacts_for(tr, normal_point)
    return on_edges(params) and bool(np.all(tr.normals @ normal_point - tr.offsets > 0))


def double_contact_equations(tr: EdgeTriple):
    """Appendix I, Lemmas 3-4: |u_i - u_j| = R_ij - 2r for the three pairs, in x = (s, t, r).

    With a_i = n_i . (s, t) - b_i + r (signed distance from the normal point to the disc centre
    along the inward normal), centre u_i = (s, t) - a_i n_i, and the law of cosines gives
    a_i^2 + a_j^2 - 2 a_i a_j cos(alpha_i - alpha_j) = (R_ij - 2r)^2: three quadratics."""
    n, b = tr.normals, tr.offsets
    R = np.array([capture_distance(tr, i, j) for i, j in PAIRS])
    grad_a = np.hstack([n, np.ones((3, 1))])  # d a_i / d(s, t, r)
    I, J = np.array(PAIRS).T
    d_dvec = np.einsum("kp,kq->kpq", n[J], grad_a[J]) - np.einsum("kp,kq->kpq", n[I], grad_a[I])

    n_i, n_j = n[I], n[J]

    def system(x):  # the three quadratics and their Jacobian, batched over x (m, 3)
        a = x[:, :2] @ n.T - b + x[:, 2:3]
        dv = a[:, J, None] * n_j - a[:, I, None] * n_i  # (m, 3 pairs, 2): u_i - u_j
        gap = R - 2 * x[:, 2:3]  # (m, 3): R_ij - 2 r
        jac = 2 * np.einsum("mkp,kpq->mkq", dv, d_dvec)
        jac[:, :, 2] += 4 * gap
        return np.einsum("mkp,mkp->mk", dv, dv) - gap**2, jac

    return system, R


@dataclass(frozen=True)
class DiscSolution:
    radius_m: float
    normal_point: np.ndarray  # (2,)
    contacts: np.ndarray  # (3, 2)
    centers: np.ndarray  # (3, 2)


def double_contact(tr: EdgeTriple, scale_m: float = 1.0) -> list[DiscSolution]:
    """Every feasible double-contact solution (Sec. II-A.1), largest radius first.

    All complex roots come from total-degree homotopy (8 paths); a root is feasible when real,
    r > 0, R_ij - 2r >= 0 for each pair, and the grasp at the contacts is `immobilizing`."""
    system, R = double_contact_equations(tr)
    out = []
    for x in solve_all(system, (2, 2, 2), scale=scale_m):
        if np.max(np.abs(x.imag)) > 1e-8 * max(1.0, np.max(np.abs(x.real))):
            continue
        s, t, r = x.real
        if r <= 0 or np.any(R - 2 * r < -1e-12):
            continue
        P = np.array([s, t])
        if not immobilizing(tr, P):
            continue
        feet, _ = contacts_for(tr, P)
        out.append(DiscSolution(float(r), P, feet, feet - r * tr.normals))
    return sorted(out, key=lambda d: -d.radius_m)


def triple_contact_delta(tr: EdgeTriple, grasp: np.ndarray, samples: int = 256) -> float:
    """Equation (1): the smallest delta > 0 at which pulling every robot pair delta further apart
    than at the immobilizing grasp `grasp` (3, 2) reaches a triple-contact critical configuration.

    For every ordered pair (E_i, E_j): robot i sits at the end V_i of E_i farthest from E_j, and
    robots j and k lie on their edges with |q_i - q_j| = d_ij + delta, |q_i - q_k| = d_ik + delta
    (each a circle-line intersection, two branches each); the remaining equation
    |q_j - q_k| = d_jk + delta is a scalar function of delta on each of the four branches. Its
    first sign change on a grid is refined by bisection. Returns inf when no pair has a root."""
    d0 = np.linalg.norm(grasp[:, None, :] - grasp[None, :, :], axis=2)
    best = np.inf
    for i, j in itertools.permutations(range(3), 2):
        k = 3 - i - j
        vi = tr.lines[i][int(np.argmax(tr.lines[i] @ tr.normals[j]))]
        reach = max(np.max(np.linalg.norm(tr.lines[m] - vi, axis=1)) for m in (j, k))
        hi = reach - min(d0[i, j], d0[i, k])  # beyond this neither robot can stay on its edge
        if hi <= 0:
            continue

        def g(delta: np.ndarray, vi=vi, i=i, j=j, k=k) -> np.ndarray:
            """Residual on the 4 branches, shape (4, len(delta)); nan where undefined."""
            qj = _on_circle(vi, d0[i, j] + delta, tr.lines[j])  # (2, m, 2)
            qk = _on_circle(vi, d0[i, k] + delta, tr.lines[k])
            dist = np.linalg.norm(qj[:, None] - qk[None, :], axis=3).reshape(4, -1)
            return dist - d0[j, k] - delta

        grid = np.linspace(hi / samples, hi, samples)
        vals = g(grid)
        for branch in range(4):
            v = vals[branch]
            flips = np.nonzero((v[:-1] * v[1:] <= 0) & np.isfinite(v[:-1]) & np.isfinite(v[1:]))[0]
            if len(flips) == 0 or grid[flips[0]] >= best:
                continue
            lo, up = grid[flips[0]], grid[flips[0] + 1]
            sign_lo = np.sign(v[flips[0]])
            for _ in range(50):
                mid = 0.5 * (lo + up)
                vm = g(np.array([mid]))[branch, 0]
                if np.isnan(vm) or np.sign(vm) != sign_lo:
                    up = mid
                else:
                    lo = mid
            best = min(best, up)
    return float(best)


def _on_circle(center: np.ndarray, dist: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Both points of segment `seg` at distance `dist` (m,) from `center`: (2, m, 2), nan where
    the circle misses the segment."""
    start, end = seg
    d = end - start
    w = start - center
    a, b, c = d @ d, 2 * d @ w, w @ w - dist * dist
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore"):
        sq = np.sqrt(disc)
    u = np.stack([(-b - sq) / (2 * a), (-b + sq) / (2 * a)])  # (2, m)
    u = np.where((u >= -ON_EDGE_TOLERANCE) & (u <= 1 + ON_EDGE_TOLERANCE), u, np.nan)
    return start + u[..., None] * d


def enclosure_capped_radius(
    tr: EdgeTriple,
    vertices: np.ndarray,
    radius_m: float,
    grasp: np.ndarray,
    r_max: float,
    *,
    grid: int = ENCLOSURE_GRID,
    rounds: int = ENCLOSURE_ROUNDS,
) -> float:
    """The largest radius <= r_max for which every configuration of a grid on the three disc
    boundaries (grid^3 configurations, offset so the grid hits no symmetry line)
    satisfies the enclosure condition (the closed-form ICS, plans/ics.py): bisection.

    Equation 1 bounds only a uniform spreading of the robots; the enclosure check catches the
    critical configurations it misses. It is a dense check, not a proof: the tests judge the
    result with the brute-force capture judge."""
    k = np.arange(grid) * 2 * np.pi / grid
    ang = np.array(np.meshgrid(k + 0.1234, k + 0.4321, k + 0.2468, indexing="ij")).reshape(3, -1).T
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=-1)  # (m, 3, 2)

    def ok(r: float) -> bool:
        centers = grasp - r * tr.normals
        return bool(np.all(encloses(vertices, radius_m, tr.edges, centers[None] + r * ring, 0.0)))

    if r_max <= 0 or ok(r_max):
        return max(r_max, 0.0)
    lo, hi = 0.0, r_max
    for _ in range(rounds):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def triple_contact(
    tr: EdgeTriple, vertices: np.ndarray, radius_m: float, grid: int = 14
) -> DiscSolution | None:
    """Triple-contact MICaDs (Sec. II-A.2), the fallback when no double-contact root is feasible.

    The immobilizing grasp q0 is the set of feet of the normals through a normal point P (the
    three contacts on their edge segments), so delta depends on P alone. We choose P to make
    the final (capped) radius as large as we can: it is evaluated on a grid over the region where all three
    feet lie on their segments (the triangle bounded by the three edge lines, clipped to the
    feasible strips), and the best grid points are refined by Nelder-Mead. The discs have radius
    delta / 4 and touch the edges at q0, so no robot pair can separate by more than delta; the
    radius is further capped so that no disc reaches past the ends of its straight edge, and so
    that dense configurations on the disc boundaries satisfy the enclosure condition
    (`enclosure_capped_radius`): equation 1 alone lets the object escape on some polygons."""
    corners = _edge_line_triangle(tr)
    if corners is None:
        return None
    lo, hi = corners.min(axis=0), corners.max(axis=0)

    lengths = np.linalg.norm(tr.lines[:, 1] - tr.lines[:, 0], axis=1)

    def radius_at(
        P: np.ndarray, samples: int = 128, cap_grid: int = 8, cap_rounds: int = 10
    ) -> float:
        if not immobilizing(tr, P):
            return 0.0
        feet, params = contacts_for(tr, P)
        d = triple_contact_delta(tr, feet, samples=samples)
        if not np.isfinite(d):
            return 0.0
        # a disc touching at c_i must not reach past the ends of its straight edge, where the
        # grown boundary turns into a corner arc that the construction does not account for
        end_room = float(np.min(np.minimum(params, 1 - params) * lengths))
        r = max(0.0, min(d / 4, end_room))
        return enclosure_capped_radius(
            tr, vertices, radius_m, feet, r, grid=cap_grid, rounds=cap_rounds
        )

    xs = np.linspace(lo[0], hi[0], grid)
    ys = np.linspace(lo[1], hi[1], grid)
    scored = sorted(((radius_at(np.array([x, y])), x, y) for x in xs for y in ys), reverse=True)
    best_val, best_p = 0.0, None
    for val, x, y in scored[:3]:
        if val <= 0:
            break
        from scipy.optimize import minimize  # here: scipy costs 0.35 s to import, plans seldom

        res = minimize(
            lambda p: -radius_at(p),
            np.array([x, y]),
            method="Nelder-Mead",
            options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 80},
        )
        if -res.fun > best_val:
            best_val, best_p = float(-res.fun), res.x
    if best_p is None:
        return None
    r = radius_at(
        best_p, samples=512, cap_grid=ENCLOSURE_GRID, cap_rounds=ENCLOSURE_ROUNDS
    )  # full resolution
    feet, _ = contacts_for(tr, best_p)
    if r <= 0:
        return None
    return DiscSolution(float(r), np.asarray(best_p), feet, feet - r * tr.normals)


def _edge_line_triangle(tr: EdgeTriple) -> np.ndarray | None:
    """Corners of the triangle bounded by the three grown edge lines (where the normal point of
    an immobilizing grasp lies), or None when lines are parallel."""
    pts = []
    for i, j in PAIRS:
        A = np.array([tr.normals[i], tr.normals[j]])
        if abs(np.linalg.det(A)) < 1e-12:
            return None
        pts.append(np.linalg.solve(A, [tr.offsets[i], tr.offsets[j]]))
    return np.array(pts)


def spanning_triples(vertices: np.ndarray) -> list[tuple[int, int, int]]:
    """Every edge triple i < j < k whose inward normals positively span the plane."""
    n = inward_normals(vertices)
    return [
        tri for tri in itertools.combinations(range(len(n)), 3) if positively_span(n[list(tri)])
    ]


def compute_micads(vertices, radius_m: float) -> Micads:
    """The MICaDs of a convex CCW polygon for point robots on the object grown by `radius_m`.

    Every positively spanning edge triple is tried and reported as a candidate. The winner is
    the largest double-contact radius: that construction is proven by Lemmas 2-4. Triple-contact
    discs (equation 1) are computed only when no triple has a feasible double-contact solution
    (their candidates are then reported too; otherwise triples without a double-contact root
    are listed with method `MicadMethod.NOT_COMPUTED`). Triple-contact radii are capped by a dense
    enclosure check (equation 1 alone does not cage every object; docs/micads.md), which is not
    a proof, so double contact is preferred; plans are certified step by step in any case."""
    v = np.asarray(vertices, dtype=float)
    triples = [edge_triple(v, radius_m, tri) for tri in spanning_triples(v)]
    scale = float(np.max(np.abs(v))) + 2 * radius_m
    double = {tr.edges: double_contact(tr, scale_m=scale) for tr in triples}
    results: dict[tuple[int, int, int], tuple[DiscSolution | None, str]] = {
        e: (sols[0], MicadMethod.DOUBLE_CONTACT) for e, sols in double.items() if sols
    }
    for tr in triples:
        if tr.edges in results:
            continue
        if any(double.values()):
            results[tr.edges] = (None, MicadMethod.NOT_COMPUTED)
        else:
            sol = triple_contact(tr, v, radius_m)
            results[tr.edges] = (
                sol,
                MicadMethod.TRIPLE_CONTACT if sol is not None else MicadMethod.INFEASIBLE,
            )
    found = [(sol, method, e) for e, (sol, method) in results.items() if sol is not None]
    if not found:
        raise MicadError("no edge triple of the object admits capture discs")
    sol, method, tri = max(found, key=lambda f: f[0].radius_m)
    candidates = tuple(
        Candidate(
            tr.edges,
            results[tr.edges][0].radius_m if results[tr.edges][0] else 0.0,
            results[tr.edges][1],
        )
        for tr in triples
    )
    as_pairs = lambda a: tuple((float(x), float(y)) for x, y in a)  # noqa: E731
    return Micads(
        edges=tri,
        radius_m=sol.radius_m,
        centers=as_pairs(sol.centers),
        contacts=as_pairs(sol.contacts),
        normal_point=(float(sol.normal_point[0]), float(sol.normal_point[1])),
        method=method,
        candidates=candidates,
    )


def scene_micads(scene) -> Micads:
    """MICaDs of a scene's object and robot radius."""
    return compute_micads(scene.object.array(), scene.robot_radius_m)
