"""Planted planning scenarios (issue 4): targets that are reachable with contact and not without.

1. Random actuator forces and a contact force at a random sigma; Newton solves the equilibrium.
2. A circle is placed tangent to the backbone at the contact, on the side the force comes from.
3. The scenario is kept only if the whole backbone clears the circle and no contact-free arc
   (contact-free equilibria are arcs in the default model) comes within ``arc_margin`` of its
   tip pose.
4. The planted tip pose is the target.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ._energy import _normal, _static_residual
from ._kinematics import _heading, _point, _tip_pose
from ._obstacles import Obstacles, min_gap
from ._planning import PlanningProblem
from ._segment import Segment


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
        force_dir = np.sign(f) * np.asarray(_normal(phi))
        center = np.asarray(p) - radius * force_dir
        obstacles = Obstacles(jnp.asarray(center[None, :]), jnp.asarray([radius]))
        if float(np.linalg.norm(center)) <= radius * 1.05:
            continue
        if float(_min_gap_jit(segment, q, obstacles)) < -1e-12 * float(segment.L0):
            continue
        tip = np.asarray(_tip_pose_jit(segment, q))
        dist = arc_pose_distance(segment, force_max, tip)
        if dist < arc_margin:
            continue
        problem = PlanningProblem(
            segment=segment,
            target=jnp.asarray(tip),
            obstacles=obstacles,
            force_max=force_max,
            contact_force_max=contact_force_max,
        )
        return PlantedScenario(problem, forces, np.asarray(q), sigma_c, f, dist)
    raise RuntimeError(f"no planted scenario kept in {max_tries} tries")


def planted_suite(n: int, seed: int = 0, segment: Segment | None = None, **kwargs):
    """``n`` planted scenarios from a fixed seed (the reference segment by default)."""
    segment = Segment() if segment is None else segment
    rng = np.random.default_rng(seed)
    return [planted_scenario(rng, segment, **kwargs) for _ in range(n)]
