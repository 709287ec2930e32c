"""Verification of a plan: do its forces, applied alone, hold its shape?

The forward statics (:mod:`smoothcurve.statics.solve`) runs from the planned shape, warm from the
plan's own contacts first, cold when that does not hold; optionally the exact elastic rod
(:mod:`smoothcurve.reference`) reports how far the model is from the real rod.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._core.jit import jit, quick
from .._core.names import one_line
from .._core.tolerances import Tolerances
from ..contact import adapted as _adapted
from ..model import body
from ..statics.describe import contact_json, locate
from ..statics.kernel import TOL, contact_newton, force_unit, statics_kernel
from ..statics.solve import StaticsSolution, check_inputs, solve_statics, to_solution
from ..statics.status import StaticsStatus


@dataclasses.dataclass(frozen=True)
class Verification:
    """What :func:`verify` found for a plan: do its forces, applied alone, hold its shape?

    Attributes:
        statics: the :class:`StaticsSolution` of the plan's forces and obstacles, started from
            the planned shape.
        position_difference: |tip position (statics) - tip position (plan)| [m].
        heading_difference: |wrapped tip heading difference| [rad].
        q_difference: max |q (statics) - q (plan)|.
        stable: whether the solved equilibrium is stable.
        holds: the statics solved, is stable, and its tip is within
            ``Tolerances.verify_position`` L0 of the planned tip.
        reason: why it does not hold ("" when it holds).
        exact_rod: the plan's forces on the exact elastic rod (:func:`exact_rod_check`), or
            None when it was not run (``exact=False``, no SciPy, or the follower model).
    """

    statics: StaticsSolution
    position_difference: float
    heading_difference: float
    q_difference: float
    stable: bool
    holds: bool
    reason: str
    exact_rod: dict | None = None

    def to_dict(self) -> dict:
        return {
            "holds": bool(self.holds),
            "reason": self.reason,
            "statics_status": self.statics.status.name.lower(),
            "tip_difference": self.position_difference,
            "heading_difference": self.heading_difference,
            "stable": bool(self.stable),
            "exact_rod": self.exact_rod,
        }


def _compare(sol: StaticsSolution, plan_result, tol: Tolerances) -> Verification:
    q_difference = float(np.max(np.abs(sol.q - np.asarray(plan_result.q))))
    return _verdict(sol, sol.tip_pose, plan_result, tol, q_difference)


def _verdict(
    sol, tip, plan_result, tol: Tolerances, q_difference, what="forward statics", failed=""
) -> Verification:
    """Does the statics ``sol`` (its ``what`` tip at ``tip``) hold the plan? ``failed`` names
    a failure found before the comparison ("" for none)."""
    L0 = float(body.length_scale(plan_result.problem.segment))
    d = np.asarray(tip) - np.asarray(plan_result.tip_pose)
    distance = float(np.linalg.norm(d[:2]))
    if sol.status != StaticsStatus.SOLVED:
        reason = f"the forward statics did not solve: {sol.reason}"
    elif failed:
        reason = failed
    elif distance > tol.verify_position * L0:
        reason = (
            f"the {what} of the planned forces settles {distance:.3g} m "
            f"({distance / L0:.3g} L0) from the planned tip, beyond {tol.verify_position:g} L0"
        )
    elif not sol.stable:
        reason = f"the planned shape is not a stable equilibrium: {sol.reason}"
    else:
        reason = ""
    return Verification(
        statics=sol,
        position_difference=distance,
        heading_difference=float(abs(np.arctan2(np.sin(d[2]), np.cos(d[2])))),
        q_difference=q_difference,
        stable=bool(sol.stable),
        holds=reason == "",
        reason=reason,
    )


def verify(
    plan_result, n_check: int = 40, tolerances: Tolerances = TOL, exact: bool | None = False
) -> Verification:
    """Apply a plan's forces among its obstacles, starting from the planned q, and compare.

    The verification holds when the forward statics solves, its equilibrium is stable, and its
    tip lies within ``tolerances.verify_position`` L0 of the planned tip. The statics runs from
    the planned shape, first warm: Newton on the contact KKT system from the plan's own
    contacts, judged by every check of the statics (equilibrium, dense non-penetration,
    repulsion, stability); then, when that does not hold, cold (:func:`solve_statics`, whose
    stage 1 finds the contacts itself). The warm start matters for arms, whose stage 1 can stall
    from a pressed contact. ``exact=True`` also applies the forces to the exact
    elastic rod (:func:`exact_rod_check`); None does so when SciPy is installed.
    The exact rod reports how far the model is from the real rod; it does not change ``holds``.
    A contact-adapted plan (``plan_result.model``) is verified by :func:`verify_adapted`.
    """
    problem = plan_result.problem
    if _model(plan_result) != "global":
        v = verify_adapted(plan_result, n_check, tolerances)
    elif problem.segment.follower_force:
        sol = solve_statics(
            problem.segment, plan_result.forces, problem.obstacles, q0=plan_result.q,
            n_check=n_check,
        )  # fmt: skip
        v = _compare(sol, plan_result, tolerances)
    else:
        v = verify_many([plan_result], n_check, tolerances)[0]
    return dataclasses.replace(v, exact_rod=_exact_rod_or_none(plan_result, exact))


def _model(plan_result) -> str:
    """The curvature model of a plan (any object with a plan's fields; "global" without one)."""
    return getattr(plan_result, "model", "global")


def _exact_rod_or_none(plan_result, exact):
    if exact is False or plan_result.problem.segment.follower_force:
        return None
    obstacles = plan_result.problem.obstacles
    if any(obstacles.kind(k) != "circle" for k in range(obstacles.count)):
        if exact:
            raise NotImplementedError(
                "the exact-rod reference (smoothcurve.reference.exact_rod) handles circular "
                "obstacles only; call verify with exact=False for other shapes"
            )
        return None  # not available for these shapes: the check is not run
    try:
        return exact_rod_check(plan_result)
    except ImportError:
        if exact:
            raise
        return None
    except (ValueError, ArithmeticError, RuntimeError) as err:  # the reference failed: say so
        if exact:
            raise
        return {"converged": False, "error": one_line(err)}


def exact_rod_check(plan_result) -> dict:
    """A plan's actuator forces on the exact elastic rod (:func:`smoothcurve.reference.exact_rod`).

    The rod has the planned length L, the segment's EI, the couple M_a = d (N_a2 - N_a1) and the
    plan's obstacles, and finds its own contacts (model.md §11), warm from the plan. Returns a dict:
    ``tip_deviation_m`` (|rod tip - target| [m]), ``heading_deviation_rad`` (wrapped),
    ``plan_difference_m`` (|rod tip - planned tip| [m]), ``contacts`` (``sigma``, ``force``
    [N] along the outward normal, ``obstacle``), ``converged``.
    """
    r = plan_result
    return exact_rod_at(r.problem, r.forces, r.q, r.contacts, r.tip_pose, r.problem.target)


def exact_rod_at(problem, forces, q, contacts, tip_pose, target) -> dict:
    """:func:`exact_rod_check` of one shape: actuator ``forces`` [N], the global-model shape
    ``q`` (the rod's lengths and its start) with its ``contacts`` (:class:`Contact`), the model's
    ``tip_pose`` [m, m, rad] and the ``target`` the rod's tip is measured against."""
    from ..reference import exact_rod

    seg = problem.segment
    Q = np.atleast_2d(np.asarray(q, dtype=float))
    F = np.reshape(np.asarray(forces, dtype=float), (body.n_modules(seg), 2))
    L = Q[:, -1]
    circles = [
        (np.asarray(c), float(r))
        for c, r in zip(
            np.asarray(problem.obstacles.centers), np.asarray(problem.obstacles.radii), strict=True
        )
    ]
    couples = np.atleast_1d(seg.d) * (F[:, 1] - F[:, 0])
    EI = np.atleast_1d(seg.EI)
    rod = exact_rod(
        list(L), list(EI), list(couples), circles, guess=_guess(seg, q, contacts, L, EI)
    )
    d = rod.tip_pose - np.asarray(target, dtype=float)
    return {
        "tip_deviation_m": float(np.hypot(d[0], d[1])),
        "heading_deviation_rad": float(abs(np.arctan2(np.sin(d[2]), np.cos(d[2])))),
        "plan_difference_m": float(np.linalg.norm(rod.tip_pose[:2] - np.asarray(tip_pose)[:2])),
        "contacts": [
            contact_json(seg, _arm_coordinate(L, k.s), k.force, k.obstacle) for k in rod.contacts
        ],
        "converged": bool(rod.converged),
    }


def _guess(seg, q, contacts, L, EI):
    """A shape as a start for the exact rod: its base moment EI_1 kappa(0) [N m] and its
    contacts (where, how hard), so that the rod is solved on the shape's side of each obstacle
    rather than by continuation from the straight rod, which may end on another branch."""
    from ..reference import Contact as RodContact
    from ..reference import RodSolution

    q = np.asarray(q)
    starts = np.concatenate([[0.0], np.cumsum(L)[:-1]])
    s = np.asarray([k.s for k in contacts], np.float64)
    points, headings, kappa0 = map(np.asarray, _cache.call(_guess_geometry, seg, q, s))
    rod_contacts = [
        RodContact(
            starts[k.module] + k.sigma * L[k.module], abs(k.force), k.obstacle, points[i],
            float(headings[i]), np.zeros(2), False,
        )
        for i, k in enumerate(contacts)
    ]  # fmt: skip
    base_moment = float(EI[0] * kappa0)
    none = np.zeros(0)
    return RodSolution(
        s=none, points=np.zeros((0, 2)), heading=none, moment=none, tip_pose=np.zeros(3),
        base_moment=base_moment, contacts=rod_contacts, min_gap=np.nan, residual=np.nan,
        converged=False, message="a model shape, as a start",
    )  # fmt: skip


@quick
def _guess_geometry(seg, q, s):
    """Points [m] and headings [rad] at the arm coordinates ``s``, and the base curvature
    [1/m]: one small program, not one per operation."""
    points = jax.vmap(lambda si: body.point(seg, q, si))(s)
    headings = jax.vmap(lambda si: body.heading(seg, q, si))(s)
    return points, headings, body.curvature(seg, q, 0.0)


def _arm_coordinate(lengths, metres: float) -> float:
    """The arm coordinate s (module + sigma) of a point ``metres`` [m] along the modules."""
    ends = np.cumsum(lengths)
    j = min(int(np.searchsorted(ends, metres, side="right")), len(lengths) - 1)
    return j + (metres - (ends[j] - lengths[j])) / lengths[j]


@quick
def _statics_many(leaves, forces, alpha0, hints, treedef, n_check, warm):
    """The statics of many (segment, obstacles) pairs of one static shape, one after another:
    warm (:func:`_contact_newton` from alpha0 and the plan's contacts, ``hints`` = (active, s,
    f [EI/L0^2]) per obstacle) or cold (:func:`_statics_kernel` from alpha0)."""
    segs, obstacles = jax.tree.unflatten(treedef, leaves)
    empty_s, empty_f = jnp.zeros((0,)), jnp.zeros((0, 2))

    def one(args):
        seg, obs, f, a, (active, s0, f0) = args
        if warm:
            return contact_newton(seg, f, obs, empty_s, empty_f, a, active, s0, f0)
        return statics_kernel(seg, f, obs, empty_s, empty_f, a, n_check)

    return jax.lax.map(one, (segs, obstacles, forces, alpha0, hints))


_statics_many_jit = jit(_statics_many, static_argnames=("treedef", "n_check", "warm"))


def verify_many(
    plan_results, n_check: int = 40, tolerances: Tolerances = TOL, cold: bool = True
) -> list:
    """:func:`verify` for many plans of one static shape in compiled ``lax.map`` calls: the warm
    statics of every plan in one, then (``cold``) the cold statics of those it does not hold in
    another.

    Plans whose problems differ in their static shape (modes, nodes, follower force, obstacle
    count) are verified one by one.
    """
    plan_results = list(plan_results)
    if not plan_results:
        return []
    if any(_model(r) != "global" for r in plan_results):  # contact-adapted: one by one
        return [verify(r, n_check, tolerances) for r in plan_results]
    problems = [r.problem for r in plan_results]
    keys = {(p.key[:3], p.obstacles.count) for p in problems}
    if len(keys) > 1 or problems[0].segment.follower_force:
        return [verify(r, n_check, tolerances) for r in plan_results]
    for r in plan_results:  # the checks of solve_statics, on concrete input
        check_inputs(r.problem.segment, r.forces, r.problem.obstacles, None, r.q, n_check)

    def run(members, warm):
        rs = [plan_results[i] for i in members]
        forces = np.stack([r.forces for r in rs])
        alpha0 = np.stack(
            [np.asarray(body.alpha_of(r.problem.segment, np.asarray(r.q))) for r in rs]
        )
        hints = tuple(np.stack(h) for h in zip(*(_contact_hint(r) for r in rs), strict=True))
        args, static = _many_args([r.problem for r in rs], forces, alpha0, hints, n_check, warm)
        program = _cache.compiled(_statics_many_jit, args, static)
        out = dict(program(*args))
        out["follower"] = False
        return [_compare(to_solution(out, k), r, tolerances) for k, r in enumerate(rs)]

    checks = run(range(len(plan_results)), warm=True)
    # the cold statics runs where the warm one failed or moved; a plan the warm Newton found in
    # place but unstable is a saddle of these forces, which no start can hold
    failed = [
        i
        for i, v in enumerate(checks)
        if not v.holds and not _unstable_in_place(v, plan_results[i], tolerances)
    ]
    if failed and cold:
        padded = failed + [failed[-1]] * (len(plan_results) - len(failed))  # one compile
        for i, c in zip(failed, run(padded, warm=False), strict=False):
            reason = f"from the plan's own contacts: {checks[i].reason}; cold: {c.reason}"
            checks[i] = c if c.holds else dataclasses.replace(checks[i], reason=reason)
    return checks


def _many_args(problems, forces, alpha0, hints, n_check, warm):
    """(args, static) of ``_statics_many_jit`` for these problems (one static shape): their
    segments and obstacles stacked, leaf by leaf."""
    flat = [jax.tree.flatten((p.segment, p.obstacles)) for p in problems]
    leaves = [np.stack(column) for column in zip(*(f[0] for f in flat), strict=True)]
    return (leaves, forces, alpha0, hints), dict(treedef=flat[0][1], n_check=n_check, warm=warm)


def prefetch_verify(problem, n_check: int = 40) -> None:
    """Start compiling, in the background (:func:`smoothcurve._compile.cache.prefetch`), the statics
    that verifies one plan of ``problem`` (:func:`verify_many`'s warm program)."""
    if problem.segment.follower_force:
        return  # verified by solve_statics itself
    seg, K = problem.segment, problem.obstacles.count
    n_alpha = body.n_modules(seg) * seg.n_modes
    f64 = jnp.float64
    hints = (
        jax.ShapeDtypeStruct((1, K), jnp.bool_),
        jax.ShapeDtypeStruct((1, K), f64),
        jax.ShapeDtypeStruct((1, K), f64),
    )
    forces = jax.ShapeDtypeStruct((1, *body.force_shape(seg)), f64)
    alpha0 = jax.ShapeDtypeStruct((1, n_alpha), f64)
    args, static = _many_args([problem], forces, alpha0, hints, n_check, True)
    _cache.prefetch(_statics_many_jit, args, static)


def _unstable_in_place(v: Verification, plan_result, tol: Tolerances) -> bool:
    """The statics solved at the planned shape itself (within tol.verify_position L0) and
    found it unstable."""
    L0 = float(body.length_scale(plan_result.problem.segment))
    return (
        v.statics.status == StaticsStatus.SOLVED
        and not v.stable
        and v.position_difference <= tol.verify_position * L0
    )


def _contact_hint(plan_result):
    """(active, s, f [EI/L0^2]) per obstacle: the plan's contacts, one slot an obstacle."""
    K = plan_result.problem.obstacles.count
    active, s, f = (
        np.zeros(K, bool),
        np.full(K, 0.5 * body.span(plan_result.problem.segment)),
        np.zeros(K),
    )
    unit = float(force_unit(plan_result.problem.segment))
    for k in plan_result.contacts:
        if not active[k.obstacle]:
            active[k.obstacle], s[k.obstacle], f[k.obstacle] = True, k.s, k.force / unit
    return active, s, f


def verify_adapted(plan_result, n_check: int = 40, tolerances: Tolerances = TOL) -> Verification:
    """:func:`verify` for a plan of the contact-adapted model (:mod:`smoothcurve.contact.adapted`).

    The global model's statics of the plan's forces, warm from the plan (nearest global modes
    and contacts), finds the branch and its contacts; the adapted statics then solves the same
    forces from there, with those contacts as the breaks, and its tip is compared with the
    planned tip. Stability is the global statics' (the same branch).
    """
    problem = plan_result.problem
    seg = problem.segment
    L0 = float(body.length_scale(seg))
    proxy = dataclasses.replace(plan_result, model="global", pieces=None)
    sol = verify_many([proxy], n_check, tolerances, cold=False)[0].statics
    if sol.status != StaticsStatus.SOLVED:
        return _verdict(sol, sol.tip_pose, plan_result, tolerances, float("nan"))
    contacts = [(*locate(seg, s), f, k) for s, f, k in sol.contacts]
    F = np.reshape(np.asarray(plan_result.forces, dtype=float), (body.n_modules(seg), 2))
    ref = _adapted.refine_statics(seg, F, problem.obstacles, sol.q, contacts)
    if not ref.residual <= tolerances.equilibrium:
        failed = f"the adapted statics did not converge (residual {ref.residual:.2g})"
    elif ref.min_gap < -tolerances.penetration * L0:
        failed = f"the adapted statics penetrates an obstacle by {-ref.min_gap:.3g} m"
    else:
        failed = ""
    same = ref.pieces.alpha.shape == plan_result.pieces.alpha.shape
    q_difference = (
        float(np.max(np.abs(ref.pieces.alpha - plan_result.pieces.alpha))) if same else np.nan
    )
    return _verdict(
        sol, ref.tip_pose, plan_result, tolerances, q_difference, "adapted statics", failed
    )
