"""Quasi-static trajectories (model.md §10): a schedule of actuator forces, step by step, that
the arm can follow from its start to a shape plan's target, proved with the forward statics.

A schedule is steps k = 0..K. Step 0 is the start (by default the unpressurised arm at rest).
Every step k >= 1 is a contact-implicit equilibrium with every condition of a shape plan
(equilibrium, length, non-penetration, repulsion, complementarity: the planner's own rows,
:func:`smoothcurve.planning.plan._equalities` and ``_inequalities``), each actuator moves by at
most ``max_force_step`` [N] a step, and the last step reaches the target. The schedule is
*executable* when, for every k, the forward statics started from step k - 1's shape with step
k's forces lands on step k's shape (within ``Tolerances.verify_position`` of the arm's length,
at every backbone point) and finds it stable: no snap-through, no jump to another branch.

Method, for one start (batched over starts; every step's physics is the planner's, for one
configuration):

1. :func:`smoothcurve.plan` gives shape plans of the target (their forces and shapes).
2. A start draws a reference path in force space: from the start's forces through a random
   via point (none for the first start: the straight ramp) to one of the solved plans' forces,
   at an equal step in every step (within the rate limit where one is set), its shapes
   blending from the contact-free arcs of those forces to the plan's shape.
3. The steps are solved in order (a ``lax.scan``): step k is the planner's NLP in z = [u, f, c,
   y, alpha] (same equality and inequality rows, same stage schedule of relaxed then exact
   complementarity), started from step k - 1's answer, with the rate limit as bounds on u
   around step k - 1's forces. Its cost tracks the reference forces and (weakly) shapes and
   penalises the change of shape from step k - 1, so that each step is the equilibrium next
   to the previous one, the one a local solve from there (the arm) finds. The last step has
   the planner's own cost (the target) instead of the tracking.
4. Every step is judged by the planner's :func:`smoothcurve.planning.plan._assess`; schedules that
   hold in the model are checked with the forward statics, smoothest first, until one is
   executable. The schedules run in groups, and the rest is skipped once a group holds an
   executable one. On the CPU, where the starts of a program run one after another, the first
   group is the straight ramp (both ways) to the cheapest shape of a plan of one block of
   starts; only when it falls short does the full plan run and the groups go on from there.

One NLP over all K steps at once (variables K (2M + 3m + Mn)) was the first design: the
solver's Levenberg–Marquardt steps use a dense Jacobian (one forward-mode tangent per
variable), so a step of it costs about K^2 times one step of the planner, and the steps are
coupled only through the rate limit and the smoothing. The scan keeps the planner's cost per
step and its compiled body.
"""

from __future__ import annotations

import dataclasses
import enum
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit, prng_key, quick
from .._core.tolerances import Tolerances
from ..contact.shapes import _min_gap_jit
from ..model import body
from ..planning.plan import (
    _STAGES,
    ALPHA_MAX,
    PLAN_OPTIONS,
    START_BLOCK,
    START_CHUNK,
    _assess,
    _bounds,
    _check_chunk,
    _check_n_starts,
    _chunked_vmap,
    _equalities,
    _force_max,
    _free_inequalities,
    _inequalities,
    _n_forces,
    _physical,
    _release_floating,
    _residual,
    _run,
    _unpack,
    _witness_gaps,
    _witnesses,
    plan,
)
from ..planning.problem import PlanningProblem, PlanStatus
from ..planning.result import Contact, PlanResult
from ..solver import SolverOptions, solve_constrained
from ..statics.describe import body_json, contact_json, module_rows
from ..statics.solve import (
    StaticsSolution,
    StaticsStatus,
    _arc_modes,
    _check_inputs,
    _statics_map,
    _to_solution,
    solve_statics,
)

# Weights of one step's cost (on the scaled z: u = N / force_max, alpha in rad): the reference
# forces are tracked closely, its shapes weakly (they only tell the side of an obstacle), and a
# change of shape from the previous step costs a little, so that each step is the equilibrium
# next to the previous one.
TRACK_FORCE = 1e2
TRACK_SHAPE = 1e-4
SMOOTH_SHAPE = 1e-3
# The steps' budget: a step starts next to its answer (the previous step's), so it needs less
# than a plan from a random start; the last step, which reaches the target, gets the same.
TRAJECTORY_OPTIONS = dataclasses.replace(PLAN_OPTIONS, max_steps=8, max_inner_steps=8)
PATHS_PER_FINAL = 8  # starts per final plan: the ramp, three structured via points, random ones
DISTINCT = 1e-3  # scaled z: two solved plans closer than this are one final shape
VERIFY_TRIES = 8  # schedules checked with the forward statics per group, smoothest first
# with stop_early, schedules are solved in groups (the loose and close way of each path side by
# side), this many in the first and twice the one before in each next, and the rest is skipped
# once a group holds an executable one. On an accelerator a group runs as one vmap, so the first
# is one planner block (START_BLOCK): 20-31 of the first 32 schedules held in the model on every
# target of the one-module suite, and 28 of 32 on the first three-module target. On the CPU the
# schedules run one after another (_chunked_vmap), so a group costs its size: the first is the
# straight ramp to the cheapest plan, both ways (CPU_GROUP), and the program takes that many.
EARLY_GROUP = 16
CPU_GROUP = 2
VIA_SPREAD = 1.0  # via points are drawn uniformly in [0, VIA_SPREAD * force_max] per actuator
DEFAULT_STATICS_CHECK = 40  # check points per obstacle of the verifying statics


class TrajectoryStatus(enum.IntEnum):
    """Status of a trajectory (and of one start's schedule)."""

    SOLVED = 0
    NOT_REACHED = 1
    NOT_EXECUTABLE = 2
    RATE_LIMIT = 3
    PENETRATION = 4
    NOT_IN_EQUILIBRIUM = 5
    CONTACT_INVALID = 6
    NONFINITE = 7
    NOT_RUN = 8

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    TrajectoryStatus.SOLVED: "solved: an executable schedule of equilibria reaches the target",
    TrajectoryStatus.NOT_REACHED: "every step is a feasible equilibrium, but the last step misses "
    "the target beyond tolerance",
    TrajectoryStatus.NOT_EXECUTABLE: "the schedule holds in the model, but the forward statics "
    "does not follow it (see the verification's first failing step)",
    TrajectoryStatus.RATE_LIMIT: "a step changes an actuator force by more than max_force_step",
    TrajectoryStatus.PENETRATION: "a step's backbone penetrates an obstacle on the dense check",
    TrajectoryStatus.NOT_IN_EQUILIBRIUM: "a step's equilibrium residual is above tolerance",
    TrajectoryStatus.CONTACT_INVALID: "a step's contact force does not sit on its obstacle, "
    "pulls, or acts off the obstacle's normal",
    TrajectoryStatus.NONFINITE: "the solve produced NaN or infinity",
    TrajectoryStatus.NOT_RUN: "not solved: an earlier group of schedules held an executable one, "
    "so this start was not needed",
}

_FROM_PLAN = {
    PlanStatus.PENETRATION: TrajectoryStatus.PENETRATION,
    PlanStatus.NOT_IN_EQUILIBRIUM: TrajectoryStatus.NOT_IN_EQUILIBRIUM,
    PlanStatus.CONTACT_INVALID: TrajectoryStatus.CONTACT_INVALID,
    PlanStatus.NONFINITE: TrajectoryStatus.NONFINITE,
}


@dataclasses.dataclass(frozen=True)
class TrajectoryVerification:
    """The forward statics along a schedule (model.md §10).

    Step k >= 1 is solved from step k - 1's planned shape with step k's forces
    (:func:`solve_statics` with ``q0``). Arrays have one entry per step k = 1..K.

    Attributes:
        deviation: the largest distance [m] between the statics' backbone and the planned one
            (BACKBONE_SAMPLES points per module).
        stable: the statics solved and found a stable equilibrium.
        statics_status: the :class:`StaticsStatus` names.
        tolerance: the largest deviation allowed [m] (``Tolerances.verify_position`` x the
            arm's rest length).
        executable: every step lands on its planned shape and is stable.
        first_failure: the first failing step k (1-based like the steps), or None.
        failure: "jumped" (the statics lands elsewhere: snap-through or another branch),
            "unstable" (it stays, but the equilibrium is not stable), "statics failed", or "".
    """

    deviation: np.ndarray
    stable: np.ndarray
    statics_status: list
    tolerance: float
    executable: bool
    first_failure: int | None
    failure: str

    @property
    def max_deviation(self) -> float:
        return float(np.max(self.deviation)) if self.deviation.size else 0.0

    @property
    def reason(self) -> str:
        if self.executable:
            return ""
        k = self.first_failure
        if self.failure == "jumped":
            return (
                f"step {k}: the forward statics from step {k - 1}'s shape lands "
                f"{self.deviation[k - 1]:.3g} m from the planned shape (beyond "
                f"{self.tolerance:.1g} m): it jumps (snap-through or another branch)"
            )
        if self.failure == "unstable":
            return f"step {k}: the planned shape is not a stable equilibrium"
        return f"step {k}: the forward statics fails ({self.statics_status[k - 1]})"

    def to_dict(self) -> dict:
        return {
            "executable": bool(self.executable),
            "first_failure": self.first_failure,
            "failure": self.failure,
            "reason": self.reason,
            "max_deviation": self.max_deviation,
            "tolerance": self.tolerance,
            "deviation": [float(v) for v in self.deviation],
            "stable": [bool(v) for v in self.stable],
        }


@dataclasses.dataclass(frozen=True)
class TrajectoryResult:
    """The outcome of :func:`plan_trajectory`. Step 0 is the start; arrays have K + 1 rows.

    Attributes:
        problem: the :class:`PlanningProblem` (its target is the last step's).
        status: the :class:`TrajectoryStatus`: SOLVED only when the schedule is executable.
        forces: (K + 1, 2) or (K + 1, M, 2) actuator forces [N].
        q: (K + 1, n + 1) or (K + 1, M, n + 1) shapes.
        contacts: per step, a list of :class:`Contact` (module, sigma, force [N], obstacle).
        tip_pose: (K + 1, 3) tip poses [m, m, rad].
        position_error, heading_error: the last step's tip error [m], [rad].
        max_force_step: the rate limit [N per actuator per step], or None.
        verification: the :class:`TrajectoryVerification` of the schedule, or None when no
            schedule held in the model.
        plan: the :class:`PlanResult` of the target that the schedules were drawn towards
            (its ``n_starts`` says how many starts it ran: see ``plan_result`` of
            :func:`plan_trajectory`).
        starts: per start: ``status`` (TrajectoryStatus codes), ``first_failure`` (the
            failing step, 0 when none), ``smoothness`` (squared steps of q, summed).
        n_starts, n_solved: schedules (each path twice), and those holding in the model.
        n_run: schedules solved (all of them, unless ``stop_early`` skipped the rest, whose
            status is NOT_RUN).
        n_checked: schedules checked with the statics. best: the start returned.
        compile_s, solve_s, verify_s: seconds (the plan's included in compile_s and solve_s).
    """

    problem: PlanningProblem
    status: TrajectoryStatus
    forces: np.ndarray
    q: np.ndarray
    contacts: list
    tip_pose: np.ndarray
    position_error: float
    heading_error: float
    max_force_step: float | None
    verification: TrajectoryVerification | None
    plan: PlanResult
    starts: dict
    n_starts: int
    n_solved: int
    n_checked: int
    n_run: int
    best: int
    compile_s: float
    solve_s: float
    verify_s: float

    @property
    def n_steps(self) -> int:
        return self.forces.shape[0] - 1

    @property
    def first_failure(self) -> int | None:
        """The first failing step of the returned schedule (None when none fails)."""
        if self.verification is not None and not self.verification.executable:
            return self.verification.first_failure
        k = int(self.starts["first_failure"][self.best])
        return k if k > 0 and self.status != TrajectoryStatus.SOLVED else None

    @property
    def message(self) -> str:
        msg = self.status.message
        if self.status == TrajectoryStatus.NOT_EXECUTABLE and self.verification is not None:
            return f"{msg}: {self.verification.reason}"
        k = self.first_failure
        return msg if k is None else f"{msg} (step {k})"

    def times(self, dwell_s: float = 1.0) -> np.ndarray:
        """The time [s] at each step, ``dwell_s`` per step (step 0 at 0 s)."""
        return np.arange(self.n_steps + 1) * float(dwell_s)

    def summary(self) -> str:
        lines = [
            f"status: {self.status.name.lower()} ({self.message})",
            f"steps: {self.n_steps}"
            + (
                ""
                if self.max_force_step is None
                else f", at most {self.max_force_step:g} N per actuator a step"
            ),
            f"starts: {self.n_solved} of {self.n_run} solved hold in the model "
            f"({self.n_starts} in all), {self.n_checked} checked with the statics",
            f"last step tip pose: [{self.tip_pose[-1, 0]:.6f} m, {self.tip_pose[-1, 1]:.6f} m, "
            f"{self.tip_pose[-1, 2]:.6f} rad]",
            f"tip error: position {self.position_error:.3e} m, "
            f"heading {self.heading_error:.3e} rad",
        ]
        v = self.verification
        if v is not None:
            lines.append(
                "verified by forward statics: "
                + ("executable" if v.executable else f"not executable: {v.reason}")
                + f" (largest deviation {v.max_deviation:.1e} m)"
            )
        lines.append(
            f"timing: compile {self.compile_s:.2f} s, solve {self.solve_s:.2f} s, "
            f"verify {self.verify_s:.2f} s"
        )
        return "\n".join(lines)

    def to_dict(self, dwell_s: float | None = None) -> dict:
        seg = self.problem.segment
        steps = []
        for k in range(self.n_steps + 1):
            Q, F, tips = module_rows(seg, self.q[k], self.forces[k])
            steps.append(
                {
                    "step": k,
                    **({} if dwell_s is None else {"time_s": k * float(dwell_s)}),
                    "modules": [
                        {
                            "q": [float(v) for v in Q[j]],
                            "forces": {"N_a1": float(F[j, 0]), "N_a2": float(F[j, 1])},
                            "tip_pose": [float(v) for v in tips[j]],
                        }
                        for j in range(Q.shape[0])
                    ],
                    "contacts": [
                        contact_json(seg, c.s, c.force, c.obstacle) for c in self.contacts[k]
                    ],
                    "tip_pose": [float(v) for v in self.tip_pose[k]],
                }
            )
        v = self.verification
        return {
            "status": self.status.name.lower(),
            "message": self.message,
            **body_json(seg),
            "target": [float(v) for v in self.problem.target],
            "obstacles": self.problem.obstacles.to_json(),
            "tip_error": {"position": self.position_error, "heading": self.heading_error},
            "max_force_step": self.max_force_step,
            "starts": {
                "total": self.n_starts,
                "run": self.n_run,
                "solved": self.n_solved,
                "checked": self.n_checked,
                "status": [TrajectoryStatus(int(s)).name.lower() for s in self.starts["status"]],
            },
            "timing": {
                "compile_s": self.compile_s,
                "solve_s": self.solve_s,
                "verify_s": self.verify_s,
            },
            "verification": {
                "executable": False,
                "first_failure": self.first_failure,
                "max_deviation": None,
                "reason": "not run: no schedule holds in the model",
            }
            if v is None
            else v.to_dict(),
            "steps": steps,
        }


# --- one start's schedule ---------------------------------------------------------------------


def _step_residual(z, params):
    """One step's cost: the planner's (the target) on the last step, else tracking of the
    reference; and the change of shape from the previous step."""
    problem, stage, ref = params
    u, _, _, y, alpha = _unpack(problem, z)
    final = ref["final"]
    track = jnp.concatenate(
        [
            jnp.sqrt(ref["track"]) * (u - ref["u"]),
            jnp.sqrt(TRACK_SHAPE) * (alpha - ref["alpha"]),
        ]
    )
    return jnp.concatenate(
        [
            final * _residual(z, (problem, stage)),
            (1.0 - final) * jnp.sqrt(problem.weights.beta1) * y,
            (1.0 - final) * track,
            jnp.sqrt(SMOOTH_SHAPE) * (alpha - ref["alpha_prev"]),
        ]
    )


def _planner_rows(fn):
    """A planner row function of ``(z, (problem, stage))`` taking this module's params."""
    return lambda z, params: fn(z, params[:2])


PREDICTOR_STEPS = 8


def _predicted(problem, z):
    """The start of a step: the previous shape moved by Newton on the equilibrium rows to the
    new forces, the contact forces and places held, and each idle contact (force 0) moved to
    where the backbone comes closest to an obstacle. Without the latter an idle contact drifts
    (nothing holds it in free steps), and when the arm reaches the obstacle the solve would
    rather undo the new forces (they are free variables too) than find the contact."""
    seg = problem.segment
    u, f, c, y, alpha = _unpack(problem, z)
    forces, _, cs, cf = _physical(problem, z)
    L = body.lengths(seg, forces)

    def residual(a):
        q = body.assemble(seg, a, L)
        r = body.equilibrium_residual(seg, q, forces, cs, cf, jnp.zeros((0,)), jnp.zeros((0, 2)))
        return r / body.moment_scale(seg)

    def newton(_, a):
        step = jnp.linalg.solve(jax.jacfwd(residual)(a), residual(a))
        return a - jnp.clip(jnp.nan_to_num(step), -0.5, 0.5)

    moved = jax.lax.fori_loop(0, PREDICTOR_STEPS, newton, alpha)
    ok = jnp.all(jnp.isfinite(moved)) & (jnp.max(jnp.abs(residual(moved))) < 1e-6)
    alpha = jnp.where(ok, jnp.clip(moved, -ALPHA_MAX, ALPHA_MAX), alpha)
    if problem.obstacles.count:
        # an idle contact waits where the backbone comes closest to an obstacle (the lowest
        # gap minima first): there it can take up the load when the arm arrives
        q = body.assemble(seg, alpha, L)
        order = jnp.argsort(_witness_gaps(problem, q))
        s_w = jnp.resize(_witnesses(problem, q)[order], c.shape)
        c = jnp.where(f == 0.0, s_w, c)
    return jnp.concatenate([u, f, c, y, alpha])


def _solve_step(problem, z_prev, ref, du, contact: bool, options: SolverOptions):
    """Step k: the planner's NLP from the previous step's answer ``z_prev``, the rate limit as
    bounds on u (``du`` per actuator, in u units), the stage schedule of :func:`_solve_one`."""
    m, a = problem.n_contacts, _n_forces(problem)
    keep = jnp.ones_like(z_prev) if contact else jnp.ones_like(z_prev).at[a : a + m].set(0.0)
    # the witness rows (each obstacle's gap at its gap minimum) on every step: a step that
    # grazes an obstacle between the check points is as unusable as one that misses the target
    ineq = _free_inequalities if problem.obstacles.count else _inequalities

    def masked(fn):
        return fn if contact else (lambda z, p: fn(z * keep, p))

    u_prev = z_prev[:a]
    rate_lo, rate_hi = jnp.maximum(u_prev - du, 0.0), jnp.minimum(u_prev + du, 1.0)
    plain = z_prev.at[:a].set(jnp.clip(ref["u"], rate_lo, rate_hi))
    x0 = jnp.where(ref["predict"] > 0, _predicted(problem, plain), plain)

    def stage(z, s):
        lower, upper = _bounds(problem, contact, s[1])
        lower, upper = lower.at[:a].set(rate_lo), upper.at[:a].set(rate_hi)
        sol = solve_constrained(
            masked(_step_residual),
            jnp.clip(z, lower, upper),
            (problem, {"heuristics": s[0] * ref["final"]}, ref),
            eq=masked(_planner_rows(_equalities)),
            ineq=masked(_planner_rows(ineq)),
            lower=lower,
            upper=upper,
            options=options,
        )
        sol = dataclasses.replace(sol, x=sol.x * keep)
        return sol.x, sol

    _, sols = jax.lax.scan(stage, x0, jnp.asarray(_STAGES))
    sol = jax.tree_util.tree_map(lambda v: v[-1], sols)
    if contact:
        sol = dataclasses.replace(sol, x=_release_floating(problem, sol.x))
    return sol


def _schedule(problem, z_start, du, ref, contact: bool, tol: Tolerances, options):
    """One start: the steps in order (a scan), each judged by the planner's :func:`_assess`.

    ``ref``: the reference path, arrays with one row a step k = 1..K (``u``, ``alpha``) and
    ``final`` (1 on the last step)."""
    n_steps = ref["u"].shape[0]

    def step(z_prev, r):
        _, _, _, _, alpha_prev = _unpack(problem, z_prev)
        sol = _solve_step(problem, z_prev, dict(r, alpha_prev=alpha_prev), du, contact, options)
        return sol.x, sol

    final = (jnp.arange(n_steps) == n_steps - 1).astype(z_start.dtype)
    _, sols = jax.lax.scan(step, z_start, dict(ref, final=final))
    out = jax.vmap(lambda s: _assess(problem, s, tol))(sols)
    out["z"] = sols.x
    return out


def _schedules(problem, z_start, du, refs, contact, tol, options, chunk=START_CHUNK):
    def one(ref):
        return _schedule(problem, z_start, du, ref, contact, tol, options)

    return _chunked_vmap(one, refs, chunk)


_schedules_jit = jit(_schedules, static_argnames=("contact", "tol", "options", "chunk"))


# --- the reference paths ---------------------------------------------------------------------


def _z_of(problem: PlanningProblem, forces, q, contacts) -> np.ndarray:
    """The planner's scaled z of one equilibrium: forces [N], q, contacts (s, force [N])."""
    seg = problem.segment
    m = problem.n_contacts
    u = np.ravel(np.asarray(forces, float) / np.asarray(_force_max(problem)))
    f, c = np.zeros(m), np.full(m, 0.5 * body.span(seg))
    for i, (s, force) in enumerate(contacts[:m]):
        f[i], c[i] = force / problem.contact_force_max, s
    alpha = np.asarray(body.alpha_of(seg, jnp.asarray(q, dtype=float)))
    return np.concatenate([u, f, c, np.zeros(m), alpha])


def _reference_paths(problem, z_start, finals, n_starts, n_steps, du, rng):
    """One reference path per start: forces from the start's through a via point (none for the
    first start of each final plan: the straight ramp; then the structured ones of
    :func:`_via`, then random) to a final plan's, an equal L-inf step in every step; shapes
    from the arcs of those forces to the final plan's shape.

    A via point whose path needs more than ``du`` a step is pulled towards the straight line
    until it fits. Returns dict(u (n_starts, K, a), alpha (n_starts, K, n)) and the index of
    the final plan of each start."""
    seg = problem.segment
    a = _n_forces(problem)
    n_alpha = body.n_alpha(seg)
    fmax = np.broadcast_to(np.asarray(_force_max(problem)), body.force_shape(seg)).ravel()
    u0 = z_start[:a]
    t = np.arange(1, n_steps + 1) / n_steps
    us, alphas, which = [], [], []
    for i in range(n_starts):
        j = i % len(finals)
        u1, alpha1 = finals[j][:a], finals[j][-n_alpha:]
        kind = i // len(finals)
        via = None if kind == 0 else _via(u0, u1, kind, rng)
        for shrink in (1.0, 0.5, 0.25, 0.0):
            if via is None or shrink == 0.0:
                knots = np.stack([u0, u1])
            else:
                mid = 0.5 * (u0 + u1)
                knots = np.stack([u0, mid + shrink * (via - mid), u1])
            legs = np.abs(np.diff(knots, axis=0)).max(axis=1)
            if legs.sum() / n_steps <= np.min(du) * (1.0 - 1e-9) or shrink == 0.0:
                break
        arc = np.concatenate([[0.0], np.cumsum(legs)])
        arc = arc / arc[-1] if arc[-1] > 0 else np.linspace(0.0, 1.0, arc.size)
        u_path = np.stack([np.interp(t, arc, knots[:, d]) for d in range(a)], axis=1)
        forces = u_path.reshape((n_steps, *body.force_shape(seg))) * fmax.reshape(
            body.force_shape(seg)
        )
        arcs = np.asarray(_arc_modes_path(seg, jnp.asarray(forces)))
        w = t[:, None] ** 2  # the plan's shape weighs in towards the end
        us.append(u_path)
        alphas.append((1.0 - w) * arcs + w * alpha1)
        which.append(j)
    return dict(u=np.stack(us), alpha=np.stack(alphas)), np.asarray(which)


def _via(u0, u1, kind: int, rng) -> np.ndarray:
    """The via point of path ``kind`` >= 1 (u units, a flat (2M,) vector): 1 extends first
    (both actuators of a module to the smaller of their final values), 2 moves the larger
    actuator of each module first, 3 the smaller one first; then random, uniform in
    [0, VIA_SPREAD] per actuator."""
    pair0, pair1 = u0.reshape(-1, 2), u1.reshape(-1, 2)
    larger = pair1 == pair1.max(axis=1, keepdims=True)
    if kind == 1:
        return np.repeat(pair1.min(axis=1), 2)
    if kind == 2:
        return np.where(larger, pair1, pair0).ravel()
    if kind == 3:
        return np.where(larger, pair0, pair1).ravel()
    return rng.uniform(0.0, VIA_SPREAD, u0.shape[0])


def _both_ways(refs: dict, n_steps: int) -> dict:
    """Every reference path twice: first followed loosely (forces tracked with weight 1, each
    step started from the previous shape), so that the solve may trade the reference forces
    for a nearby branch; then closely (weight TRACK_FORCE, each step started from the
    predictor :func:`_predicted`), so that the arm keeps to the reference forces."""
    n = refs["u"].shape[0]
    out = {k: np.concatenate([v, v]) for k, v in refs.items()}
    ones = np.ones((n, n_steps))
    out["track"] = np.concatenate([ones, TRACK_FORCE * ones])
    out["predict"] = np.concatenate([0.0 * ones, ones])
    return out


_arc_modes_path = jit(jax.vmap(_arc_modes, in_axes=(None, 0)))


# --- the start -------------------------------------------------------------------------------


def _start_state(problem: PlanningProblem, start, n_check: int):
    """(forces [N], q, contacts [(s, force [N], obstacle)]) of the start, checked."""
    seg = problem.segment
    L0 = float(body.length_scale(seg))
    if start is None:
        forces = np.zeros(body.force_shape(seg))
        q = np.asarray(body.assemble(seg, jnp.zeros(body.n_alpha(seg)), body.lengths(seg, forces)))
        if problem.obstacles.count:
            g = float(_min_gap_jit(seg, jnp.asarray(q), problem.obstacles, 1001)[0])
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
    fmax = np.broadcast_to(np.asarray(_force_max(problem)), body.force_shape(seg))
    if np.any(forces < -1e-9 * fmax) or np.any(forces > fmax * (1 + 1e-9)):
        raise ValueError(
            f"start: its actuator forces {np.round(forces, 6).tolist()} N lie outside "
            f"[0, force_max]: it is not an equilibrium these actuators can hold"
        )
    forces = np.clip(forces, 0.0, fmax)
    sol = solve_statics(seg, forces, problem.obstacles, q0=q, n_check=n_check)
    moved = _deviation(seg, sol.q, q)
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


# --- executability ----------------------------------------------------------------------------

BACKBONE_SAMPLES = 41  # per module, for the deviation between two shapes


def _max_distance(seg, q_a, q_b):
    s = jnp.linspace(0.0, float(body.span(seg)), BACKBONE_SAMPLES * body.n_modules(seg))
    return jnp.max(jnp.linalg.norm(body.points(seg, q_a, s) - body.points(seg, q_b, s), axis=1))


_deviations_jit = jit(jax.vmap(_max_distance, in_axes=(None, 0, 0)))


def _deviations(seg, q_a, q_b) -> np.ndarray:
    """The largest distance [m] between the backbones of each pair of shapes (rows of q_a and
    q_b), in one compiled call."""
    q_a, q_b = jnp.asarray(q_a, dtype=float), jnp.asarray(q_b, dtype=float)
    return np.asarray(_deviations_jit(seg, q_a, q_b))


def _deviation(seg, q_a, q_b) -> float:
    """The largest distance [m] between the backbones of two shapes."""
    return float(_deviations(seg, np.asarray(q_a, float)[None], np.asarray(q_b, float)[None])[0])


@quick
def _follow_map(seg, forces, obstacles, load_sigma, load, alpha0, n_check):
    """:func:`smoothcurve.statics.solve._statics_map`, compiled as a check that runs once a plan
    (:func:`smoothcurve._core.jit.quick`): the map of ``solve_statics_batch`` compiles with
    XLA's full
    optimisation for batches that run long."""
    return _statics_map(seg, forces, obstacles, load_sigma, load, alpha0, n_check)


_follow_map_jit = jit(_follow_map, static_argnums=6)


def _follow(seg, forces, obstacles, q_prev, n_check) -> list:
    """The forward statics of each row of ``forces`` [N], started from the matching row of
    ``q_prev``: one compiled ``lax.map`` (the kernel of :func:`solve_statics_batch`)."""
    forces, obs, ls, lf, _ = _check_inputs(seg, forces, obstacles, None, None, n_check, True)
    alpha0 = jnp.asarray(
        np.stack([np.asarray(body.alpha_of(seg, jnp.asarray(qk))) for qk in q_prev])
    )
    out = dict(_follow_map_jit(seg, forces, obs, ls, lf, alpha0, n_check))
    out["follower"] = False
    return [_to_solution(out, i) for i in range(forces.shape[0])]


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
    sols = _follow(seg, forces[1:], problem.obstacles, q[:-1], n_check)
    tol_m = tolerances.verify_position * float(body.length_scale(seg))
    dev = _deviations(seg, np.stack([np.asarray(s.q) for s in sols]), q[1:])
    solved = np.array([s.status == StaticsStatus.SOLVED for s in sols])
    stable = np.array([bool(s.stable) for s in sols])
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
        statics_status=[s.status.name.lower() for s in sols],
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
    dev = _deviation(seg, qs[-1], final.q)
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


# --- the public entry point ---------------------------------------------------------------------


def _check_steps(n_steps):
    if not isinstance(n_steps, int) or isinstance(n_steps, bool) or n_steps < 1:
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")


def _check_rate(max_force_step):
    if max_force_step is None:
        return None
    v = float(max_force_step)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"max_force_step must be > 0 N per actuator per step, got {v!r}")
    return v


def plan_trajectory(
    problem: PlanningProblem,
    key,
    n_starts: int = 64,
    n_steps: int = 20,
    *,
    start=None,
    max_force_step: float | None = None,
    tolerances: Tolerances = Tolerances(),  # noqa: B008
    options: SolverOptions | None = None,
    plan_result: PlanResult | None = None,
    tries: int = VERIFY_TRIES,
    n_check: int = DEFAULT_STATICS_CHECK,
    chunk: int = START_CHUNK,
    stop_early: bool = True,
) -> TrajectoryResult:
    """Plan a quasi-static schedule of forces from ``start`` to ``problem.target`` (§10).

    Args:
        problem: the :class:`PlanningProblem` (segment or arm, obstacles, target, bounds).
        key: a ``jax.random`` key or an int seed (the same key gives the same result).
        n_starts: reference paths tried, >= 1 (the target's plan runs as many starts).
        n_steps: K, the steps after the start, >= 1 (static: each K compiles once).
        start: None (the unpressurised arm at rest), a :class:`StaticsSolution` or a solved
            :class:`PlanResult` of the problem's arm among its obstacles; it must be a stable
            equilibrium there.
        max_force_step: the actuator rate ΔN [N per actuator per step]; None: no limit.
        tolerances: what counts as solved (every step) and executable
            (``verify_position``).
        options: the solver settings of every step (default ``TRAJECTORY_OPTIONS``).
        plan_result: a solved plan of the target to aim for (default: :func:`plan` with
            ``n_starts`` starts, unverified; on the CPU with ``stop_early``, a plan of
            ``START_BLOCK`` starts first, whose first group is kept when it holds an
            executable schedule).
        tries: schedules checked with the forward statics, smoothest first, in each group
            (so whenever ``stop_early=False`` finds an executable schedule among the ``tries``
            smoothest of all, its group finds it, or an earlier group another one).
        n_check: check points per obstacle of the verifying statics.
        chunk: starts solved at once (see :func:`plan`).
        stop_early: solve the schedules in groups (``CPU_GROUP`` of them on the CPU,
            ``EARLY_GROUP`` elsewhere, then each group twice the one before) and stop after
            the first group that holds an executable one (the rest: NOT_RUN); False solves
            all of them (full per-start statistics) and checks the smoothest of all.

    Returns:
        A :class:`TrajectoryResult`; SOLVED only when its schedule is executable.
    """
    _check_n_starts(n_starts)
    _check_steps(n_steps)
    _check_chunk(chunk)
    rate = _check_rate(max_force_step)
    if not isinstance(problem, PlanningProblem):
        raise TypeError(f"problem must be a PlanningProblem, got {type(problem).__name__}")
    if problem.segment.follower_force:
        raise NotImplementedError(
            "trajectories need the main-text model (follower_force=False): the follower "
            "statics among obstacles cannot be traced"
        )
    if options is not None and not isinstance(options, SolverOptions):
        raise TypeError(f"options must be a SolverOptions, got {type(options).__name__}")
    seg = problem.segment
    key = prng_key(key) if isinstance(key, int) else key
    f_start, q_start, c_start = _start_state(problem, start, n_check)
    contact = problem.obstacles.count > 0
    static = dict(contact=contact, tol=tolerances, options=options or TRAJECTORY_OPTIONS,
                  chunk=chunk)  # fmt: skip
    start_state = (f_start, q_start, c_start)
    check = dict(rate=rate, tries=tries, tolerances=tolerances, n_check=n_check)
    cpu = jax.default_backend() == "cpu"
    groups = _groups(
        2 * n_starts, (CPU_GROUP if cpu else EARLY_GROUP) if stop_early else 2 * n_starts
    )

    def search(plan_result, groups):
        z_start, du, refs = _references(
            problem, key, plan_result, f_start, q_start, c_start, n_starts, n_steps, rate
        )
        fixed = (problem, jnp.asarray(z_start), jnp.asarray(du))
        return _search(problem, fixed, refs, static, start_state, groups, check)

    if plan_result is not None and not isinstance(plan_result, PlanResult):
        raise TypeError("plan_result must be a PlanResult")
    found, spent = None, np.zeros(3)  # compile, solve, verify [s] of a preview that fell short
    if plan_result is None and cpu and stop_early and n_starts > START_BLOCK:
        # on the CPU, a plan of one block first: the ramp to its cheapest shape often suffices
        # (its steps cost a sixteenth of the 64-start plan's), else the full plan follows
        quick = plan(problem, key, START_BLOCK, verify=False, chunk=chunk, model="global")
        found = search(quick, [(0, CPU_GROUP)])
        if found["verification"] is not None and found["verification"].executable:
            plan_result = quick
        else:
            spent += [quick.compile_s, quick.solve_s, 0.0]
            spent += [found["compile_s"], found["solve_s"], found["verify_s"]]
            found = None
    if plan_result is None:
        plan_result = plan(problem, key, n_starts, verify=False, chunk=chunk, model="global")
    if found is None:
        found = search(plan_result, groups)
    out, starts, checked = found["out"], found["starts"], found["checked"]
    best, verification = found["best"], found["verification"]
    compile_s = plan_result.compile_s + found["compile_s"] + spent[0]
    solve_s = plan_result.solve_s + found["solve_s"] + spent[1]
    verify_s = found["verify_s"] + spent[2]
    total = 2 * n_starts
    n_run = out["status"].shape[0]
    starts = _with_not_run(starts, total - n_run)
    n_checked = len(checked)
    if best is None:
        best = _closest(out, starts)
        status = TrajectoryStatus(int(starts["status"][best]))
    else:
        status = (
            TrajectoryStatus.SOLVED if verification.executable else TrajectoryStatus.NOT_EXECUTABLE
        )
    forces, q = _with_start(out, best, f_start, q_start)
    contacts = [_contacts(seg, c_start, is_start=True)] + [
        _contacts(seg, (out["contact_sigma"][best, k], out["contact_force"][best, k],
                        out["contact_obstacle"][best, k], out["contact_active"][best, k]))
        for k in range(n_steps)
    ]  # fmt: skip
    tips = np.concatenate([np.asarray(body.tip_pose(seg, jnp.asarray(q_start)))[None],
                           out["tip"][best]])  # fmt: skip
    return TrajectoryResult(
        problem=problem,
        status=status,
        forces=forces,
        q=q,
        contacts=contacts,
        tip_pose=tips,
        position_error=float(out["position_error"][best, -1]),
        heading_error=float(out["heading_error"][best, -1]),
        max_force_step=rate,
        verification=verification,
        plan=plan_result,
        starts=starts,
        n_starts=2 * n_starts,
        n_solved=int(np.sum(starts["model_ok"])),
        n_checked=n_checked,
        n_run=n_run,
        best=best,
        compile_s=compile_s,
        solve_s=solve_s,
        verify_s=verify_s,
    )


def _search(problem, fixed, refs, static, start_state, groups, check) -> dict:
    """Solve the schedules of ``refs`` group after group (``groups``: (lo, hi) in the order of
    the loose and close way of each path side by side), judge them, and check the smoothest
    ``tries`` of each group that hold in the model with the forward statics; stop after the
    first group that holds an executable one.

    Returns dict(out (per schedule, those solved), starts (their judgement), checked, best,
    verification, compile_s, solve_s, verify_s) [s]."""
    f_start, q_start, _ = start_state
    total = refs["u"].shape[0]
    half = total // 2  # the loose way of each path, then the close way (_both_ways)
    order = np.stack([np.arange(half), half + np.arange(half)], axis=1).ravel()
    rows = jax.tree.map(lambda a: jnp.asarray(a[order]), refs)
    parts, checked = [], []
    best, verification = None, None
    compile_s = solve_s = verify_s = 0.0
    for lo, hi in groups:
        these = jax.tree.map(lambda a, lo=lo, hi=hi: a[lo:hi], rows)
        part, c_s, s_s = _run(_schedules_jit, fixed, these, static, block=CPU_GROUP)
        parts.append(part)
        compile_s, solve_s = compile_s + c_s, solve_s + s_s
        out = {k: np.concatenate([p[k] for p in parts]) for k in part}
        starts = _judge(problem, out, f_start, q_start, check["rate"])
        t0 = time.perf_counter()
        new = np.flatnonzero(starts["status"][lo:] == TrajectoryStatus.SOLVED) + lo
        for i in new[np.argsort(starts["smoothness"][new], kind="stable")][: check["tries"]]:
            forces, q = _with_start(out, i, f_start, q_start)
            v = check_executable(problem, forces, q, check["tolerances"], check["n_check"])
            checked.append(int(i))
            if verification is None or v.executable:
                best, verification = int(i), v
            if v.executable:
                break
        verify_s += time.perf_counter() - t0
        if verification is not None and verification.executable:
            break
    for i in checked:
        if not (i == best and verification.executable):
            starts["status"][i] = TrajectoryStatus.NOT_EXECUTABLE
    return dict(out=out, starts=starts, checked=checked, best=best, verification=verification,
                compile_s=compile_s, solve_s=solve_s, verify_s=verify_s)  # fmt: skip


def _groups(total: int, first: int):
    """(lo, hi) of each group of schedules: ``first`` of them, then twice the group before."""
    lo, size = 0, first
    while lo < total:
        yield lo, min(total, lo + size)
        lo, size = lo + size, 2 * size


def _references(problem, key, plan_result, f_start, q_start, c_start, n_starts, n_steps, rate):
    """(z_start, du, refs): the start as a planner z, the rate in u units per actuator, and the
    reference paths of every start, both ways (:func:`_both_ways`), to the plan's solved shapes
    (with none solved, its closest start). The same key gives the same paths."""
    seg = problem.segment
    z_start = _z_of(problem, f_start, q_start, [(s, f) for s, f, _ in c_start])
    finals = _finals(problem, plan_result, max(1, n_starts // PATHS_PER_FINAL))
    fmax = np.broadcast_to(np.asarray(_force_max(problem)), body.force_shape(seg)).ravel()
    du = np.ones_like(fmax) if rate is None else np.minimum(rate / fmax, 1.0)
    rng = np.random.default_rng(np.asarray(jax.random.key_data(key)).ravel()[-1].item())
    refs, _ = _reference_paths(problem, z_start, finals, n_starts, n_steps, du, rng)
    return z_start, du, _both_ways(refs, n_steps)


def _finals(problem, plan_result, max_finals: int) -> list:
    """The solved starts of the plan (cheapest first, distinct: DISTINCT apart in z), at most
    ``max_finals``, as planner z vectors."""
    st = plan_result.starts
    solved = np.flatnonzero(st["status"] == PlanStatus.SOLVED)
    solved = solved[np.argsort(st["cost"][solved], kind="stable")]
    finals, seen = [], []
    if not solved.size:
        solved = np.asarray([plan_result.best])
    for i in solved:
        contacts = [
            (float(s), float(f))
            for s, f, a in zip(st["contact_sigma"][i], st["contact_force"][i],
                               st["contact_active"][i], strict=True)
            if a
        ]  # fmt: skip
        z = _z_of(problem, st["forces"][i], st["q"][i], contacts)
        if all(np.max(np.abs(z - w)) > DISTINCT for w in seen):
            seen.append(z)
            finals.append(z)
    return finals[:max_finals]


def _judge(problem, out, f_start, q_start, rate) -> dict:
    """Per start: its TrajectoryStatus in the model, its first failing step (0: none) and the
    smoothness: sum over the steps of |q_k - q_{k-1}|^2."""
    status = np.asarray(out["status"])  # (n_starts, K) PlanStatus per step
    n, K = status.shape
    code = np.full(n, int(TrajectoryStatus.SOLVED))
    first = np.zeros(n, int)
    forces = np.asarray(out["forces"]).reshape(n, K, -1)
    f0 = np.broadcast_to(np.ravel(f_start), (n, 1, forces.shape[2]))
    steps = np.abs(np.diff(np.concatenate([f0, forces], axis=1), axis=1)).max(axis=2)
    for i in range(n):
        bad = [
            k for k in range(K) if status[i, k] not in (PlanStatus.SOLVED, PlanStatus.NOT_REACHED)
        ]
        if bad:
            code[i], first[i] = _FROM_PLAN[PlanStatus(int(status[i, bad[0]]))], bad[0] + 1
        elif status[i, -1] != PlanStatus.SOLVED:
            code[i], first[i] = TrajectoryStatus.NOT_REACHED, K
        elif rate is not None and np.any(steps[i] > rate * (1 + 1e-6)):
            code[i], first[i] = (
                TrajectoryStatus.RATE_LIMIT,
                int(np.argmax(steps[i] > rate * (1 + 1e-6))) + 1,
            )
    # the squared shape changes summed over the steps (the start included): a schedule that
    # reaches the target from another branch shows it as one big last step
    alpha = np.asarray(out["q"]).reshape(n, K, -1)
    q0 = np.broadcast_to(np.ravel(q_start), (n, 1, alpha.shape[2]))
    smooth = np.sum(np.diff(np.concatenate([q0, alpha], axis=1), axis=1) ** 2, axis=(1, 2))
    return dict(status=code, first_failure=first, smoothness=smooth,
                model_ok=code == TrajectoryStatus.SOLVED, step_status=status)  # fmt: skip


def _with_not_run(starts: dict, m: int) -> dict:
    """``starts`` (of the schedules solved) followed by ``m`` schedules NOT_RUN."""
    if m == 0:
        return starts
    fill = dict(status=TrajectoryStatus.NOT_RUN, first_failure=0, smoothness=np.inf,
                model_ok=False, step_status=-1)  # fmt: skip
    return {
        k: np.concatenate([v, np.full((m, *v.shape[1:]), fill[k], dtype=v.dtype)])
        for k, v in starts.items()
    }


def _closest(out, starts) -> int:
    """With no schedule holding in the model: the NOT_REACHED start whose last step comes
    closest to the target, else the start whose failure comes latest."""
    reached = np.flatnonzero(starts["status"] == TrajectoryStatus.NOT_REACHED)
    if reached.size:
        err = np.asarray(out["position_error"])[reached, -1]
        return int(reached[np.argmin(np.where(np.isfinite(err), err, np.inf))])
    return int(np.argmax(starts["first_failure"]))


def _with_start(out, i, f_start, q_start):
    forces = np.concatenate([np.asarray(f_start)[None], np.asarray(out["forces"][i])])
    q = np.concatenate([np.asarray(q_start)[None], np.asarray(out["q"][i])])
    return forces, q


def _contacts(seg, data, is_start=False) -> list:
    from ..statics.describe import locate

    if is_start:
        triples = data
    else:
        s, f, o, a = data
        triples = [
            (float(si), float(fi), int(oi)) for si, fi, oi, ai in zip(s, f, o, a, strict=True) if ai
        ]
    return [Contact(locate(seg, s)[1], float(f), int(o), locate(seg, s)[0]) for s, f, o in triples]
