"""Executability of a schedule: the forward statics follows it step by step from rest, and
the naive ramp as the baseline."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._core.jit import jit, quick
from .._core.tolerances import Tolerances
from ..contact.shapes import min_gap_jit
from ..model import body
from ..planning.formulation import (
    force_max,
)
from ..planning.problem import PlanningProblem, PlanStatus
from ..planning.result import PlanResult
from ..statics.kernel import statics_map
from ..statics.solve import StaticsSolution, check_inputs, solve_statics, to_solution
from ..statics.status import StaticsStatus
from .result import TrajectoryVerification

DEFAULT_STATICS_CHECK = 40  # check points per obstacle of the verifying statics


def _start_state(problem: PlanningProblem, start, n_check: int):
    """(forces [N], q, contacts [(s, force [N], obstacle)]) of the start, checked."""
    seg = problem.segment
    L0 = float(body.length_scale(seg))
    if start is None:
        forces = np.zeros(body.force_shape(seg))
        q = np.asarray(body.assemble(seg, jnp.zeros(body.n_alpha(seg)), body.lengths(seg, forces)))
        if problem.obstacles.count:
            g = float(min_gap_jit(seg, jnp.asarray(q), problem.obstacles, 1001)[0])
            if g < 0.0:
                raise ValueError(
                    f"the arm at rest (straight, no pressure) penetrates an obstacle ({-g:.3g} m "
                    "deep): give another start"
                )
        return forces, q, []
    if isinstance(start, PlanResult):
        if start.status != PlanStatus.SOLVED:
            raise ValueError(
                f"start: a PlanResult must be solved to serve as a start, got status "
                f"{start.status.name.lower()}"
            )
        forces, q = np.asarray(start.forces, float), np.asarray(start.q, float)
        contacts = [(c.s, c.force, c.obstacle) for c in start.contacts]
    elif isinstance(start, StaticsSolution):
        if start.status != StaticsStatus.SOLVED:
            raise ValueError(
                f"start: the StaticsSolution is not an equilibrium ({start.status.name.lower()})"
            )
        q = np.asarray(start.q, float)
        contacts = start.contacts
        forces = _forces_of(seg, q, contacts)
    else:
        raise TypeError(
            f"start must be None (rest), a StaticsSolution or a solved PlanResult, got "
            f"{type(start).__name__}"
        )
    fmax = np.broadcast_to(np.asarray(force_max(problem)), body.force_shape(seg))
    if np.any(forces < -1e-9 * fmax) or np.any(forces > fmax * (1 + 1e-9)):
        raise ValueError(
            f"start: its actuator forces {np.round(forces, 6).tolist()} N lie outside "
            f"[0, force_max]: it is not an equilibrium these actuators can hold"
        )
    forces = np.clip(forces, 0.0, fmax)
    sol = solve_statics(seg, forces, problem.obstacles, q0=q, n_check=n_check)
    moved = shape_deviation(seg, sol.q, q)
    if sol.status != StaticsStatus.SOLVED or not sol.stable or moved > 1e-6 * L0:
        why = sol.reason or f"the statics from it moves by {moved:.3g} m"
        raise ValueError(
            f"start: not a stable equilibrium of its forces among the problem's obstacles ({why})"
        )
    return forces, q, contacts


def _forces_of(seg, q, contacts) -> np.ndarray:
    """The actuator forces [N] that hold q with these contacts (main-text model): the length
    gives N_a1 + N_a2 = k_axial (L - L0), the turn row gives M_a = d (N_a2 - N_a1)."""
    qj = jnp.asarray(q, dtype=float)
    s = jnp.asarray([c[0] for c in contacts], dtype=float)
    f = jnp.asarray([c[1] for c in contacts], dtype=float)
    zero = jnp.zeros(body.force_shape(seg))
    r = body.equilibrium_residual(seg, qj, zero, s, f, jnp.zeros((0,)), jnp.zeros((0, 2)))
    m_a = -np.asarray(r)[body.turn_index(seg)]
    Q = np.atleast_2d(np.asarray(q, float))
    total = np.atleast_1d(seg.k_axial) * (Q[:, -1] - np.atleast_1d(seg.L0))
    diff = m_a / np.atleast_1d(seg.d)
    forces = 0.5 * np.stack([total - diff, total + diff], axis=1)
    return forces if body.is_arm(seg) else forces[0]


BACKBONE_SAMPLES = 41  # per module, for the deviation between two shapes


def _max_distance(seg, q_a, q_b):
    s = jnp.linspace(0.0, float(body.span(seg)), BACKBONE_SAMPLES * body.n_modules(seg))
    return jnp.max(jnp.linalg.norm(body.points(seg, q_a, s) - body.points(seg, q_b, s), axis=1))


def shape_deviations(seg, q_a, q_b) -> np.ndarray:
    """The largest distance [m] between the backbones of each pair of shapes (rows of q_a and
    q_b), in one compiled call."""
    q_a, q_b = jnp.asarray(q_a, dtype=float), jnp.asarray(q_b, dtype=float)
    return np.asarray(_deviations_jit(seg, q_a, q_b))


def shape_deviation(seg, q_a, q_b) -> float:
    """The largest distance [m] between the backbones of two shapes."""
    return float(
        shape_deviations(seg, np.asarray(q_a, float)[None], np.asarray(q_b, float)[None])[0]
    )


@quick
def _follow_map(seg, forces, obstacles, load_sigma, load, alpha0, n_check):
    """:func:`smoothcurve.statics.solve._statics_map`, compiled as a check that runs once a plan
    (:func:`smoothcurve._core.jit.quick`): the map of ``solve_statics_batch`` compiles with
    XLA's full
    optimisation for batches that run long."""
    return statics_map(seg, forces, obstacles, load_sigma, load, alpha0, n_check)


def follow(seg, forces, obstacles, q_prev, n_check) -> list:
    """The forward statics of each row of ``forces`` [N], started from the matching row of
    ``q_prev``: one compiled ``lax.map`` (the kernel of :func:`solve_statics_batch`), kept in
    the package's compile cache."""
    forces, obs, ls, lf, _ = check_inputs(seg, forces, obstacles, None, None, n_check, True)
    alpha0 = np.stack([np.asarray(body.alpha_of(seg, jnp.asarray(qk))) for qk in q_prev])
    out = dict(_cache.call(_follow_map, seg, forces, obs, ls, lf, alpha0, n_check=n_check))
    out["follower"] = False
    return [to_solution(out, i) for i in range(forces.shape[0])]


def prefetch_follow(seg, obstacles, n_steps: int, n_check: int = DEFAULT_STATICS_CHECK) -> None:
    """Start compiling :func:`follow` of ``n_steps`` steps in the background."""
    zeros = np.zeros((n_steps, *body.force_shape(seg)))
    forces, obs, ls, lf, alpha0 = check_inputs(seg, zeros, obstacles, None, None, n_check, True)
    _cache.prefetch(
        _follow_map, (seg, forces, obs, ls, lf, np.asarray(alpha0)), {"n_check": n_check}
    )


def check_executable(
    problem: PlanningProblem,
    forces,
    q,
    tolerances: Tolerances = Tolerances(),  # noqa: B008
    n_check: int = DEFAULT_STATICS_CHECK,
) -> TrajectoryVerification:
    """Is the schedule (forces [N] and shapes, K + 1 rows, row 0 the start) executable?

    For every step k >= 1, the forward statics of step k's forces, started from step k - 1's
    shape, must solve, be stable, and land within ``tolerances.verify_position`` of the arm's
    rest length of step k's shape at every backbone point. The K statics are independent given
    the planned shapes: one compiled call (:func:`solve_statics_batch`).
    """
    seg = problem.segment
    forces, q = np.asarray(forces, float), np.asarray(q, float)
    sols = follow(seg, forces[1:], problem.obstacles, q[:-1], n_check)
    tol_m = tolerances.verify_position * float(body.length_scale(seg))
    dev = shape_deviations(seg, np.stack([np.asarray(s.q) for s in sols]), q[1:])
    solved = np.array([s.status == StaticsStatus.SOLVED for s in sols])
    stable = np.array([bool(s.stable) for s in sols])
    return verification_of(dev, solved, stable, [s.status.name.lower() for s in sols], tol_m)


def verification_of(dev, solved, stable, names, tol_m: float) -> TrajectoryVerification:
    """The verdict of a schedule's forward statics: per step k = 1..K its deviation [m] from
    the planned shape, whether the statics solved and found it stable, the statuses' names;
    the first step that fails, and how ("statics failed", "jumped" beyond ``tol_m`` [m], or
    "unstable")."""
    dev, solved, stable = np.asarray(dev), np.asarray(solved), np.asarray(stable)
    bad = ~solved | (dev > tol_m) | ~stable
    first = int(np.argmax(bad)) + 1 if bad.any() else None
    if first is None:
        failure = ""
    elif not solved[first - 1]:
        failure = "statics failed"
    elif dev[first - 1] > tol_m:
        failure = "jumped"
    else:
        failure = "unstable"
    return TrajectoryVerification(
        deviation=dev,
        stable=stable & solved,
        statics_status=list(names),
        tolerance=tol_m,
        executable=first is None,
        first_failure=first,
        failure=failure,
    )


@dataclasses.dataclass(frozen=True)
class RampResult:
    """The naive schedule: the forces ramped linearly from the start's to a plan's, the arm
    followed step by step with the forward statics (each step from the previous step's
    statics answer, as the arm would do).

    Attributes:
        forces: (K + 1, ...) [N]; q: (K + 1, ...) the statics' shapes (row 0 the start).
        tip_pose: (K + 1, 3). stable: (K,) per step k = 1..K.
        final_deviation: largest distance [m] of the last shape from the plan's shape.
        executable: every step solved and stable, and the last shape is the plan's (within
            ``Tolerances.verify_position`` of the rest length).
        reason: why not ("" when executable).
    """

    forces: np.ndarray
    q: np.ndarray
    tip_pose: np.ndarray
    stable: np.ndarray
    final_deviation: float
    executable: bool
    reason: str


def naive_ramp(
    problem: PlanningProblem,
    final: PlanResult,
    n_steps: int,
    *,
    start=None,
    tolerances: Tolerances = Tolerances(),  # noqa: B008
    n_check: int = DEFAULT_STATICS_CHECK,
) -> RampResult:
    """Plan the final shape, then ramp the forces linearly from the start's: does the arm get
    there? Every step is solved by :func:`solve_statics` from the previous step's answer."""
    _check_steps(n_steps)
    if not isinstance(final, PlanResult) or final.status != PlanStatus.SOLVED:
        raise ValueError("final must be a solved PlanResult (the shape the ramp aims for)")
    seg = problem.segment
    f0, q0, _ = _start_state(problem, start, n_check)
    f1 = np.asarray(final.forces, float)
    forces = [f0 + (f1 - f0) * k / n_steps for k in range(n_steps + 1)]
    qs, tips, stable = [q0], [np.asarray(body.tip_pose(seg, jnp.asarray(q0)))], []
    reason = ""
    for k in range(1, n_steps + 1):
        sol = solve_statics(seg, forces[k], problem.obstacles, q0=qs[-1], n_check=n_check)
        qs.append(np.asarray(sol.q))
        tips.append(np.asarray(sol.tip_pose))
        stable.append(bool(sol.stable))
        if not reason and not sol.stable:
            reason = f"step {k}: the statics fails or is unstable ({sol.reason})"
    tol_m = tolerances.verify_position * float(body.length_scale(seg))
    dev = shape_deviation(seg, qs[-1], final.q)
    if not reason and dev > tol_m:
        reason = (
            f"the ramped arm ends {dev:.3g} m from the planned shape: it meets an obstacle on "
            "the wrong side or takes another branch"
        )
    return RampResult(
        forces=np.stack(forces),
        q=np.stack(qs),
        tip_pose=np.stack(tips),
        stable=np.asarray(stable),
        final_deviation=dev,
        executable=reason == "",
        reason=reason,
    )


_deviations_jit = jit(jax.vmap(_max_distance, in_axes=(None, 0, 0)))


def _check_steps(n_steps):
    if not isinstance(n_steps, int) or isinstance(n_steps, bool) or n_steps < 1:
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
