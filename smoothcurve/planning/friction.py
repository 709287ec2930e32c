"""Plans with Coulomb friction (docs/friction.md): forces and a schedule from rest that bring the
tip to the target, checked by following the schedule with the frictional statics.

With friction an equilibrium depends on how it was loaded, so a plan is a schedule: waypoints
of actuator forces from rest, followed in straight legs. The frictionless multi-start of
:func:`smoothcurve.plan` (contact-adapted) proposes the contact branches; for the closest of its
starts, in order:

1. the ramp from rest to the start's forces, followed with the frictional statics
   (:func:`smoothcurve.statics.friction.solve_frictional`), gives the contact layout and the
   pattern the loading ends in (a contact that slides as the arm loads slips);
2. one leg: the forces that reach the target in that pattern (its slipping contacts at the
   cone's edge), planned with the pattern held (:func:`plan_schedule`);
3. two legs, where one does not reach: a ramp to G in that pattern, then a leg to F on which
   every contact with friction sticks where it rested at G. G adds the contacts' material points
   to the unknowns, which is what lets friction reach poses that no frictionless shape reaches.

A candidate is SOLVED when it reaches the target in the model and, with ``verify``, the
schedule followed from rest with the frictional statics (each leg in steps, the stick/slip
pattern found afresh at every step) lands on the planned shape: a frictional equilibrium that
no load path reaches is not a plan. ``starts["status"]`` holds each tried start's frictional
verdict (NOT_RUN for the starts not needed), the frictionless ones stay as
``starts["frictionless_status"]``.
"""

from __future__ import annotations

import dataclasses
import time

import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._core.names import Model
from .._core.tolerances import Tolerances
from ..contact import adapted as _adapted
from ..contact.friction import (
    CODE_BACKWARD,
    CODE_FORWARD,
    CODE_FREE,
    CODE_STICK,
    PROGRAMS,
    Context,
    anchor_of,
    phases,
    plan_kernel,
    rescaled,
    two_leg_kernel,
)
from ..model import body
from ..statics.friction import (
    DEFAULT_STEPS,
    FrictionalEquilibrium,
    equilibrium_of,
    solve_frictional,
)
from .problem import PlanStatus
from .result import Contact

SEEDS = 6  # frictionless starts tried, closest to the target first
LEG_STEPS = 10  # statics steps per leg when a schedule is followed


@dataclasses.dataclass(frozen=True)
class FrictionalPlan:
    """A frictional plan of :func:`plan_schedule`: the schedule's waypoints from rest
    (``schedule``, (legs, M, 2) forces [N]; the last is the plan's forces), the equilibrium the
    model plans at the end (``planned``, a :class:`FrictionalEquilibrium` of the planned x),
    the tip's objective |e|^2 (``cost``) and the max residual (``residual``)."""

    schedule: np.ndarray
    planned: FrictionalEquilibrium
    cost: float
    residual: float
    in_bounds: bool


def patterns(ramp: FrictionalEquilibrium) -> list:
    """The patterns a ramp from rest may end in near ``ramp``: its own, and where a contact
    sticks, each slip direction for all its sticking contacts (kernel codes, one array each)."""
    codes = ramp._step.codes
    out = [codes]
    if np.any(codes == CODE_STICK):
        out += [
            np.where(codes == CODE_STICK, d, codes).astype(np.int32)
            for d in (CODE_FORWARD, CODE_BACKWARD)
        ]
    return out


def plan_schedule(problem, ramp: FrictionalEquilibrium, legs: int, codes=None):
    """The forces that bring the tip to ``problem.target`` from the frictional equilibrium
    ``ramp`` (a ramp from rest, whose contact layout the plan keeps) in the pattern ``codes``
    (default: the ramp's, :func:`patterns`): with ``legs`` = 1 the ramp to the forces ends in
    that pattern, with ``legs`` = 2 a ramp to G ends in it and a leg to F follows on which every
    contact with friction sticks where it rested at G. The actuators' bounds are kept as in
    :func:`smoothcurve.contact.adapted.resolve`. Returns a :class:`FrictionalPlan`, or None
    where ``legs`` = 2 and the pattern has a sticking contact (G must end slipping)."""
    b, obstacles = problem.segment, problem.obstacles
    ctx = Context(b, obstacles)
    st = ramp._step
    M, K, T = ctx.M, st.K, st.T
    fmax = np.broadcast_to(np.asarray(problem.force_max, dtype=np.float64), (M,))
    fcmax = np.asarray(problem.contact_force_max, dtype=np.float64)
    x = rescaled(st.x, M, K, T, ctx.fmax, fmax, float(ctx.fcmax), float(fcmax))
    lay = ctx.lay(st.modules)
    weights = np.asarray(problem.weights.Q, dtype=np.float64)
    target = np.asarray(problem.target, dtype=np.float64)
    common = (obstacles, target, weights, fmax, fcmax)
    if codes is not None:
        st = dataclasses.replace(st, codes=np.asarray(codes, dtype=np.int32))
    law = st.law()
    if legs == 1:

        def solve(start, free):
            out = PROGRAMS(plan_kernel, b, lay, start, free, *common, law)
            return np.asarray(out[0]), (float(out[1]), float(out[2]))

        n_forces, z0 = 2 * M, x
    else:
        if np.any(st.codes == CODE_STICK):
            return None
        codes_f = np.where(st.mu > 0.0, CODE_STICK, CODE_FREE).astype(np.int32)

        def solve(start, free):
            out = PROGRAMS(two_leg_kernel, b, lay, start, free, *common, law, codes_f)
            return np.asarray(out[0]), (float(out[1]), float(out[2]))

        nu = 2 * M
        n_forces, z0 = 4 * M, np.concatenate([x[:nu], x[:nu], x[nu:], x[nu:]])
    z, (res, cost), in_bounds = _adapted.bound_rounds(n_forces, z0, solve)
    if legs == 1:
        end, schedule = dataclasses.replace(st, x=z, report=None), [z[: 2 * M]]
    else:
        nu, nf = 2 * M, z.shape[0] // 2
        xg, xf = (np.asarray(v) for v in phases(jnp.asarray(z), nu, nf))
        anchor, tip = _adapted.run_program(anchor_of, b, lay, xg, fmax, fcmax, obstacles, law)
        anchor = tuple(np.asarray(a) for a in anchor)
        end = dataclasses.replace(st, x=xf, codes=codes_f, anchor=anchor,
                                  tip_anchor=np.asarray(tip), report=None)  # fmt: skip
        schedule = [xg[:nu], xf[:nu]]
    # the anchors are positions and arc fractions: the same in both scalings
    end = dataclasses.replace(end, x=rescaled(end.x, M, K, T, fmax, ctx.fmax, float(fcmax),
                                              float(ctx.fcmax)))  # fmt: skip
    planned = equilibrium_of(ctx, end, [], 0)
    forces = np.stack([np.reshape(u * np.repeat(fmax, 2), (M, 2)) for u in schedule])
    return FrictionalPlan(forces, planned, cost, res, bool(in_bounds))


@dataclasses.dataclass(frozen=True)
class FrictionVerification:
    """The schedule followed from rest with the frictional statics.

    Attributes:
        reached: the :class:`~smoothcurve.statics.friction.FrictionalEquilibrium` it ends in.
        position_difference: |its tip - the planned tip| [m].
        heading_difference: |wrapped heading difference| [rad].
        holds: it solved, every contact in the planned state, within
            ``Tolerances.verify_position`` L0 of the planned tip.
        reason: why it does not hold ("" when it holds).
    """

    reached: object
    position_difference: float
    heading_difference: float
    holds: bool
    reason: str
    exact_rod: dict | None = None

    def to_dict(self) -> dict:
        return {
            "holds": bool(self.holds),
            "reason": self.reason,
            "statics_status": self.reached.status.name.lower(),
            "tip_difference": self.position_difference,
            "heading_difference": self.heading_difference,
            "followed": "the schedule from rest, with the frictional statics",
            "exact_rod": self.exact_rod,
        }


def follow(problem, schedule, steps: int = DEFAULT_STEPS, leg_steps: int = LEG_STEPS):
    """The frictional equilibria along ``schedule`` ((legs, M, 2) forces [N]) from rest: the
    first leg in ``steps`` steps, each next in ``leg_steps``. Returns the list of equilibria at
    the waypoints."""
    b, obstacles = problem.segment, problem.obstacles
    out = [solve_frictional(b, schedule[0], obstacles, steps=steps)]
    for forces in schedule[1:]:
        out.append(solve_frictional(b, forces, obstacles, previous=out[-1], steps=leg_steps))
    return out


def _verify(problem, plan, tol: Tolerances) -> FrictionVerification:
    L0 = float(body.length_scale(problem.segment))
    reached = follow(problem, plan.schedule)[-1]
    pos, head = pose_error(reached.tip_pose, plan.planned.tip_pose)
    planned = [c.state for c in plan.planned.active]
    found = [c.state for c in reached.active]
    reason = ""
    if not reached.status.successful:
        reason = f"the schedule's statics ended {reached.status.name.lower()}: {reached.reason}"
    elif found != planned:
        reason = f"the contacts end {found}, the plan has them {planned}"
    elif pos > tol.verify_position * L0:
        reason = f"the schedule lands {pos:.2e} m from the planned tip"
    return FrictionVerification(reached, pos, head, not reason, reason)


RAMP_STEPS_ROD = 20  # exact-rod steps of the first leg, from rest


def _rod_obstacles(obstacles):
    """The obstacles as the exact rod takes them (circles and half-planes), or None."""
    out = []
    c, r, n = (np.asarray(v) for v in (obstacles.centers, obstacles.radii, obstacles.normals))
    for k in range(obstacles.count):
        kind = obstacles.kind(k)
        if kind == "circle":
            out.append((c[k], float(r[k])))
        elif kind == "halfplane":
            out.append({"type": "halfplane", "point": c[k].tolist(), "normal": n[k].tolist()})
        else:
            return None
    return out


def exact_rod_schedule(problem, schedule, planned_tip, leg_steps: int = LEG_STEPS) -> dict | None:
    """The schedule ((legs, M, 2) waypoints [N]) followed from rest on the exact rod with
    friction (:func:`smoothcurve.reference.exact_rod`): each step's module lengths L0 + N_a /
    k_axial and couples d (N_a2 - N_a1) as in the model, the first leg in RAMP_STEPS_ROD steps,
    each next in ``leg_steps``. Returns {"tip_deviation_m" (from the target), "heading_deviation_
    rad", "plan_difference_m" (from the planned tip), "contacts" (sigma, force, friction_force,
    state), "converged"}, or None where an obstacle is not a circle or a half-plane."""
    from ..reference import exact_rod

    rods = _rod_obstacles(problem.obstacles)
    if rods is None:
        return None
    b = problem.segment
    M = body.n_modules(b)
    L0, k, d, EI = (np.broadcast_to(np.atleast_1d(np.asarray(getattr(b, f), float)), (M,))
                    for f in ("L0", "k_axial", "d", "EI"))  # fmt: skip
    mu = np.asarray(problem.obstacles.friction, dtype=float)
    sol, start = None, np.zeros((M, 2))
    for j, w in enumerate(np.asarray(schedule, dtype=float)):
        n = RAMP_STEPS_ROD if j == 0 else leg_steps
        for i in range(1, n + 1):
            f = start + i / n * (w - start)
            sol = exact_rod(L0 + f.sum(1) / k, EI, d * (f[:, 1] - f[:, 0]), rods, friction=mu,
                            previous=sol, steps=1)  # fmt: skip
            if not sol.converged:
                return {"converged": False, "error": sol.message}
        start = w
    tip, target = sol.tip_pose, np.asarray(problem.target)
    head = float(np.arctan2(np.sin(tip[2] - target[2]), np.cos(tip[2] - target[2])))
    return {
        "tip_deviation_m": float(np.hypot(*(tip[:2] - target[:2]))),
        "heading_deviation_rad": abs(head),
        "plan_difference_m": float(np.hypot(*(tip[:2] - np.asarray(planned_tip)[:2]))),
        "contacts": [
            {
                "s_m": float(c.s),
                "force": float(c.force),
                "friction_force": float(c.friction_force),
                "state": c.state,
            }
            for c in sol.contacts
        ],  # fmt: skip
        "converged": True,
    }


def _status(problem, plan, tol: Tolerances):
    """(status, position error [m], heading error [rad]) of a frictional plan in the model."""
    L0 = float(body.length_scale(problem.segment))
    eq = plan.planned
    pos, head = pose_error(eq.tip_pose, problem.target)
    if not (np.isfinite(plan.residual) and np.all(np.isfinite(eq.tip_pose))):
        return PlanStatus.NONFINITE, pos, head
    if plan.residual > tol.equilibrium or not plan.in_bounds:
        return PlanStatus.NOT_IN_EQUILIBRIUM, pos, head
    if eq.status != PlanStatus.SOLVED:
        return eq.status, pos, head
    if pos > tol.position * L0 or head > tol.heading:
        return PlanStatus.NOT_REACHED, pos, head
    return PlanStatus.SOLVED, pos, head


def _compiled_s() -> float:
    """Seconds the package has spent building its programs so far."""
    return sum(_cache.seconds.values())


def contacts_of(eq) -> list:
    """The touching contacts of a frictional equilibrium as :class:`Contact` objects."""
    return [
        Contact(c.sigma, c.force, c.obstacle, c.module, c.friction_force, c.state,
                c.friction_used)
        for c in eq.active
    ]  # fmt: skip


def pose_error(tip, target) -> tuple[float, float]:
    """(position error [m], wrapped heading error [rad]) of a tip pose against a target."""
    d = np.asarray(tip, dtype=float) - np.asarray(target, dtype=float)
    return float(np.hypot(d[0], d[1])), float(abs(np.arctan2(np.sin(d[2]), np.cos(d[2]))))


def frictional_answer(result, tol: Tolerances, verify: bool, exact=None, seeds: int = SEEDS):
    """:func:`smoothcurve.plan`'s answer with friction, from its multi-start ``result`` (module
    docstring). With ``verify`` and ``exact`` (None: when SciPy is installed), the answer's
    schedule is also followed on the exact rod with friction (:func:`exact_rod_schedule`,
    ``verification.exact_rod``)."""
    problem = result.problem
    b = problem.segment
    M = body.n_modules(b)
    L0 = float(body.length_scale(b))
    t0 = time.perf_counter()
    out = _adapted.refine_starts(problem, result.starts)
    t_fr, c0 = time.perf_counter(), _compiled_s()
    tip_error = out["tip"] - np.asarray(problem.target)
    err = np.hypot(tip_error[:, 0], tip_error[:, 1]) / L0 + np.abs(
        np.arctan2(np.sin(tip_error[:, 2]), np.cos(tip_error[:, 2]))
    )
    finite = np.all(np.isfinite(np.reshape(out["forces"], (result.n_starts, -1))), axis=1)
    err = np.where(np.isfinite(err) & finite, err, np.inf)
    order = [int(k) for k in np.argsort(err, kind="stable") if np.isfinite(err[k])][:seeds]
    status = np.full(result.n_starts, int(PlanStatus.NOT_RUN), dtype=result.starts["status"].dtype)
    best, answer, verify_s, tried = None, None, 0.0, []
    for k in order:
        ramp = solve_frictional(b, np.reshape(out["forces"][k], (M, 2)), problem.obstacles)
        verdict = PlanStatus.NOT_CONVERGED if not ramp.status.successful else None
        pats = patterns(ramp) if verdict is None else []
        for legs, codes in [(1, c) for c in pats] + [(2, c) for c in pats]:
            plan = plan_schedule(problem, ramp, legs, codes)
            if plan is None:
                continue
            verdict, pos, head = _status(problem, plan, tol)
            check = None
            if verdict == PlanStatus.SOLVED and verify:
                t1, c1 = time.perf_counter(), _compiled_s()
                check = _verify(problem, plan, tol)
                verify_s += time.perf_counter() - t1 - (_compiled_s() - c1)
                verdict = PlanStatus.SOLVED if check.holds else PlanStatus.VERIFICATION_FAILED
            cand = (verdict, pos, head, plan, check, k)
            rank = (verdict != PlanStatus.SOLVED, verdict != PlanStatus.VERIFICATION_FAILED,
                    pos / L0 + head)  # fmt: skip
            if best is None or rank < best[0]:
                best = (rank, cand)
            if verdict == PlanStatus.SOLVED:
                break
        status[k] = int(verdict)
        tried.append(k)
        if verdict == PlanStatus.SOLVED:
            answer = best[1]
            break
    # the frictional kernels' builds (or loads); background builds may overlap, so at most
    # the time the frictional part took
    compile_s = min(_compiled_s() - c0, time.perf_counter() - t_fr - verify_s)
    compile_s += out["compile_s"]
    solve_s = time.perf_counter() - t0 - compile_s - verify_s
    starts = dict(result.starts)
    starts["frictionless_status"] = starts["status"]
    starts["status"] = status
    timing = dict(solve_s=result.solve_s + solve_s, verify_s=verify_s, refine_s=solve_s,
                  compile_s=result.compile_s + compile_s)  # fmt: skip
    n_solved = int(np.sum(status == PlanStatus.SOLVED))
    note = (f"friction: schedules tried from the {len(tried)} frictionless starts closest to "
            f"the target")  # fmt: skip
    if best is None:  # no start gave a plan (every ramp failed)
        return dataclasses.replace(
            result, status=PlanStatus.NOT_REACHED, starts=starts, n_solved=0,
            adapted_starts=out, model=Model.CONTACT_ADAPTED, model_note=note, **timing,
        )  # fmt: skip
    verdict, pos, head, plan, check, k = answer if answer is not None else best[1]
    if check is not None and exact is not False:
        t1 = time.perf_counter()
        try:
            rod = exact_rod_schedule(problem, plan.schedule, plan.planned.tip_pose)
        except ImportError:
            if exact:
                raise
            rod = None
        check = dataclasses.replace(check, exact_rod=rod)
        verify_s += time.perf_counter() - t1
        timing["verify_s"] = verify_s
    eq = plan.planned
    friction = {
        "schedule": [f.tolist() for f in plan.schedule],
        "legs": int(plan.schedule.shape[0]),
        "friction": [float(v) for v in np.asarray(problem.obstacles.friction)],
    }
    forces = eq.forces if M > 1 else eq.forces[0]
    return dataclasses.replace(
        result,
        status=verdict,
        best=k,
        forces=forces,
        q=_adapted.Refined(
            eq.forces, eq.pieces, *([np.zeros(0)] * 4), eq.tip_pose, 0.0, True, 0.0
        ).global_q(b),  # fmt: skip
        contacts=contacts_of(eq),
        tip_pose=eq.tip_pose,
        position_error=pos,
        heading_error=head,
        starts=starts,
        n_solved=n_solved,
        adapted_starts=out,
        model=Model.CONTACT_ADAPTED,
        pieces=eq.pieces,
        model_note=note,
        verification=check,
        friction=friction,
        **timing,
    )
