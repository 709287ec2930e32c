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

The steps are not one NLP over all K steps at once (variables K (2M + 3m + Mn)): the
solver's Levenberg–Marquardt steps use a dense Jacobian (one forward-mode tangent per
variable), so a step of it would cost about K^2 times one step of the planner, while the steps
are coupled only through the rate limit and the smoothing. The scan keeps the planner's cost per
step and its compiled body.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit, prng_key
from .._core.names import Model
from .._core.tolerances import Tolerances
from ..model import body
from ..planning.formulation import (
    force_max,
)
from ..planning.plan import check_chunk, check_model, check_n_starts, plan
from ..planning.problem import PlanningProblem, PlanStatus
from ..planning.result import Contact, PlanResult
from ..planning.solve import (
    START_BLOCK,
    START_CHUNK,
    run_blocks,
)
from ..solver import SolverOptions
from .adapted import adapt_schedule, exact_rod_or_none, prefetch
from .executability import (
    DEFAULT_STATICS_CHECK,
    _check_steps,
    _start_state,
    check_executable,
)
from .friction import frictional_trajectory
from .result import TrajectoryResult, TrajectoryStatus
from .steps import TRAJECTORY_OPTIONS, _both_ways, _reference_paths, _schedules, _z_of

PATHS_PER_FINAL = 8  # starts per final plan: the ramp, three structured via points, random ones
DISTINCT = 1e-3  # scaled z: two solved plans closer than this are one final shape
VERIFY_TRIES = 8  # schedules checked with the forward statics per group, smoothest first
# with stop_early, schedules are solved in groups (the loose and close way of each path side by
# side), this many in the first and twice the one before in each next, and the rest is skipped
# once a group holds an executable one. On an accelerator a group runs as one vmap, so the first
# is one planner block (START_BLOCK): on the planted suites most of its schedules already hold
# in the model (benchmarks/trajectory.py). On the CPU the
# schedules run one after another (_chunked_vmap), so a group costs its size: the first is the
# straight ramp to the cheapest plan, both ways (CPU_GROUP), and the program takes that many.
EARLY_GROUP = 16
CPU_GROUP = 2


# --- one start's schedule ---------------------------------------------------------------------


_schedules_jit = jit(_schedules, static_argnames=("contact", "tol", "options", "chunk"))


# --- the reference paths ---------------------------------------------------------------------


# --- the start -------------------------------------------------------------------------------


# --- executability ----------------------------------------------------------------------------


# --- the public entry point ---------------------------------------------------------------------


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
    model: Model | str | None = None,
    exact: bool | None = None,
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
        model: "contact-adapted" (the default, :mod:`smoothcurve.trajectory.adapted`): the
            global model's schedules find the path, and the ``tries`` most promising of them
            (executable first, then those closest to the target) are carried into the
            contact-adapted model, every step an adapted equilibrium and the executability
            check the adapted statics, until one is executable; "global": the report's
            whole-module modes throughout.
        exact: apply every step's forces to the exact elastic rod
            (``verification.exact_rod``: the largest tip deviation and its step); None
            (default) does so when SciPy is installed and the obstacles are circles (not
            with friction).

    With friction (an obstacle's ``friction`` > 0) in the contact-adapted model, the
    trajectory is the frictional plan's schedule cut into steps (the first leg into at least
    ``n_steps``, every step within ``max_force_step``) and followed from rest with the
    frictional statics (:mod:`smoothcurve.trajectory.friction`): ``start`` must be None,
    ``n_starts`` and ``key`` go to the plan, and the result's ``friction`` and
    ``equilibria`` hold the schedule and each step's stick/slip states.

    Returns:
        A :class:`TrajectoryResult`; SOLVED only when its schedule is executable.
    """
    check_n_starts(n_starts)
    _check_steps(n_steps)
    check_chunk(chunk)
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
    model = check_model(model, problem)
    seg = problem.segment
    key = prng_key(key) if isinstance(key, int) else key
    if model.splits_at_contacts and problem.obstacles.count and problem.obstacles.frictional:
        return _with_friction(problem, key, n_starts, n_steps, start, rate, tolerances,
                              plan_result, chunk, exact)  # fmt: skip
    f_start, q_start, c_start = _start_state(problem, start, n_check)
    contact = problem.obstacles.count > 0
    adapted = contact and model.splits_at_contacts
    if adapted:
        prefetch(problem, n_steps, n_check)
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
    forces, q, contacts = _schedule_of(seg, out, best, start_state)
    note = "no contact: its arcs are exact" if model.splits_at_contacts else ""
    if not note and contact and problem.obstacles.frictional:
        note = "friction ignored: the global model is frictionless"
    tips = np.concatenate([np.asarray(body.tip_pose(seg, jnp.asarray(q_start)))[None],
                           out["tip"][best]])  # fmt: skip
    result = TrajectoryResult(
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
        model="global",
        model_note=note,
    )
    if adapted:
        return _in_adapted_model(result, out, start_state, check, exact)
    if exact is False or status != TrajectoryStatus.SOLVED:
        return result
    t0 = time.perf_counter()
    rod = exact_rod_or_none(problem, forces, q, contacts, tips, exact)
    return dataclasses.replace(
        result,
        verification=dataclasses.replace(verification, exact_rod=rod),
        verify_s=result.verify_s + time.perf_counter() - t0,
    )


def _with_friction(
    problem, key, n_starts, n_steps, start, rate, tolerances, plan_result, chunk, exact
) -> TrajectoryResult:
    """:func:`plan_trajectory` with Coulomb friction: the frictional plan's schedule, cut into
    steps and followed from rest (:mod:`smoothcurve.trajectory.friction`)."""
    if start is not None:
        raise ValueError(
            "with friction a trajectory starts from rest: the frictional plan's schedule is "
            "followed from the unpressurised arm (start=None)"
        )
    if exact:
        raise NotImplementedError("the exact rod is not applied along a frictional trajectory")
    if plan_result is None:
        plan_result = plan(problem, key, n_starts, tolerances=tolerances, chunk=chunk,
                           model=Model.CONTACT_ADAPTED)  # fmt: skip
    elif not isinstance(plan_result, PlanResult):
        raise TypeError("plan_result must be a PlanResult")
    elif not Model(plan_result.model).splits_at_contacts:
        raise ValueError("with friction plan_result must be a contact-adapted frictional plan")
    return frictional_trajectory(problem, plan_result, n_steps, rate, tolerances)


def _schedule_of(seg, out, i, start_state):
    """(forces [N], q, contacts) of schedule ``i``, the start as step 0."""
    f_start, q_start, c_start = start_state
    forces, q = _with_start(out, i, f_start, q_start)
    contacts = [_contacts(seg, c_start, is_start=True)] + [
        _contacts(seg, (out["contact_sigma"][i, k], out["contact_force"][i, k],
                        out["contact_obstacle"][i, k], out["contact_active"][i, k]))
        for k in range(out["forces"].shape[1])
    ]  # fmt: skip
    return forces, q, contacts


def _adapt_order(result, out, tries: int) -> list:
    """The schedules to carry into the adapted model, most promising first: the executable
    one, those that hold in the global model (smoothest first), then those whose steps hold
    but whose last step misses (closest first); at most ``tries``."""
    st = result.starts
    n = result.n_run
    first = [result.best] if result.status == TrajectoryStatus.SOLVED else []
    held = np.flatnonzero(np.isin(st["status"][:n], [TrajectoryStatus.SOLVED,
                                                     TrajectoryStatus.NOT_EXECUTABLE]))  # fmt: skip
    held = held[np.argsort(st["smoothness"][held], kind="stable")]
    near = np.flatnonzero(st["status"][:n] == TrajectoryStatus.NOT_REACHED)
    err = np.asarray(out["position_error"])[near, -1]
    near = near[np.argsort(np.where(np.isfinite(err), err, np.inf), kind="stable")]
    order = list(dict.fromkeys([*first, *held.tolist(), *near.tolist()]))
    return [int(i) for i in order[:tries]]


def _in_adapted_model(result, out, start_state, check, exact) -> TrajectoryResult:
    """The first of the global schedules (:func:`_adapt_order`) that is executable in the
    contact-adapted model (:func:`adapt_schedule`), else the one that came closest; the
    global result, with a note, when none carries over."""
    problem, seg = result.problem, result.problem.segment
    t0 = time.perf_counter()
    best, best_rank, reason, tried, held = None, None, "no schedule's steps hold", 0, 0
    for i in _adapt_order(result, out, check["tries"]):
        forces, q, contacts = _schedule_of(seg, out, i, start_state)
        a = adapt_schedule(problem, forces, q, contacts, check["tolerances"],
                           check["n_check"], check["rate"])  # fmt: skip
        tried += 1
        v = a.get("verification")
        if v is None:
            reason = a["reason"]
            continue
        held += 1
        rank = (not v.executable, a["status"] != PlanStatus.SOLVED, a["position_error"])
        if best is None or rank < best_rank:
            best, best_rank = (i, a), rank
        if rank[:2] == (False, False):
            break
    spent = time.perf_counter() - t0
    adapted = {"tried": tried, "held": held}
    if best is None:
        note = f"no schedule of the global model carries into the contact-adapted model: {reason}"
        return dataclasses.replace(result, model_note=note, adapted=adapted,
                                   verify_s=result.verify_s + spent)  # fmt: skip
    i, a = best
    v = a["verification"]
    if not v.executable:
        status = TrajectoryStatus.NOT_EXECUTABLE
    else:
        status = TrajectoryStatus(int(a["status"]))
    steps = a["refined"]
    q = np.stack([r.global_q(seg) for r in steps])
    tips = np.stack([r.tip_pose for r in steps])
    t1 = time.perf_counter()
    rod = exact_rod_or_none(problem, a["forces"], q, a["contacts"], tips, exact)
    return dataclasses.replace(
        result,
        status=status,
        forces=a["forces"],
        q=q,
        contacts=a["contacts"],
        tip_pose=tips,
        position_error=a["position_error"],
        heading_error=a["heading_error"],
        verification=dataclasses.replace(v, exact_rod=rod),
        best=i,
        verify_s=result.verify_s + time.perf_counter() - t1 + spent,
        model=Model.CONTACT_ADAPTED,
        pieces=[r.pieces for r in steps],
        model_note="",
        adapted=adapted,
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
        part, c_s, s_s = run_blocks(_schedules_jit, fixed, these, static, block=CPU_GROUP)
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
    fmax = np.broadcast_to(np.asarray(force_max(problem)), body.force_shape(seg)).ravel()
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
            code[i], first[i] = TrajectoryStatus(int(status[i, bad[0]])), bad[0] + 1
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
