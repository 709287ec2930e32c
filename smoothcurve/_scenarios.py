"""Planted planning scenarios (issue 4): targets that are reachable with contact and not without.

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

from . import _body as body
from ._arm import Arm
from ._energy import _normal, _static_residual
from ._kinematics import _heading, _point, _tip_pose
from ._obstacles import Box, Circle, HalfPlane, Obstacles, min_gap
from ._problem import PlanningProblem
from ._segment import Segment
from ._statics import _arc_modes, _stability

STABILITY_MARGIN = 1e-2  # smallest reduced-Hessian eigenvalue kept, in EI / L (dimensionless)


@jax.jit
def _newton_static(seg, forces, cs, cf, q0):
    empty = (jnp.zeros((0,)), jnp.zeros((0, 2)))

    def res(q):
        return _static_residual(seg, q, forces, cs, cf, *empty)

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


_min_gap_jit = jax.jit(lambda seg, q, obs: min_gap(seg, q, obs, 2001)[0])
_tip_pose_jit = jax.jit(_tip_pose)
_point_heading_jit = jax.jit(lambda seg, q, s: (_point(seg, q, s), _heading(seg, q, s)))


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
        tip = _tip_pose_jit(segment, q)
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
    center = np.asarray(p) - radius * np.sign(f) * np.asarray(_normal(phi))
    obstacles = Obstacles(jnp.asarray(center[None, :]), jnp.asarray([radius]))
    if float(np.linalg.norm(center)) <= radius * 1.05:
        return None
    if float(_min_gap_jit(b, q, obstacles)) < -1e-12 * float(np.sum(b.L0)):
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
    :func:`planted_contact_scenario`'s suites instead (circles alone: the original suite)."""
    segment = Segment() if segment is None else segment
    rng = np.random.default_rng(seed)
    if kinds is not None:
        return [planted_contact_scenario(rng, segment, tuple(kinds), **kwargs) for _ in range(n)]
    draw = planted_arm_scenario if isinstance(segment, Arm) else planted_scenario
    return [draw(rng, segment, **kwargs) for _ in range(n)]


# --- walls, boxes and several contacts (issue 13) --------------------------------------------

PLANTED_KINDS = ("circle", "wall", "box")


@jax.jit
def _stability_many_jit(b, forces, obstacles, q, s, f):
    """:func:`_stability_jit` with every obstacle k pressed at s[k] with force f[k] [N]."""
    empty = (jnp.zeros((0,)), jnp.zeros((0, 2)))
    active = jnp.ones(s.shape, bool)
    return _stability(b, forces, obstacles, *empty, body.alpha_of(b, q), f, s, active)


def _equilibrium_with_contacts(b, forces, s, f, steps=6):
    """The equilibrium [q] of forces with contact forces f [N] normal to the backbone at arm
    coordinates s, the contact forces stepped up from the free shape; and its residual."""
    F = jnp.asarray(forces)
    alpha = _arc_modes(b, F)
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
            n_out = np.sign(f_k) * np.asarray(_normal(phi))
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
        if float(_min_gap_jit(segment, q, obstacles)) < -1e-12 * scale:
            continue
        if not _stable(segment, forces, obstacles, q, s, f):
            continue
        dist = _arc_distance(segment, force_max, tip)
        if dist < arc_margin:
            continue
        return PlantedScenario(problem, forces, np.asarray(q), s, f, dist)
    raise RuntimeError(f"no planted {kinds} scenario kept in {max_tries} tries")


# --- arms ---------------------------------------------------------------------------------------


@jax.jit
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


_arm_geometry_jit = jax.jit(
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
        alpha0 = _arc_modes(arm, F)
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
