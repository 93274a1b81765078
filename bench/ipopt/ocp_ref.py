#!/usr/bin/env python3
"""Independent CasADi/IPOPT reference solve of the planner's minimum-time OCP.

The problem is the one `slave::planner::ocp` solves (paper eq. 19), transcribed here on its own:

* states s = (x, y, theta, v, phi), controls u = (a, omega), kinematic bicycle (eq. 15):
  x' = v cos(theta), y' = v sin(theta), theta' = v tan(phi) / L, v' = a, phi' = omega;
* N intervals of one free uniform step h = t_f / N, multiple shooting, one RK4 step per interval
  with the control held over it (zero-order hold); `--integrator euler` for forward Euler;
* start and goal states fixed. The first interval's control is the start's (a, omega), as in our
  transcription (`slave::planner::ocp` without free boundary steps); `--free-start-control`
  leaves it free. The goal's control is free. The goal heading is the representative
  theta_goal + 2 pi k nearest to the initial guess's heading before the goal (each guess picks
  its branch);
* Table 1 bounds on v, phi, a, omega from the scenario's [vehicle] table;
* objective t_f + w h sum_k (a_k^2 + omega_k^2), w = 1e-3 as our OCP's default regularisation
  (`--weight 0`: pure minimum time; it moves t_f by about 1e-5 relative);
* obstacles: the double-circle footprint of eq. 16 with centres and radius exactly as
  `shared/src/vehicle.rs` (offsets (3L+3N-M)/4 and (L+N-3M)/4 ahead of the rear axle,
  R = 1/2 sqrt(((N+L+M)/2)^2 + W^2)). The exact distance from each disk centre p to each convex
  obstacle polygon P = {z : A z <= b} (unit outward edge normals A) is at least R at every node
  k = 1..N-1. Smooth formulation by duality: dist(p, P) = max (A p - b) . lam over lam >= 0 with
  |A^T lam| <= 1, so dist(p, P) >= R exactly when some multiplier vector lam (auxiliary variables,
  one per edge, per node, disk and obstacle) satisfies
      lam >= 0,   |A^T lam|^2 <= 1,   (A p - b) . lam >= R.
  Nodes 0 and N are fixed data: their clearance is reported (`start_clearance_m`,
  `goal_clearance_m`: distance minus R, negative when a disk overlaps an obstacle), not
  constrained. The disk centres stay R inside the map bounds. No corridor, no clearance margin.

Three initial guesses; the smallest t_f of the successful solves wins (within 1e-6 relative, the
solve with fewer iterations):

* `line`: the rear axle on the straight line start -> goal, heading interpolated to the nearest
  goal branch, speed distance / t_f with t_f = distance / (v_max / 2);
* `path`: the shortest path of the footprint's centre (midway between the disk centres) around
  the obstacles grown by R (visibility graph), heading along it, driving forward with the speed
  profile min(0.7 v_max, sqrt(v0^2 + 1.4 a_max s), sqrt(v1^2 + 1.4 a_max (S - s)));
* `path-headed`: as `path`, but the path leaves along the start heading and arrives along the goal
  heading (a lead-out and a lead-in of one minimum turning radius L / tan(phi_max)).

Output: one JSON line per solve on stdout (each guess, then `"guess": "best"`): t_f, IPOPT
status, iterations, wall and CPU time of the solver call in ms (the NLP is built once, before,
and its construction time is `build_ms`), the solution's smallest exact disk clearance over the
free nodes (`min_node_clearance_m`, recomputed from the states, not from the multipliers), and
with `--repeat K` the K warm repetitions of the best guess's solve (same initial guess, solver
already built) with their p50 / p99. A start or goal pose that overlaps an obstacle is refused
(one `"best"` line with `"success": false` saying so).

Modes: `connector` (N = 50, (0,0,0,v=2) -> (12,3,0.4,v=2)), `case --case 1|2|3 [--repaired]`
(the paper's cases, N = 100, all obstacles known; `--repaired` moves the published poses that
overlap an obstacle as listed in REPAIRED), `scene FILE [--case ID]` (any scenario TOML in the
`scenarios/paper.toml` format, start -> goal of the first or the given case).
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "scenarios" / "paper.toml"

# Published start / goal poses whose disks overlap an obstacle, moved out by the smallest
# translation (case 3's middle goal 2 also moves, to (13.8586, 0.0673, 1.9458); the modes here
# plan start -> goal only).
REPAIRED: dict[int, dict[str, tuple[float, float, float]]] = {
    2: {"start": (16.0579, -11.7590, 2.9184)},
    3: {"goal": (10.6432, 3.9093, 2.8205)},
}


@dataclass(frozen=True)
class Vehicle:
    """Table 1 geometry and limits, with the double-circle model of `shared/src/vehicle.rs`."""

    wheelbase_m: float = 2.8
    front_overhang_m: float = 0.96
    rear_overhang_m: float = 0.929
    width_m: float = 1.942
    v_max_mps: float = 3.0
    a_max_mps2: float = 2.0
    phi_max_rad: float = 0.85
    omega_max_radps: float = 0.7

    @property
    def length_m(self) -> float:
        return self.front_overhang_m + self.wheelbase_m + self.rear_overhang_m

    @property
    def front_disk_offset_m(self) -> float:
        return (3 * self.wheelbase_m + 3 * self.front_overhang_m - self.rear_overhang_m) / 4

    @property
    def rear_disk_offset_m(self) -> float:
        return (self.wheelbase_m + self.front_overhang_m - 3 * self.rear_overhang_m) / 4

    @property
    def disk_radius_m(self) -> float:
        return 0.5 * math.hypot(self.length_m / 2, self.width_m)

    @property
    def centre_offset_m(self) -> float:
        return (self.front_disk_offset_m + self.rear_disk_offset_m) / 2


@dataclass
class Problem:
    """One OCP instance: full boundary states (x, y, theta, v, phi, a, omega), obstacles, bounds."""

    name: str
    vehicle: Vehicle
    start: list[float]
    goal: list[float]
    n_intervals: int
    obstacles: list[np.ndarray] = field(default_factory=list)
    bounds: tuple[float, float, float, float] = (-25.0, 25.0, -25.0, 25.0)
    hold_start_control: bool = True
    integrator: str = "rk4"


# ---------------------------------------------------------------------------- scenario files


def wrap_to_pi(a: float) -> float:
    """Wraps an angle to (-pi, pi], as `shared::angle::wrap_to_pi`."""
    w = math.remainder(a, 2 * math.pi)
    return math.pi if w == -math.pi else w


def polygon(xs: list[float], ys: list[float]) -> np.ndarray:
    """A convex polygon as an (m, 2) array, counter-clockwise, without the closing vertex."""
    pts = np.column_stack([xs, ys]).astype(float)
    if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    area = 0.5 * np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1])
    return pts if area > 0 else pts[::-1].copy()


def load_scene(path: Path, case_id: int | None, repaired: bool, n_intervals: int) -> Problem:
    """Reads a scenario TOML; returns the start -> goal problem of one case (default: the first)."""
    with open(path, "rb") as f:
        doc = tomllib.load(f)
    vehicle = Vehicle(**doc.get("vehicle", {}))
    b = doc.get("bounds", {})
    bounds = tuple(
        b.get(k, d)
        for k, d in (("x_min", -25.0), ("x_max", 25.0), ("y_min", -25.0), ("y_max", 25.0))
    )
    cases = doc.get("case", [])
    if not cases:
        raise SystemExit(f"{path}: no [[case]]")
    case = cases[0] if case_id is None else next((c for c in cases if c["id"] == case_id), None)
    if case is None:
        raise SystemExit(f"{path}: no case with id {case_id}")
    start = (case["start"]["x"], case["start"]["y"], case["start"]["theta"])
    goal = (case["goal"]["x"], case["goal"]["y"], case["goal"]["theta"])
    if repaired:
        fix = REPAIRED.get(case["id"], {})
        start = fix.get("start", start)
        goal = fix.get("goal", goal)
    rest = [0.0, 0.0, 0.0, 0.0]  # v, phi, a, omega
    return Problem(
        name=f"{path.name} case {case['id']}{' repaired' if repaired else ''}",
        vehicle=vehicle,
        start=[start[0], start[1], wrap_to_pi(start[2]), *rest],
        goal=[goal[0], goal[1], wrap_to_pi(goal[2]), *rest],
        n_intervals=n_intervals,
        obstacles=[polygon(o["x"], o["y"]) for o in case.get("obstacles", [])],
        bounds=bounds,
    )


def connector_problem() -> Problem:
    """The connector of the OCP tests and the `bench` row: (0,0,0,v=2) -> (12,3,0.4,v=2), N = 50."""
    with open(PAPER, "rb") as f:
        vehicle = Vehicle(**tomllib.load(f).get("vehicle", {}))
    return Problem(
        name="connector N=50",
        vehicle=vehicle,
        start=[0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0],
        goal=[12.0, 3.0, 0.4, 2.0, 0.0, 0.0, 0.0],
        n_intervals=50,
    )


# ---------------------------------------------------------------------------- geometry


def disk_centres(veh: Vehicle, x: float, y: float, th: float) -> list[np.ndarray]:
    c, s = math.cos(th), math.sin(th)
    return [
        np.array([x + d * c, y + d * s]) for d in (veh.front_disk_offset_m, veh.rear_disk_offset_m)
    ]


def polygon_halfspaces(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward edge normals A (m, 2) and offsets b of a CCW polygon: P = {z : A z <= b}."""
    e = np.roll(poly, -1, axis=0) - poly
    A = np.column_stack([e[:, 1], -e[:, 0]]) / np.linalg.norm(e, axis=1)[:, None]
    return A, np.einsum("ij,ij->i", A, poly)


def inside(p: np.ndarray, poly: np.ndarray) -> bool:
    A, b = polygon_halfspaces(poly)
    return bool(np.all(A @ p <= b))


def point_polygon_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Exact distance from a point to a convex CCW polygon (0 inside)."""
    if inside(p, poly):
        return 0.0
    edges = np.roll(poly, -1, axis=0) - poly
    best = math.inf
    for a, e in zip(poly, edges):
        t = min(1.0, max(0.0, float(np.dot(p - a, e) / np.dot(e, e))))
        best = min(best, float(np.linalg.norm(p - (a + t * e))))
    return best


def pose_clearance(problem: Problem, pose: list[float]) -> float:
    """Smallest (disk-centre distance - R) over both disks and every obstacle; inf without any."""
    veh = problem.vehicle
    return min(
        (
            point_polygon_distance(p, o) - veh.disk_radius_m
            for p in disk_centres(veh, *pose[:3])
            for o in problem.obstacles
        ),
        default=math.inf,
    )


def grown(poly: np.ndarray, r: float) -> np.ndarray:
    """The polygon offset outwards by r (mitred corners), a superset of the Minkowski sum."""
    out = []
    m = len(poly)
    for i in range(m):
        prev, cur, nxt = poly[i - 1], poly[i], poly[(i + 1) % m]
        n1 = np.array([cur[1] - prev[1], prev[0] - cur[0]])
        n2 = np.array([nxt[1] - cur[1], cur[0] - nxt[0]])
        n1, n2 = n1 / np.linalg.norm(n1), n2 / np.linalg.norm(n2)
        out.append(cur + r * (n1 + n2) / (1 + float(np.dot(n1, n2))))
    return np.array(out)


def segment_hits(a: np.ndarray, b: np.ndarray, poly: np.ndarray) -> bool:
    """True when the segment a-b enters the interior of the convex polygon (separating axes)."""
    axes = [np.array([e[1], -e[0]]) for e in np.roll(poly, -1, axis=0) - poly]
    d = b - a
    if np.linalg.norm(d) > 0:
        axes.append(np.array([-d[1], d[0]]))
    for ax in axes:
        p = poly @ ax
        s0, s1 = sorted((float(a @ ax), float(b @ ax)))
        if s1 <= p.min() + 1e-9 or s0 >= p.max() - 1e-9:
            return False
    return True


def shortest_path(
    a: np.ndarray, b: np.ndarray, polys: list[np.ndarray], r: float
) -> list[np.ndarray]:
    """Shortest polyline a -> b around the polygons grown by r (visibility graph over the vertices
    of the polygons grown by 1.05 r, Dijkstra). A polygon that already contains a (b) does not
    block the segments from a (to b). No path: the straight segment."""
    blockers = [grown(p, r) for p in polys]
    nodes = [a, b] + [v for p in polys for v in grown(p, 1.05 * r)]
    contains = [{k for k, g in enumerate(blockers) if inside(q, g)} for q in (a, b)]

    def visible(i: int, j: int) -> bool:
        skip = (contains[0] if 0 in (i, j) else set()) | (contains[1] if 1 in (i, j) else set())
        return not any(
            segment_hits(nodes[i], nodes[j], g) for k, g in enumerate(blockers) if k not in skip
        )

    dist, prev, done = {0: 0.0}, {}, set()
    heap = [(0.0, 0)]
    while heap:
        d, i = heapq.heappop(heap)
        if i in done:
            continue
        done.add(i)
        if i == 1:
            break
        for j in range(len(nodes)):
            nd = d + float(np.linalg.norm(nodes[j] - nodes[i]))
            if j not in done and nd < dist.get(j, math.inf) and visible(i, j):
                dist[j], prev[j] = nd, i
                heapq.heappush(heap, (nd, j))
    if 1 not in done:
        return [a, b]
    chain = [1]
    while chain[-1] != 0:
        chain.append(prev[chain[-1]])
    return [nodes[i] for i in reversed(chain)]


# ---------------------------------------------------------------------------- initial guesses


def guess_along(
    problem: Problem, pts: list[np.ndarray], pace: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """States (N+1, 5), controls (N, 2) and t_f driving forward along a polyline of centre points.

    Speed profile: v(s) = min(pace v_max, sqrt(v0^2 + 2 a s), sqrt(v1^2 + 2 a (S - s))) with
    a = pace a_max, sampled at uniform times; heading along the polyline, unwrapped from the start
    heading; rear axle behind the centre by the centre's offset."""
    veh, n = problem.vehicle, problem.n_intervals
    pts = [np.asarray(p, float) for p in pts]
    seg = [float(np.linalg.norm(q - p)) for p, q in zip(pts, pts[1:])]
    total = max(sum(seg), 1e-6)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    v_c, acc = pace * veh.v_max_mps, pace * veh.a_max_mps2
    v0, v1 = abs(problem.start[3]), abs(problem.goal[3])
    grid = np.linspace(0.0, total, 400)
    speed = np.minimum(
        v_c, np.minimum(np.sqrt(v0**2 + 2 * acc * grid), np.sqrt(v1**2 + 2 * acc * (total - grid)))
    )
    speed = np.maximum(speed, 0.05)
    t_grid = np.concatenate([[0.0], np.cumsum(np.diff(grid) * 2 / (speed[1:] + speed[:-1]))])
    t_f = float(t_grid[-1])
    t_nodes = np.linspace(0.0, t_f, n + 1)
    s_nodes = np.interp(t_nodes, t_grid, grid)
    v_nodes = np.interp(s_nodes, grid, speed)
    headings = [math.atan2(q[1] - p[1], q[0] - p[0]) for p, q in zip(pts, pts[1:])] or [
        problem.start[2]
    ]
    unwrapped = [problem.start[2] + wrap_to_pi(headings[0] - problem.start[2])]
    for h in headings[1:]:
        unwrapped.append(unwrapped[-1] + wrap_to_pi(h - unwrapped[-1]))
    states = np.zeros((n + 1, 5))
    for k, s in enumerate(s_nodes):
        i = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
        i = max(i, 0)
        frac = (s - cum[i]) / seg[i] if seg[i] > 0 else 0.0
        c = pts[i] + frac * (pts[i + 1] - pts[i])
        th = unwrapped[i]
        states[k] = [
            c[0] - veh.centre_offset_m * math.cos(th),
            c[1] - veh.centre_offset_m * math.sin(th),
            th,
            v_nodes[k],
            0.0,
        ]
    return states, np.zeros((n, 2)), t_f


def guess_line(problem: Problem) -> tuple[np.ndarray, np.ndarray, float]:
    """Straight line start -> goal (rear axle), heading interpolated to the nearest goal branch,
    speed from the distance at half the speed limit (sign: forward if the line points ahead)."""
    n, veh = problem.n_intervals, problem.vehicle
    s, g = np.array(problem.start[:5]), np.array(problem.goal[:5])
    g[2] = s[2] + wrap_to_pi(g[2] - s[2])
    d = float(np.hypot(*(g[:2] - s[:2])))
    t_f = max(d / (0.5 * veh.v_max_mps), 1.0)
    tau = np.linspace(0.0, 1.0, n + 1)[:, None]
    states = (1 - tau) * s + tau * g
    forward = math.cos(math.atan2(g[1] - s[1], g[0] - s[0]) - s[2]) >= 0
    states[1:-1, 3] = (1 if forward else -1) * d / t_f
    states[:, 4] = 0.0
    return states, np.zeros((n, 2)), t_f


def centre(problem: Problem, pose: list[float]) -> np.ndarray:
    off = problem.vehicle.centre_offset_m
    return np.array([pose[0] + off * math.cos(pose[2]), pose[1] + off * math.sin(pose[2])])


def initial_guesses(problem: Problem) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """The three initial guesses (see the module docs)."""
    veh = problem.vehicle
    a, b = centre(problem, problem.start), centre(problem, problem.goal)
    # one minimum turning radius along the start heading and before the goal heading
    lead = veh.wheelbase_m / math.tan(veh.phi_max_rad)
    ths, thg = problem.start[2], problem.goal[2]
    a_out = a + lead * np.array([math.cos(ths), math.sin(ths)])
    b_in = b - lead * np.array([math.cos(thg), math.sin(thg)])
    r = veh.disk_radius_m
    return {
        "line": guess_line(problem),
        "path": guess_along(problem, shortest_path(a, b, problem.obstacles, r), 0.7),
        "path-headed": guess_along(
            problem, [a, *shortest_path(a_out, b_in, problem.obstacles, r), b], 0.7
        ),
    }


# ---------------------------------------------------------------------------- the NLP


def rk4(f: ca.Function, s: Any, u: Any, h: Any) -> Any:
    k1 = f(s, u)
    k2 = f(s + h / 2 * k1, u)
    k3 = f(s + h / 2 * k2, u)
    k4 = f(s + h * k3, u)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@dataclass
class Nlp:
    """The built solver and the pieces needed to call it."""

    solver: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    goal_theta_index: int
    build_ms: float


def build_nlp(problem: Problem, weight: float, ipopt: dict[str, Any]) -> Nlp:
    """Builds the multiple-shooting NLP once. Decision vector: t_f, the states of nodes 0..N, the
    controls of intervals 0..N-1, then the multipliers lam (one per edge) per (node 1..N-1, disk,
    obstacle). The goal heading's bound is set per solve (its branch)."""
    t0 = time.perf_counter()
    veh, n = problem.vehicle, problem.n_intervals
    s_sym, u_sym = ca.SX.sym("s", 5), ca.SX.sym("u", 2)
    f = ca.Function(
        "f",
        [s_sym, u_sym],
        [
            ca.vertcat(
                s_sym[3] * ca.cos(s_sym[2]),
                s_sym[3] * ca.sin(s_sym[2]),
                s_sym[3] * ca.tan(s_sym[4]) / veh.wheelbase_m,
                u_sym[0],
                u_sym[1],
            )
        ],
    )
    t_f = ca.SX.sym("t_f")
    S = ca.SX.sym("S", 5, n + 1)
    U = ca.SX.sym("U", 2, n)
    free_nodes = list(range(1, n)) if problem.obstacles else []
    halfspaces = [polygon_halfspaces(p) for p in problem.obstacles]
    n_lam = len(free_nodes) * 2 * sum(len(p) for p in problem.obstacles)
    lam_all = ca.SX.sym("lam", n_lam)
    h = t_f / n
    g: list[Any] = []
    lbg: list[float] = []
    ubg: list[float] = []
    for k in range(n):
        step = (
            rk4(f, S[:, k], U[:, k], h)
            if problem.integrator == "rk4"
            else S[:, k] + h * f(S[:, k], U[:, k])
        )
        g.append(S[:, k + 1] - step)
        lbg += [0.0] * 5
        ubg += [0.0] * 5
    r = veh.disk_radius_m
    x_min, x_max, y_min, y_max = problem.bounds
    j = 0
    for k in free_nodes:
        x, y, th = S[0, k], S[1, k], S[2, k]
        for d in (veh.front_disk_offset_m, veh.rear_disk_offset_m):
            px, py = x + d * ca.cos(th), y + d * ca.sin(th)
            g += [px, py]
            lbg += [x_min + r, y_min + r]
            ubg += [x_max - r, y_max - r]
            for A, bb in halfspaces:
                m = len(bb)
                lam = lam_all[j : j + m]
                j += m
                ax = ca.dot(lam, A[:, 0])
                ay = ca.dot(lam, A[:, 1])
                g.append(ax * ax + ay * ay)
                lbg.append(-math.inf)
                ubg.append(1.0)
                g.append(ca.dot(lam, A[:, 0] * px + A[:, 1] * py - bb))
                lbg.append(r)
                ubg.append(math.inf)
    cost = t_f + weight * h * (ca.sumsqr(U[0, :]) + ca.sumsqr(U[1, :]))
    w = ca.vertcat(t_f, ca.vec(S), ca.vec(U), lam_all)
    solver = ca.nlpsol(
        "ocp",
        "ipopt",
        {"x": w, "f": cost, "g": ca.vertcat(*g)},
        {"ipopt": ipopt, "print_time": False},
    )
    inf = math.inf
    s_lo = np.tile([-inf, -inf, -inf, -veh.v_max_mps, -veh.phi_max_rad], (n + 1, 1))
    s_hi = -s_lo
    s_lo[0], s_hi[0] = problem.start[:5], problem.start[:5]
    s_lo[n], s_hi[n] = problem.goal[:5], problem.goal[:5]
    u_lo = np.tile([-veh.a_max_mps2, -veh.omega_max_radps], (n, 1))
    u_hi = -u_lo
    if problem.hold_start_control:
        u_lo[0], u_hi[0] = problem.start[5:7], problem.start[5:7]
    lbx = np.concatenate([[0.05], s_lo.ravel(), u_lo.ravel(), np.zeros(n_lam)])
    ubx = np.concatenate([[600.0], s_hi.ravel(), u_hi.ravel(), np.full(n_lam, inf)])
    return Nlp(
        solver=solver,
        lbx=lbx,
        ubx=ubx,
        lbg=np.array(lbg),
        ubg=np.array(ubg),
        goal_theta_index=1 + 5 * n + 2,
        build_ms=1e3 * (time.perf_counter() - t0),
    )


def multiplier_guess(problem: Problem, states: np.ndarray) -> np.ndarray:
    """lam per (node, disk, obstacle): 1 on the edge whose line is farthest from the disk centre
    (a lower bound of the distance), 1e-3 on the others (kept off the bound)."""
    out = []
    for k in range(1, problem.n_intervals):
        for p in disk_centres(problem.vehicle, *states[k, :3]):
            for poly in problem.obstacles:
                A, b = polygon_halfspaces(poly)
                lam = np.full(len(b), 1e-3)
                lam[int(np.argmax(A @ p - b))] = 1.0
                out.append(lam)
    return np.concatenate(out) if out else np.zeros(0)


def initial_vector(
    problem: Problem, nlp: Nlp, guess: tuple[np.ndarray, np.ndarray, float]
) -> tuple[np.ndarray, np.ndarray]:
    """The decision vector of a guess and the bounds with the guess's goal-heading branch."""
    states, controls, t_f = guess
    states = states.copy()
    states[0] = problem.start[:5]
    goal = np.array(problem.goal[:5])
    goal[2] = states[-2, 2] + wrap_to_pi(goal[2] - states[-2, 2])
    states[-1] = goal
    controls = controls.copy()
    controls[0] = problem.start[5:7]
    x0 = np.concatenate(
        [[t_f], states.ravel(), controls.ravel(), multiplier_guess(problem, states)]
    )
    return x0, goal


@dataclass
class Solved:
    """One solver call: IPOPT's stats, wall and CPU time of the call alone (ms), the solution."""

    stats: dict[str, Any]
    wall_ms: float
    cpu_ms: float
    x: np.ndarray


def solve(nlp: Nlp, x0: np.ndarray, goal: np.ndarray) -> Solved:
    """One solver call, timed alone (the NLP is already built)."""
    lbx, ubx = nlp.lbx.copy(), nlp.ubx.copy()
    lbx[nlp.goal_theta_index] = ubx[nlp.goal_theta_index] = goal[2]
    c0, t0 = time.process_time(), time.perf_counter()
    sol = nlp.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return Solved(nlp.solver.stats(), 1e3 * wall, 1e3 * cpu, np.asarray(sol["x"]).ravel())


def solution_clearance(problem: Problem, x: np.ndarray) -> float:
    """Check of a solution, independent of the multipliers: the smallest exact distance minus R
    from a disk centre of nodes 1..N-1 to an obstacle (about -1e-7 or more after a success)."""
    n = problem.n_intervals
    states = x[1 : 1 + 5 * (n + 1)].reshape(n + 1, 5)
    return min((pose_clearance(problem, list(s)) for s in states[1:n]), default=math.inf)


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q, method="nearest")) if values else math.nan


def run(
    problem: Problem, weight: float, repeat: int, ipopt: dict[str, Any]
) -> list[dict[str, Any]]:
    """Solves from each initial guess, then repeats the best one; returns the JSON records.

    A start or goal whose disks overlap an obstacle is refused: those nodes are fixed data, so
    IPOPT would either report infeasibility or "solve" it with a trajectory that starts or ends in
    the collision (the published case 2 start and case 3 goal; `--repaired` moves them out)."""
    base: dict[str, Any] = {
        "problem": problem.name,
        "n_intervals": problem.n_intervals,
        "obstacles": len(problem.obstacles),
        "start": problem.start[:5],
        "goal": problem.goal[:5],
        "start_clearance_m": _finite(pose_clearance(problem, problem.start)),
        "goal_clearance_m": _finite(pose_clearance(problem, problem.goal)),
        "casadi": ca.__version__,
    }
    failed = {"guess": "best", "success": False, "t_f_s": None, "iterations": None}
    for end in ("start", "goal"):
        clearance = base[f"{end}_clearance_m"]
        if clearance is not None and clearance < 0:
            status = f"{end} pose overlaps an obstacle (disk clearance {clearance:.3f} m)"
            return [{**base, **failed, "status": status}]
    nlp = build_nlp(problem, weight, ipopt)
    base["build_ms"] = round(nlp.build_ms, 3)
    records, best = [], None
    for name, guess in initial_guesses(problem).items():
        x0, goal = initial_vector(problem, nlp, guess)
        r = solve(nlp, x0, goal)
        ok = bool(r.stats["success"])
        rec = {
            **base,
            "guess": name,
            "t_f_s": float(r.x[0]),
            "status": r.stats["return_status"],
            "success": ok,
            "iterations": int(r.stats["iter_count"]),
            "solve_ms": round(r.wall_ms, 3),
            "solve_cpu_ms": round(r.cpu_ms, 3),
            "min_node_clearance_m": _finite(solution_clearance(problem, r.x)),
        }
        records.append(rec)
        if ok and (best is None or _better(rec, best[0])):
            best = (rec, x0, goal)
    if best is None:
        records.append({**base, **failed, "status": "no guess solved"})
        return records
    rec, x0, goal = best
    wall, cpu = [], []
    for _ in range(repeat):
        r = solve(nlp, x0, goal)
        wall.append(round(r.wall_ms, 3))
        cpu.append(round(r.cpu_ms, 3))
    records.append(
        {
            **rec,
            "guess": "best",
            "best_of": rec["guess"],
            "repeat_solve_ms": wall,
            "repeat_solve_cpu_ms": cpu,
            "solve_ms_p50": percentile(wall, 50),
            "solve_ms_p99": percentile(wall, 99),
        }
    )
    return records


def _better(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Smaller t_f wins; within 1e-6 relative (the same optimum) the solve with fewer iterations."""
    if abs(a["t_f_s"] - b["t_f_s"]) <= 1e-6 * b["t_f_s"]:
        return a["iterations"] < b["iterations"]
    return a["t_f_s"] < b["t_f_s"]


def _finite(v: float) -> float | None:
    return None if math.isinf(v) else round(v, 9)


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="mode", required=True)
    pn = sub.add_parser("connector", help="the N = 50 connector (0,0,0,v=2) -> (12,3,0.4,v=2)")
    pn.add_argument("--n", type=int, default=50, help="shooting intervals (default 50)")
    pc = sub.add_parser("case", help="a paper case, start -> goal, all obstacles known, N = 100")
    pc.add_argument("--case", type=int, choices=[1, 2, 3], required=True)
    pc.add_argument(
        "--repaired", action="store_true", help="use the repaired (collision-free) poses"
    )
    ps = sub.add_parser("scene", help="a scenario TOML in the paper.toml format, start -> goal")
    ps.add_argument("file", type=Path)
    ps.add_argument("--case", type=int, default=None, help="case id (default: the first)")
    for p in (pc, ps):
        p.add_argument("--n", type=int, default=100, help="shooting intervals (default 100)")
    ap.add_argument(
        "--repeat", type=int, default=0, help="warm repetitions of the best solve (default 0)"
    )
    ap.add_argument(
        "--weight",
        type=float,
        default=1e-3,
        help="regularisation weight of a^2 and omega^2 (default 1e-3)",
    )
    ap.add_argument("--tol", type=float, default=1e-8, help="IPOPT tol (default 1e-8, IPOPT's own)")
    ap.add_argument("--max-iter", type=int, default=3000, help="IPOPT max_iter (default 3000)")
    ap.add_argument(
        "--free-start-control",
        action="store_true",
        help="leave the first interval's control free (default: the start's a, omega)",
    )
    ap.add_argument(
        "--integrator",
        choices=["rk4", "euler"],
        default="rk4",
        help="one step per interval of this scheme (default rk4)",
    )
    args = ap.parse_args(argv)
    if args.mode == "connector":
        problem = connector_problem()
        problem.n_intervals = args.n
    elif args.mode == "case":
        problem = load_scene(PAPER, args.case, args.repaired, args.n)
    else:
        problem = load_scene(args.file, args.case, False, args.n)
    problem.hold_start_control = not args.free_start_control
    problem.integrator = args.integrator
    ipopt = {"print_level": 0, "sb": "yes", "tol": args.tol, "max_iter": args.max_iter}
    for rec in run(problem, args.weight, max(args.repeat, 0), ipopt):
        print(json.dumps(rec), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
