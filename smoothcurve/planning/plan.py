"""Contact-implicit shape planning (report eq. 2, corrected as in model.md §5–6), multi-start.

The decision vector of one start, scaled so that every entry is O(1):

    z = [u (2 M), f (m), c (m), y (m), alpha (M n)]

with u = (N_a1, N_a2) / force_max of each of the M modules (M = 1 for a segment), f the signed
normal contact forces / contact force_max, c the contacts' arm coordinates s (the arc fraction
for a segment, s in [0, M] for an arm), y the complementarity slacks and alpha the curvature
modes, module by module. Every length is eliminated through its module's length condition
L = L0 + N_a / k_axial. The body (segment or arm) is reached through :mod:`smoothcurve.model.body`.

Constraints (all scaled by L0, EI/L0 or the force bounds):
- equilibrium (n rows of report eq. 1) = 0;
- tangency at each contact: f_i * dg/ds(c_i) = 0, so a loaded contact sits at a local
  minimum of the gap and the backbone cannot dip into the obstacle beside it;
- non-penetration gap >= 0 at N_check check points (the nearest obstacle) and at each c_i; with
  contact off also at each obstacle's gap minimum along the backbone (a witness point, found
  afresh at every evaluation and held fixed in the derivatives: :func:`_free_inequalities`),
  so that the best arc cannot graze an obstacle between the check points;
- repulsion lambda_i = F_i . n_out >= 0, n_out the outward normal of the nearest obstacle;
- relaxed complementarity |gap_i * f_i| <= y_i, with the slack bound driven to zero.

Complementarity and tangency are written with the force f_i itself, not with lambda_i: lambda_i
vanishes whenever the backbone normal is perpendicular to n_out, so conditions on lambda alone
let a force float off its obstacle. Together they make a nonzero force sit on its
obstacle, tangent to it, where F_i is along n_out; :func:`_assess` checks exactly that.

The solve runs in stages (a Scholtes-type schedule): the first stage keeps the report's
heuristics (contact proximity Q_c, contact-force reward beta_2, slack penalty beta_1 with slack
allowed), the last stage has no heuristics and y = 0, so the returned point satisfies the exact
complementarity gap_i * f_i = 0. Every stage is the same compiled least-squares augmented
Lagrangian (Levenberg–Marquardt inner solves) with different traced weights and bounds.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._compile.sharding import resolve_devices, run_sharded
from .._core.jit import prng_key
from .._core.names import Model, model_for
from .._core.tolerances import Tolerances
from ..contact import adapted as _adapted
from ..model import body
from ..solver import SolverOptions
from .problem import PlanningProblem, PlanStatus, Weights  # noqa: F401 (re-exported)
from .result import (  # noqa: F401 (re-exported)
    VERIFY_TRIES,
    Contact,
    PlanResult,
    _solved_by_cost,
    _summarise,
    _summarise_as,
    _verified,
    contacts_of,
)
from .solve import (
    START_CHUNK,
    _default_options,
    _plan_batch,
    _plan_batch_jit,
    _plan_rows,
    _plan_rows_jit,
    _prefetch_planner,
    _timed_starts,
    run_blocks,
)
from .verify import _exact_rod_or_none, prefetch_verify, verify_adapted

# --- the formulation, for one start -------------------------------------------------------------


def plan(
    problem: PlanningProblem,
    key,
    n_starts: int = 64,
    *,
    contact: bool = True,
    tolerances: Tolerances = Tolerances(),  # noqa: B008
    options: SolverOptions | None = None,
    verify: bool = True,
    chunk: int = START_CHUNK,
    exact: bool | None = None,
    devices=None,
    model: Model | str | None = None,
) -> PlanResult:
    """Plan forces, contacts and shape so the tip reaches ``problem.target``.

    Runs ``n_starts`` initial guesses drawn from the PRNG ``key`` (random, then moved onto
    shapes whose tip is at the target and which touch an obstacle where they come closest to
    it) in one jitted ``vmap`` call and checks each candidate on a dense backbone. The same key
    gives the same result; a second problem with the same :attr:`PlanningProblem.key` and
    ``n_starts`` reuses the compile. ``compile_s`` and ``solve_s`` include the starts.

    Args:
        problem: the :class:`PlanningProblem`.
        key: a ``jax.random`` key, or an int seed.
        n_starts: number of random starts, >= 1.
        contact: False fixes every contact force at zero (obstacles stay solid): report Fig. 4a.
        tolerances: what counts as solved.
        options: the augmented-Lagrangian settings of every stage; by default
            ``PLAN_OPTIONS``, or ``FREE_PLAN_OPTIONS`` with contact off.
        verify: check the best solved plans with the forward statics
            (:func:`smoothcurve.verify`); SOLVED then means that the statics holds the plan.
        chunk: starts solved at once; more run one chunk after another, so that peak memory
            is bounded whatever ``n_starts`` (the result is the same, up to rounding).
        exact: with ``verify``, also apply the plan's forces to the exact elastic rod
            (``verification.exact_rod``, :func:`smoothcurve.planning.verify.exact_rod_check`); None
            (default) does so when SciPy is installed. It measures the model's error on the
            real rod and does not change the status.
        devices: the local devices the starts are spread over (``shard_map``): None (default)
            uses all of them, an int the first that many, or give a sequence of devices. With
            one device the compiled program is also kept on disk
            (:mod:`smoothcurve._compile.cache`).
        model: "contact-adapted" (:mod:`smoothcurve.contact.adapted`) or "global" (the report's
            whole-module modes); None (default) is "contact-adapted", or "global" for a
            follower-force segment. Contact-adapted: the starts run in the global model, which
            finds each start's contact branch, and then every start is solved again at once
            with each module split at its contacts (one compiled ``vmap``,
            :func:`smoothcurve.contact.adapted.refine_starts`), so that the plan holds on the
            exact rod (the global model misses it by 2.7% of L on the example). ``starts``
            and ``n_solved`` are then the adapted model's (the global verdicts are
            ``starts["global_status"]``), and ``pieces`` holds the shape. Without contact
            both are the same (the arcs are exact).
    """
    model = check_model(model, problem)
    devices = resolve_devices(devices)
    check_n_starts(n_starts)
    check_chunk(chunk)
    key = prng_key(key) if isinstance(key, int) else key
    contact = contact and problem.obstacles.count > 0  # nothing to lean on without obstacles
    options = _default_options(options, contact, problem)
    static = dict(contact=contact, tol=tolerances, options=options, chunk=chunk)
    if len(devices) == 1:  # what the plan needs compiles in background threads meanwhile, in
        # the order it is needed: the planner while this thread makes the starts, then the
        # refinement, the statics last
        _prefetch_planner(problem, static)
        if model.splits_at_contacts and contact:
            _adapted.prefetch_starts(problem, n_starts)
        if verify:
            prefetch_verify(problem)
    (z0s,), seed_compile_s, seed_s = _timed_starts([problem], [key], n_starts, contact)
    if len(devices) == 1:
        starts, compile_s, solve_s = run_blocks(_plan_batch_jit, (problem,), z0s, static)
    else:
        starts, compile_s, solve_s = run_sharded(_plan_batch, (problem,), z0s, static, devices)
    compile_s, solve_s = compile_s + seed_compile_s, solve_s + seed_s
    result = _summarise(problem, starts, compile_s, solve_s, contact, n_starts)
    return answers_in(model, [result], contact, tolerances, verify, exact)[0]


def answers_in(model: Model, results: list, contact: bool, tol: Tolerances, verify: bool,
               exact) -> list[PlanResult]:  # fmt: skip
    """The multi-starts' ``results`` (the global model's starts) answered in ``model``, each
    checked with the forward statics where ``verify`` (and on the exact rod as ``exact`` says):
    in the global model as they are (their statics checked together); in the contact-adapted
    model every start solved again there (:func:`_adapted_answer`, or
    :func:`smoothcurve.planning.friction.frictional_answer` on frictional obstacles). Without
    contact the two models are the same: a module's arc is one piece."""
    if model.splits_at_contacts and contact:
        from .friction import frictional_answer  # the friction code loads only where used

        return [
            frictional_answer(r, tol, verify, exact)
            if r.problem.obstacles.frictional
            else _adapted_answer(r, tol, verify, exact)
            for r in results
        ]
    if model.splits_at_contacts:
        results = [dataclasses.replace(r, model_note="no contact: its arcs are exact")
                   for r in results]  # fmt: skip
    if not verify:
        return results
    return [
        r if r.verification is None or exact is False else _with_exact_rod(r, exact)
        for r in _verified(results, tol)
    ]


def _with_exact_rod(result, exact):
    t0 = time.perf_counter()
    rod = _exact_rod_or_none(result, exact)
    return dataclasses.replace(
        result,
        verification=dataclasses.replace(result.verification, exact_rod=rod),
        verify_s=result.verify_s + time.perf_counter() - t0,
    )


def check_model(model, problem) -> Model:
    """The model a plan uses (see :func:`plan`), or a ValueError."""
    model = model_for(model, problem.segment.follower_force)
    if model.splits_at_contacts and problem.segment.follower_force:
        raise ValueError(
            "the contact-adapted model is built for the main-text actuation; a Segment with "
            "follower_force=True plans with model='global'"
        )
    return model


def adapted_status(problem, ref, tol: Tolerances):
    """(status, position error [m], heading error [rad]) of a contact-adapted answer."""
    L0 = float(body.length_scale(problem.segment))
    d = ref.tip_pose - np.asarray(problem.target)
    pos, head = float(np.hypot(d[0], d[1])), float(abs(np.arctan2(np.sin(d[2]), np.cos(d[2]))))
    if not (np.isfinite(ref.residual) and np.all(np.isfinite(ref.tip_pose))):
        status = PlanStatus.NONFINITE
    elif ref.residual > tol.equilibrium or not ref.in_bounds:
        status = PlanStatus.NOT_IN_EQUILIBRIUM
    elif ref.min_gap < -tol.penetration * L0:
        status = PlanStatus.PENETRATION
    elif not ref.repulsion_ok:
        status = PlanStatus.CONTACT_INVALID
    elif pos > tol.position * L0 or head > tol.heading:
        status = PlanStatus.NOT_REACHED
    else:
        status = PlanStatus.SOLVED
    return status, pos, head


def _adapted_answer(result, tol: Tolerances, verify: bool, exact, tries: int = VERIFY_TRIES):
    """The plan in the contact-adapted model (:func:`plan`'s ``model``): every start of the
    global multi-start solved again in the adapted model at once
    (:func:`smoothcurve.contact.adapted.refine_starts`) and judged there, so that ``starts``
    (its ``status``, ``cost``, ``n_solved``) counts the answers of the adapted model; the
    global verdicts stay as ``starts["global_status"]``. With ``verify``, the cheapest solved
    starts are checked with the adapted statics (:func:`verify_adapted`), at most ``tries``,
    until one holds. The refinement's time is ``refine_s``, within ``solve_s``; its program's
    build (or load) joins ``compile_s``."""
    problem = result.problem
    seg = problem.segment
    L0 = float(body.length_scale(seg))
    t0 = time.perf_counter()
    out = _adapted.refine_starts(problem, result.starts)
    refs = [_adapted.refined_of(out, i) for i in range(result.n_starts)]
    judged = [adapted_status(problem, ref, tol) for ref in refs]
    refine_s = time.perf_counter() - t0 - out["compile_s"]
    starts = dict(result.starts)
    starts["global_status"] = starts["status"]
    starts["status"] = np.asarray([int(j[0]) for j in judged], dtype=starts["status"].dtype)
    starts["cost"] = out["cost"]
    starts["position_error"] = np.asarray([j[1] for j in judged])
    starts["heading_error"] = np.asarray([j[2] for j in judged])
    solved = _solved_by_cost(starts)
    verify_s = 0.0
    answer = None
    for k in solved[: tries if verify else 1]:
        cand = _adapted_plan(result, starts, out, int(k), tol)
        if not verify:
            answer = cand
            break
        t1 = time.perf_counter()
        v = verify_adapted(cand, tolerances=tol)
        verify_s += time.perf_counter() - t1
        cand = dataclasses.replace(cand, verification=v)
        answer = answer or dataclasses.replace(cand, status=PlanStatus.VERIFICATION_FAILED)
        if v.holds:
            answer = cand
            break
    if answer is None:  # none solved: the reachable start closest to the target, else the
        # start with the smallest error
        status = starts["status"]
        feasible = np.flatnonzero(status == PlanStatus.NOT_REACHED)
        pool = feasible if feasible.size else np.arange(result.n_starts)
        err = starts["position_error"][pool] / L0 + starts["heading_error"][pool]
        k = int(pool[np.argmin(np.where(np.isfinite(err), err, np.inf))])
        answer = _adapted_plan(result, starts, out, k, tol)
    timing = dict(solve_s=result.solve_s + refine_s, verify_s=verify_s, refine_s=refine_s,
                  compile_s=result.compile_s + out["compile_s"])  # fmt: skip
    answer = dataclasses.replace(answer, **timing)
    return _with_exact_rod(answer, exact) if answer.verification is not None else answer


def _adapted_plan(result, starts, adapted, k: int, tol: Tolerances) -> PlanResult:
    """Start ``k`` of the adapted starts as the plan's answer (every break a contact:
    :func:`smoothcurve.contact.adapted.answer_of`)."""
    ref = _adapted.answer_of(result.problem, adapted, k)
    return with_refined(
        result,
        ref,
        *adapted_status(result.problem, ref, tol),
        best=k,
        starts=starts,
        adapted_starts=adapted,
        n_solved=int(np.sum(starts["status"] == PlanStatus.SOLVED)),
    )


def with_refined(result, ref, status, position_error, heading_error, **fields) -> PlanResult:
    """``result`` answered by the contact-adapted equilibrium ``ref``
    (:class:`smoothcurve.contact.adapted.Refined`) with its verdict (status, position error
    [m], heading error [rad]), unverified; ``fields`` replace the rest."""
    seg = result.problem.segment if "problem" not in fields else fields["problem"].segment
    return dataclasses.replace(
        result,
        status=status,
        forces=ref.forces if body.is_arm(seg) else ref.forces[0],
        q=ref.global_q(seg),
        contacts=contacts_of(ref),
        tip_pose=ref.tip_pose,
        position_error=position_error,
        heading_error=heading_error,
        model=Model.CONTACT_ADAPTED,
        pieces=ref.pieces,
        verification=None,
        **fields,
    )


def plan_batch(
    problems,
    key,
    n_starts: int = 16,
    *,
    contact: bool = True,
    tolerances: Tolerances = Tolerances(),  # noqa: B008
    options: SolverOptions | None = None,
    verify: bool = True,
    chunk: int = START_CHUNK,
    devices=None,
    model: Model | str | None = None,
) -> list[PlanResult]:
    """Plan many problems at once: one compiled call over problems x starts (a ``vmap`` of rows).

    The problems must share :attr:`PlanningProblem.key` (modes, contacts, check points and the
    number of obstacles); their targets, obstacles, bounds, weights and segment values may differ.
    Problem ``i`` gets the starts of ``plan(problems[i], jax.random.fold_in(key, i), n_starts)``
    and the same result, up to floating-point reassociation in the batch. ``key`` may also be a
    sequence of keys (or int seeds), one per problem: then problem ``i`` gets the starts of
    ``plan(problems[i], key[i], n_starts)``, whatever else is in the batch.

    The problems x starts rows are spread over ``devices`` (see :func:`plan`; by default every
    local device), padded to a multiple of the device count; the statuses and shapes are those
    of the one-device call.

    Returns one :class:`PlanResult` a problem; their ``compile_s`` and ``solve_s`` are those of
    the whole batch [s] (the starts included). ``verify=True`` (the default) checks every solved
    plan with the forward statics, all problems in one compiled call a round (see
    :func:`plan`); their ``verify_s`` is that of the whole batch. With ``verify=False`` each
    result says that it was not verified. Problems x starts run in chunks of about ``chunk``
    starts (see :func:`plan`). ``model`` as in :func:`plan`: the contact-adapted model (the
    default) refines each problem's answer as :func:`plan` does, one problem after another
    (every problem with as many contacts shares the compiled kernels, in whichever modules they
    lie), without the exact-rod check.
    """
    problems = list(problems)
    if not problems or not all(isinstance(p, PlanningProblem) for p in problems):
        raise ValueError("problems must be a non-empty sequence of PlanningProblem")
    model = [check_model(model, p) for p in problems][0]  # one key: one follower_force
    shapes = {p.key for p in problems}
    if len(shapes) > 1:
        raise ValueError(
            "plan_batch needs problems of one static shape (PlanningProblem.key: n_modes, "
            f"n_nodes, follower_force, n_contacts, n_check, obstacle count); got {sorted(shapes)}"
        )
    check_n_starts(n_starts)
    check_chunk(chunk)
    devices = resolve_devices(devices)
    keys = _problem_keys(key, len(problems))
    contact = contact and problems[0].obstacles.count > 0
    flat = [jax.tree.flatten(p) for p in problems]
    treedef = flat[0][1]
    # one row per problem x start: every problem leaf repeated over that problem's starts
    leaves = [
        jnp.repeat(jnp.stack(column), n_starts, axis=0)
        for column in zip(*(f[0] for f in flat), strict=True)
    ]
    z0s, seed_compile_s, seed_s = _timed_starts(problems, keys, n_starts, contact)
    z0s = jnp.concatenate(z0s)
    options = _default_options(options, contact, problems[0])
    static = dict(treedef=treedef, contact=contact, tol=tolerances, options=options, chunk=chunk)
    if len(devices) == 1:
        out, compile_s, solve_s = run_blocks(_plan_rows_jit, (), (leaves, z0s), static)
    else:
        out, compile_s, solve_s = run_sharded(_plan_rows, (), (leaves, z0s), static, devices)
    compile_s, solve_s = compile_s + seed_compile_s, solve_s + seed_s
    out = {k: v.reshape(len(problems), n_starts, *v.shape[1:]) for k, v in out.items()}
    results = [
        _summarise(p, {k: v[i] for k, v in out.items()}, compile_s, solve_s, contact, n_starts)
        for i, p in enumerate(problems)
    ]
    return answers_in(model, results, contact, tolerances, verify, exact=False)


def _problem_keys(key, n_problems: int) -> list:
    """One PRNG key per problem: ``fold_in(key, i)`` from one key or int seed, or the given
    sequence of keys or int seeds (one per problem)."""
    if isinstance(key, (list, tuple)):
        if len(key) != n_problems:
            raise ValueError(f"key: {len(key)} keys for {n_problems} problems (one per problem)")
        return [prng_key(k) if isinstance(k, int) else k for k in key]
    key = prng_key(key) if isinstance(key, int) else key
    return [jax.random.fold_in(key, i) for i in range(n_problems)]


def check_n_starts(n_starts):
    if not isinstance(n_starts, int) or isinstance(n_starts, bool) or n_starts < 1:
        raise ValueError(f"n_starts must be an integer >= 1, got {n_starts!r}")


def check_chunk(chunk):
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise ValueError(f"chunk must be an integer >= 1 (starts solved at once), got {chunk!r}")
