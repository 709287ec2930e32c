"""Planted planning scenarios: targets that are reachable with contact and not without.

1. Random actuator forces and a contact force at a random sigma; Newton solves the equilibrium.
2. A circle is placed tangent to the backbone at the contact, on the side the force comes from.
3. The scenario is kept only if the whole backbone clears the circle, the planted equilibrium is
   stable on the circle (the reduced Hessian of the statics, smallest eigenvalue above
   ``STABILITY_MARGIN`` EI/L: no arm holds a saddle, so a target only a saddle reaches is no
   fair test), and no contact-free arc (contact-free equilibria are arcs in the default model)
   comes within ``arc_margin`` of its tip pose.
4. The planted tip pose is the target.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit
from ..contact.shapes import Box, Circle, HalfPlane, Obstacles, min_gap_jit
from ..model import body
from ..model.arm import Arm
from ..model.energy import backbone_normal, static_residual
from ..model.kinematics import heading_unchecked, point_unchecked, tip_pose_unchecked_jit
from ..model.segment import Segment
from ..planning.problem import PlanningProblem
from ..statics.kernel import arc_modes, stability
from ..statics.status import StaticsStatus

STABILITY_MARGIN = 1e-2  # smallest reduced-Hessian eigenvalue kept, in EI / L (dimensionless)


@jit
def _newton_static(seg, forces, cs, cf, q0):
    empty = (jnp.zeros((0,)), jnp.zeros((0, 2)))

    def res(q):
        return static_residual(seg, q, forces, cs, cf, *empty)

    def body(_, q):
        return q - jnp.linalg.solve(jax.jacfwd(res)(q), res(q))

    q = jax.lax.fori_loop(0, 50, body, q0)
    return q, jnp.max(jnp.abs(res(q)))


def _solve_with_contact(seg, forces, sigma_c, f, steps=6):
    """Equilibrium with one contact force, stepping the contact force up from the free arc."""
    n_a = forces[0] + forces[1]
    L = seg.L0 + n_a / seg.k_axial
    q = jnp.zeros(seg.n_modes + 1).at[0].set(seg.d * (forces[1] - forces[0]) * L / seg.EI)
    q = q.at[-1].set(L)
    for k in range(1, steps + 1):
        q, res = _newton_static(seg, forces, jnp.array([sigma_c]), jnp.array([f * k / steps]), q)
    return q, res


_point_heading_jit = jit(
    lambda seg, q, s: (point_unchecked(seg, q, s), heading_unchecked(seg, q, s))
)


def arc_pose_distance(seg: Segment, force_max: float, pose, grid: int = 241) -> float:
    """Smallest distance sqrt(|dp|^2 / L0^2 + dheading^2) from pose to any contact-free arc.

    Contact-free equilibria of the default model are arcs set by (N_a1, N_a2) in
    [0, force_max]^2; they are sampled on a grid x grid lattice.
    """
    n1, n2 = np.meshgrid(np.linspace(0, force_max, grid), np.linspace(0, force_max, grid))
    L = float(seg.L0) + (n1 + n2) / float(seg.k_axial)
    t = float(seg.d) * (n2 - n1) * L / float(seg.EI)
    ts = np.where(np.abs(t) < 1e-12, 1e-12, t)
    x, y = L * np.sin(ts) / ts, 2 * L * np.sin(ts / 2) ** 2 / ts
    dh = np.angle(np.exp(1j * (t - pose[2])))
    dist = np.sqrt(((x - pose[0]) ** 2 + (y - pose[1]) ** 2) / float(seg.L0) ** 2 + dh**2)
    return float(dist.min())


@dataclasses.dataclass(frozen=True)
class PlantedScenario:
    """A planted scenario: the problem and the hidden solution that reaches its target."""

    problem: PlanningProblem
    forces: np.ndarray
    q: np.ndarray
    contact_sigma: float
    contact_force: float
    arc_distance: float


def planted_scenario(
    rng: np.random.Generator,
    segment: Segment,
    force_max=60.0,
    contact_force_max=20.0,
    arc_margin=0.05,
    max_tries=200,
) -> PlantedScenario:
    """Draw one planted scenario with numpy's generator ``rng`` (retries until one is kept)."""
    for _ in range(max_tries):
        forces = rng.uniform(0.0, force_max, 2)
        sigma_c = rng.uniform(0.25, 0.85)
        f = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 1.0) * contact_force_max
        radius = rng.uniform(0.05, 0.2) * float(segment.L0)
        q, res = _solve_with_contact(segment, jnp.asarray(forces), sigma_c, f)
        if not np.isfinite(float(res)) or float(res) > 1e-10 or np.any(np.abs(q[:-1]) > 6.0):
            continue
        p, phi = _point_heading_jit(segment, q, sigma_c)
        tip = tip_pose_unchecked_jit(segment, q)
        kept = _tangent_circle(
            segment, forces, q, sigma_c, p, phi, tip, f, radius, arc_margin, force_max,
            contact_force_max,
        )  # fmt: skip
        if kept is not None:
            problem, dist = kept
            return PlantedScenario(problem, forces, np.asarray(q), sigma_c, f, dist)
    raise RuntimeError(f"no planted scenario kept in {max_tries} tries")


def _stability_jit(b, forces, obstacles, q, s, f):
    """Smallest reduced-Hessian eigenvalue [N m] of the equilibrium q pressed on obstacle 0 at
    s with force f [N] (the statics' own second-order test), and whether s is a gap minimum."""
    return _stability_many_jit(b, forces, obstacles, q, jnp.atleast_1d(s), jnp.atleast_1d(f))


def _stable(b, forces, obstacles, q, s, f) -> bool:
    """Whether q, pressed on obstacle k at s[k] with force f[k] [N], is stable with the margin
    ``STABILITY_MARGIN`` EI/L and every contact a gap minimum."""
    min_eig, minima = _stability_jit(b, jnp.asarray(forces), obstacles, jnp.asarray(q), s, f)
    return bool(minima) and float(min_eig) > STABILITY_MARGIN * float(body.moment_scale(b))


def _arc_distance(b, force_max, tip) -> float:
    """Distance of the tip pose from the contact-free shapes of a segment or an arm."""
    if isinstance(b, Arm):
        return arm_arc_pose_distance(b, force_max, tip)
    return arc_pose_distance(b, force_max, tip)


def _tangent_circle(
    b, forces, q, s, p, phi, tip, f, radius, arc_margin, force_max, contact_force_max
):
    """(problem, arc distance) for a circle tangent at the contact point p (arc coordinate s) on
    the side the force f comes from, or None when the circle holds the base, the backbone
    crosses it, the equilibrium is not stable on it, or a contact-free shape comes within
    ``arc_margin`` of the tip pose."""
    center = np.asarray(p) - radius * np.sign(f) * np.asarray(backbone_normal(phi))
    obstacles = Obstacles(jnp.asarray(center[None, :]), jnp.asarray([radius]))
    if float(np.linalg.norm(center)) <= radius * 1.05:
        return None
    if float(min_gap_jit(b, q, obstacles, 2001)[0]) < -1e-12 * float(np.sum(b.L0)):
        return None
    if not _stable(b, forces, obstacles, q, s, f):
        return None
    tip = np.asarray(tip)
    dist = _arc_distance(b, force_max, tip)
    if dist < arc_margin:
        return None
    problem = PlanningProblem(
        segment=b,
        target=jnp.asarray(tip),
        obstacles=obstacles,
        force_max=force_max,
        contact_force_max=contact_force_max,
    )
    return problem, dist


def planted_suite(
    n: int, seed: int = 0, segment: Segment | Arm | None = None, kinds=None, **kwargs
):
    """``n`` planted scenarios from a fixed seed (the reference segment by default; an
    :class:`Arm` gives the arm's suite, :func:`planted_arm_scenario`). ``kinds``, a tuple of
    obstacle kinds ("circle", "wall", "box"), one per contact, gives
    :func:`planted_contact_scenario`'s suites instead (circles alone: the suite of
    :func:`planted_scenario`).

    Plan a suite with the segment it was planted with: the contact equilibria on a fixed
    obstacle form a two-parameter family (the actuator forces), so the reachable tip poses are
    a surface in pose space that moves with ``n_modes``. Targets planted at n_modes = 3 and
    planned at 6 miss by 1.5 to 15 mm and none solves, as the built-in example does at 4 to 8
    modes (13 to 15 mm); planted and planned at the same n_modes = 2 to 8, the suite solves."""
    segment = Segment() if segment is None else segment
    rng = np.random.default_rng(seed)
    if kinds is not None:
        return [planted_contact_scenario(rng, segment, tuple(kinds), **kwargs) for _ in range(n)]
    draw = planted_arm_scenario if isinstance(segment, Arm) else planted_scenario
    return [draw(rng, segment, **kwargs) for _ in range(n)]


# --- walls, boxes and several contacts -------------------------------------------------------

PLANTED_KINDS = ("circle", "wall", "box")


@jit
def _stability_many_jit(b, forces, obstacles, q, s, f):
    """:func:`_stability_jit` with every obstacle k pressed at s[k] with force f[k] [N]."""
    empty = (jnp.zeros((0,)), jnp.zeros((0, 2)))
    active = jnp.ones(s.shape, bool)
    return stability(b, forces, obstacles, *empty, body.alpha_of(b, q), f, s, active)


def _equilibrium_with_contacts(b, forces, s, f, steps=6):
    """The equilibrium [q] of forces with contact forces f [N] normal to the backbone at arm
    coordinates s, the contact forces stepped up from the free shape; and its residual."""
    F = jnp.asarray(forces)
    alpha = arc_modes(b, F)
    q, res = None, jnp.inf
    for k in range(1, steps + 1):
        cs, cf = jnp.asarray(s), jnp.asarray(f) * k / steps
        if isinstance(b, Arm):
            q, res = _newton_arm(b, F, cs, cf, alpha)
        else:
            q, res = _newton_static(b, F, cs, cf, body.assemble(b, alpha, body.lengths(b, F)))
        alpha = body.alpha_of(b, q)
    return q, res


def _tangent_shape(kind: str, rng, p, n_out, phi, scale: float):
    """An obstacle of ``kind`` touching the backbone at p [m] from the side n_out (the
    obstacle's outward normal there, towards the backbone): a circle of radius
    0.05..0.2 scale, a half-plane through p, or a box with a face along the tangent (heading
    phi) and the contact anywhere on its middle 60 %."""
    if kind == "circle":
        radius = rng.uniform(0.05, 0.2) * scale
        return Circle(p - radius * n_out, radius)
    if kind == "wall":
        return HalfPlane(p, n_out)
    if kind == "box":
        w, h = rng.uniform(0.15, 0.5) * scale, rng.uniform(0.1, 0.4) * scale
        tangent = np.array([np.cos(phi), np.sin(phi)])
        angle = phi if float(np.dot(n_out, [-tangent[1], tangent[0]])) > 0 else phi + np.pi
        along = rng.uniform(-0.3, 0.3) * w
        return Box(p - 0.5 * h * n_out + along * tangent, (w, h), angle=float(angle))
    raise ValueError(f"planted kinds are {PLANTED_KINDS}, got {kind!r}")


def planted_contact_scenario(
    rng: np.random.Generator,
    segment: Segment | Arm,
    kinds: tuple,
    force_max=60.0,
    contact_force_max=20.0,
    arc_margin=0.05,
    max_tries=400,
) -> PlantedScenario:
    """A planted scenario with one contact per entry of ``kinds`` ("circle", "wall", "box"),
    base to tip: random actuator forces, contact forces at random arcs at least 0.25 of a
    module apart, and each obstacle placed tangent at its contact on the side its force comes
    from (:func:`_tangent_shape`). Kept when every obstacle clears the base and the target, the
    whole backbone clears them all, the equilibrium is stable on them all, and no contact-free
    shape comes within ``arc_margin`` of the tip pose. ``contact_sigma`` and
    ``contact_force`` are arrays, one entry per contact."""
    m = len(kinds)
    span = body.span(segment)
    scale = float(np.sum(segment.L0))
    for _ in range(max_tries):
        forces = rng.uniform(0.0, force_max, body.force_shape(segment))
        s = np.sort(rng.uniform(0.2, span - 0.1, m))
        if m > 1 and np.min(np.diff(s)) < 0.25:
            continue
        f = rng.choice([-1.0, 1.0], m) * rng.uniform(0.2, 1.0, m) * contact_force_max
        q, res = _equilibrium_with_contacts(segment, forces, s, f)
        if not np.isfinite(float(res)) or float(res) > 1e-10:
            continue
        if np.any(np.abs(np.asarray(body.alpha_of(segment, q))) > 6.0):
            continue
        shapes = []
        for kind, s_k, f_k in zip(kinds, s, f, strict=True):
            p, phi, _ = (np.asarray(v) for v in _arm_geometry_jit(segment, q, s_k))
            n_out = np.sign(f_k) * np.asarray(backbone_normal(phi))
            shapes.append(_tangent_shape(kind, rng, p, n_out, float(phi), scale))
        tip = np.asarray(body.tip_pose(segment, q))
        try:
            problem = PlanningProblem(
                segment=segment,
                target=jnp.asarray(tip),
                obstacles=shapes,
                force_max=force_max,
                contact_force_max=contact_force_max,
                n_contacts=m,
            )
        except ValueError:  # an obstacle holds the base, or the target
            continue
        obstacles = problem.obstacles
        if float(min_gap_jit(segment, q, obstacles, 2001)[0]) < -1e-12 * scale:
            continue
        if not _stable(segment, forces, obstacles, q, s, f):
            continue
        dist = _arc_distance(segment, force_max, tip)
        if dist < arc_margin:
            continue
        return PlantedScenario(problem, forces, np.asarray(q), s, f, dist)
    raise RuntimeError(f"no planted {kinds} scenario kept in {max_tries} tries")


# --- arms ---------------------------------------------------------------------------------------


@jit
def _newton_arm(arm, forces, cs, cf, alpha0):
    """Newton on the bending rows of an arm, lengths fixed by the length condition."""
    L = body.lengths(arm, forces)
    empty = (jnp.zeros((0,)), jnp.zeros((0, 2)))

    def res(a):
        return body.equilibrium_residual(arm, body.assemble(arm, a, L), forces, cs, cf, *empty)

    def step(_, a):
        return a - jnp.linalg.solve(jax.jacfwd(res)(a), res(a))

    alpha = jax.lax.fori_loop(0, 50, step, alpha0)
    return body.assemble(arm, alpha, L), jnp.max(jnp.abs(res(alpha)))


_arm_geometry_jit = jit(
    lambda arm, q, s: (body.point(arm, q, s), body.heading(arm, q, s), body.tip_pose(arm, q))
)


def arm_arc_pose_distance(arm: Arm, force_max, pose, samples: int = 200_000, seed: int = 0):
    """Smallest distance sqrt(|dp|^2 / L0^2 + dheading^2) from pose to contact-free arm shapes
    (each module an arc; L0 the arm's rest length), over ``samples`` random force vectors and
    the corners of the force box, so it is an upper bound on the true smallest distance."""
    M = arm.M
    rng = np.random.default_rng(seed)
    fmax = np.broadcast_to(np.asarray(force_max, dtype=float), (M,))
    n = rng.uniform(0.0, 1.0, (samples, M, 2)) * fmax[None, :, None]
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * (2 * M))).reshape(2 * M, -1).T
    n = np.concatenate([n, corners.reshape(-1, M, 2) * fmax[None, :, None]])
    EI, k, L0, d = (np.asarray(getattr(arm, f), dtype=float) for f in ("EI", "k_axial", "L0", "d"))
    L = L0 + n.sum(axis=2) / k
    t = d * (n[:, :, 1] - n[:, :, 0]) * L / EI
    ts = np.where(np.abs(t) < 1e-12, 1e-12, t)
    local = (L * np.sin(ts) / ts) + 1j * (2 * L * np.sin(ts / 2) ** 2 / ts)
    theta = np.cumsum(t, axis=1) - t
    tip = np.sum(np.exp(1j * theta) * local, axis=1)
    dh = np.angle(np.exp(1j * (t.sum(axis=1) - pose[2])))
    dist = np.sqrt(np.abs(tip - (pose[0] + 1j * pose[1])) ** 2 / L0.sum() ** 2 + dh**2)
    return float(dist.min())


def planted_arm_scenario(
    rng: np.random.Generator,
    arm: Arm,
    force_max=60.0,
    contact_force_max=20.0,
    arc_margin=0.05,
    max_tries=200,
) -> PlantedScenario:
    """A planted scenario for an arm: random forces of every module, one contact force on a
    random module at sigma in [0.25, 0.85], a circle tangent there on the force's side, kept
    when the backbone clears it and no sampled contact-free shape comes within ``arc_margin``
    of the tip pose (:func:`arm_arc_pose_distance`). ``contact_sigma`` is the arm coordinate."""
    L0 = float(np.sum(arm.L0))
    for _ in range(max_tries):
        forces = rng.uniform(0.0, force_max, (arm.M, 2))
        s_c = rng.integers(arm.M) + rng.uniform(0.25, 0.85)
        f = rng.choice([-1.0, 1.0]) * rng.uniform(0.2, 1.0) * contact_force_max
        radius = rng.uniform(0.05, 0.2) * L0
        F = jnp.asarray(forces)
        alpha0 = arc_modes(arm, F)
        q = None
        for k in range(1, 7):  # step the contact force up from the free shape
            q, res = _newton_arm(arm, F, jnp.array([s_c]), jnp.array([f * k / 6]), alpha0)
            alpha0 = body.alpha_of(arm, q)
        if not np.isfinite(float(res)) or float(res) > 1e-10 or np.any(np.abs(q[:, :-1]) > 6.0):
            continue
        p, phi, tip = _arm_geometry_jit(arm, q, s_c)
        kept = _tangent_circle(
            arm, forces, q, s_c, p, phi, tip, f, radius, arc_margin, force_max, contact_force_max
        )
        if kept is not None:
            problem, dist = kept
            return PlantedScenario(problem, forces, np.asarray(q), float(s_c), f, dist)
    raise RuntimeError(f"no planted scenario kept in {max_tries} tries")


# --- targets reached from rest along a known schedule ----------------------------------------


@dataclasses.dataclass(frozen=True)
class PlantedTrajectory:
    """A target that the arm reaches from rest along a known schedule, the witness: the forward
    statics followed every step of it (each step solved from the previous step's shape, stable,
    no jump), so an executable schedule exists by construction.

    Attributes:
        problem: the planning problem; its target is the witness's last tip pose [m, m, rad].
        forces: (K + 1, *force_shape) the witness schedule [N]; row 0 is rest (all zero). It
            goes straight to a via point, then straight to its last forces, within the rate.
        q: (K + 1, ...) the shapes along it (row 0 the straight arm at rest).
        max_force_step: the rate [N per actuator per step] the witness keeps.
        ramp_reaches: whether the straight ramp from rest to the witness's last forces, in K
            steps and followed the same way, ends on the same shape (within
            ``Tolerances.verify_position`` of L0 at every backbone point).
        arc_distance: the target pose's distance from every contact-free shape
            (:func:`arc_pose_distance`: sqrt(|dp|^2 / L0^2 + dheading^2)).
    """

    problem: PlanningProblem
    forces: np.ndarray
    q: np.ndarray
    max_force_step: float
    ramp_reaches: bool
    arc_distance: float


_body_point_heading_jit = jit(lambda b, q, s: (body.point(b, q, s), body.heading(b, q, s)))


def _witness_forces(rng, last, n_steps: int, rate: float, force_max: float):
    """A schedule rest -> a random via point -> ``last`` [N] in n_steps steps of at most
    ``rate`` per actuator, the via point drawn by rejection (None when no draw fits)."""
    for _ in range(200):
        schedule = _two_legs(rng.uniform(0.0, force_max, last.shape), last, n_steps, rate)
        if schedule is not None:
            return schedule
    return None


def _two_legs(via, last, n_steps: int, rate: float):
    """The schedule rest -> ``via`` -> ``last`` [N] in n_steps steps, each leg straight and its
    steps split by the legs' L-inf lengths, (n_steps + 1, *shape); None when a step would move
    an actuator by more than ``rate``."""
    legs = np.array([np.max(via), np.max(np.abs(last - via))])
    k1 = int(np.clip(np.round(n_steps * legs[0] / legs.sum()), 1, n_steps - 1))
    if max(legs[0] / k1, legs[1] / (n_steps - k1)) > rate:
        return None
    col = (-1,) + (1,) * via.ndim
    up = via * (np.arange(k1 + 1) / k1).reshape(col)
    t = (np.arange(1, n_steps - k1 + 1) / (n_steps - k1)).reshape(col)
    return np.concatenate([up, via + (last - via) * t])


def _across(rng, segment, rest, n_steps, rate, force_max, span, paths):
    """One try of the "across" scene (:func:`planted_trajectory`): (last forces [N], the circle,
    the witness schedules), or None."""
    shape = body.force_shape(segment)
    last = rng.uniform(0.0, force_max, shape)
    if np.max(last) > n_steps * rate:
        return None
    free = body.assemble(segment, arc_modes(segment, jnp.asarray(last)),
                         body.lengths(segment, jnp.asarray(last)))  # fmt: skip
    s = rng.uniform(0.3, 0.9) * body.span(segment)
    p, phi = _body_point_heading_jit(segment, free, s)
    radius = rng.uniform(0.05, 0.15) * span
    depth = rng.uniform(0.2, 0.8) * radius
    center = np.asarray(p) + rng.choice([-1.0, 1.0]) * (radius - depth) * np.asarray(
        backbone_normal(phi)
    )
    obstacles = Obstacles.from_list([Circle(tuple(center), radius)])
    if float(min_gap_jit(segment, jnp.asarray(rest), obstacles, 2001)[0]) < 0.01 * span:
        return None
    drawn = [_witness_forces(rng, last, n_steps, rate, force_max) for _ in range(paths)]
    drawn = [w for w in drawn if w is not None]
    return (last, obstacles, drawn) if drawn else None


def _behind(rng, segment, rest, n_steps, rate, force_max, span):
    """One try of the "behind" scene (:func:`planted_trajectory`): (last forces [N], the
    circle, [the witness schedule]), or None."""
    shape = body.force_shape(segment)
    pairs = int(np.prod(shape)) // 2
    extend = np.repeat(rng.uniform(0.4, 0.75, pairs) * force_max, 2)
    side = int(rng.integers(2))  # the actuator that bends: 1 (N_a2) curls towards +y
    bend = np.zeros((pairs, 2))
    bend[:, side] = rng.uniform(0.1, 0.3, pairs) * force_max
    via, last = extend.reshape(shape), (extend + bend.ravel()).reshape(shape)
    if np.max(last) > force_max:
        return None
    witness = _two_legs(via, last, n_steps, rate)
    if witness is None:
        return None
    radius = rng.uniform(0.05, 0.1) * span
    reach = float(np.sum(body.lengths(segment, jnp.asarray(via))))  # the extended arm [m]
    x = rng.uniform(0.5 * span, reach)
    y = (1.0 if side == 1 else -1.0) * (radius + rng.uniform(0.01, 0.03) * span)
    obstacles = Obstacles.from_list([Circle((x, y), radius)])
    if float(min_gap_jit(segment, jnp.asarray(rest), obstacles, 2001)[0]) < 0.01 * span:
        return None
    return last, obstacles, [witness]


def _follow_all(segment, rows, obstacles, q0, n_check, span):
    """The forward statics along each schedule of ``rows`` (P, K + 1, *force_shape) [N], each
    step from the previous step's shape (one batched call a step): the shapes (P, K + 1, ...),
    whether every step solved, was stable and moved the backbone by at most 0.1 ``span``, and
    the last step's solutions."""
    from ..trajectory.executability import follow, shape_deviations

    qs, ok = [np.stack([q0] * len(rows))], np.ones(len(rows), bool)
    sols = []
    for k in range(1, rows.shape[1]):
        sols = follow(segment, rows[:, k], obstacles, qs[-1], n_check)
        q_k = np.stack([np.asarray(sol.q) for sol in sols])
        held = np.array([sol.status == StaticsStatus.SOLVED and bool(sol.stable) for sol in sols])
        ok &= held & (shape_deviations(segment, q_k, qs[-1]) <= 0.1 * span)
        qs.append(q_k)
    return np.stack(qs, axis=1), ok, sols


def planted_trajectory(
    rng: np.random.Generator,
    segment: Segment | Arm,
    n_steps: int = 20,
    max_force_step: float = 6.0,
    force_max: float = 60.0,
    contact_force_max: float = 20.0,
    arc_margin: float = 0.05,
    min_contact_force: float = 0.5,
    paths: int = 4,
    max_tries: int = 60,
    n_check: int = 40,
    ramp_misses: bool = False,
    scene: str = "across",
) -> PlantedTrajectory:
    """Draw a target reached from rest by a known executable schedule (retries until one is
    kept).

    ``scene="across"``: each try draws last forces [N] (uniform in [0, ``force_max``] per
    actuator, within ``n_steps`` steps of ``max_force_step`` [N] from rest) and places a circle
    (radius 0.05-0.15 of the arm's length) across the contact-free arc of those forces, 20-80%
    of its radius deep at a random arc fraction 0.3-0.9 and on a random side, clear of the
    straight arm at rest. It draws ``paths`` schedules rest -> a random via point -> the last
    forces.

    ``scene="behind"`` (the report's scene, model.md §10: behind an obstacle): a circle (radius
    0.05-0.1 of the arm's length) sits 1-3% of the length to one side of the straight arm's
    line, above it between its middle and the tip of the arm extended by the via forces. The
    one schedule extends first (both actuators of every module to 40-75% of ``force_max``)
    and then bends towards the circle (one actuator of every module up by 10-30% more), so
    that the arm slides under the circle and presses it from the inside of its bend.

    The forward statics follows each schedule. One is kept when every step solves, is stable
    and moves the backbone by at most 0.1 lengths, and its last shape presses on the circle
    with at least ``min_contact_force`` [N] at a tip pose ``arc_margin`` or more from every
    contact-free shape: a target only contact reaches, and a schedule that reaches it.
    ``ramp_misses=True`` keeps only targets that the straight ramp of the same last forces
    misses (the arm meets the circle on the other side, or takes another branch).
    """
    from .._core.tolerances import Tolerances
    from ..trajectory.executability import shape_deviation

    shape = body.force_shape(segment)
    span = float(body.length_scale(segment))  # the arm's rest length [m]
    tol = Tolerances().verify_position * span
    zero = np.zeros(shape)
    rest = np.asarray(body.assemble(segment, jnp.zeros(body.n_alpha(segment)),
                                    body.lengths(segment, zero)))  # fmt: skip
    if scene not in ("across", "behind"):
        raise ValueError(f"scene must be 'across' or 'behind', got {scene!r}")
    for _ in range(max_tries):
        if scene == "behind":
            drawn = _behind(rng, segment, rest, n_steps, max_force_step, force_max, span)
        else:
            drawn = _across(rng, segment, rest, n_steps, max_force_step, force_max, span, paths)
        if drawn is None:
            continue
        last, obstacles, drawn = drawn
        rows = np.stack(drawn)
        qs, ok, last_sols = _follow_all(segment, rows, obstacles, rest, n_check, span)
        ramp = None  # the straight ramp to the last forces, followed once a schedule is kept
        for i, sol in enumerate(last_sols):
            active = bool(np.asarray(sol.contact_active)[0])
            force = abs(float(np.asarray(sol.contact_force)[0]))
            if not (ok[i] and active and force >= min_contact_force):
                continue
            tip = np.asarray(sol.tip_pose)
            dist = _arc_distance(segment, force_max, tip)
            if dist < arc_margin:
                continue
            if ramp is None:
                t = (np.arange(n_steps + 1) / n_steps).reshape((-1,) + (1,) * len(shape))
                ramp = _follow_all(segment, (last * t)[None], obstacles, rest, n_check, span)
            reaches = (
                bool(ramp[1][0]) and shape_deviation(segment, ramp[0][0, -1], qs[i, -1]) <= tol
            )
            if ramp_misses and reaches:
                continue
            problem = PlanningProblem(
                segment=segment,
                target=jnp.asarray(tip),
                obstacles=obstacles,
                force_max=force_max,
                contact_force_max=contact_force_max,
            )
            return PlantedTrajectory(problem, rows[i], qs[i], max_force_step, reaches, dist)
    raise RuntimeError(f"no planted trajectory kept in {max_tries} tries")


def planted_trajectories(n: int, seed: int = 0, segment: Segment | Arm | None = None, **kwargs):
    """``n`` targets reached from rest by a known schedule (:func:`planted_trajectory`), from a
    fixed seed (the reference segment by default)."""
    segment = Segment() if segment is None else segment
    rng = np.random.default_rng(seed)
    return [planted_trajectory(rng, segment, **kwargs) for _ in range(n)]
