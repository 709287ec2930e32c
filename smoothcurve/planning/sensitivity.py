"""Derivatives of a solved plan with respect to its target, its obstacles or its modules.

A solved plan minimises the planner's polishing cost (the last stage: the pose error and the
force effort, ``Weights.Q`` and ``Weights.R``)

    C(v, theta) = 1/2 sum_i Q_i e_i^2 + 1/2 R |u|^2,    u = forces / force_max,

over v = (u, alpha, f, sigma) on the equilibrium with its active contacts held,

    h(v, theta) = [equilibrium; gap = 0 and tangency at each active contact] = 0

(the statics' KKT system, ``_statics._kkt_residual``), with the actuators at a bound held there.
Its stationarity, grad C + dh^T lambda = 0 with h = 0, is a square system in (v, lambda); the
implicit function theorem on it, linearised at the plan, gives dv/dtheta. The multipliers
lambda are the least-squares solution of the stationarity at the plan. A plan is accepted as
it is: an arm's plan reaches its target with forces that are only roughly the cheapest (the
effort weight R is small, so the cost is flat along the arm's redundant directions), and the
derivative then follows the linearised constraints exactly (equilibrium, contacts, and the tip
through the pose-error weight) and the cost's preference among the redundant directions.
The derivatives hold for this active set (contacts and bounds), and jump where it changes.

A single module has two actuators, so the tip poses its equilibria reach with a contact held
form a surface, not a volume: a target moved off that surface is met in the least-squares
sense of C, and the predicted tip moves by the projection of the target's step onto the
surface. An arm of several modules reaches a neighbourhood of the target in every direction.

A plan of the contact-adapted model (the default of :func:`smoothcurve.plan`) is differentiated
the same way through that model's own solve (its pieces, their continuity and the solve's
proximal term, held at the start the plan came from): :func:`plan_jacobian`'s docstring.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._core.jit import jit, quick
from .._core.names import Model
from ..contact import adapted as _adapted
from ..model import body, chain
from ..model.pieces import structure
from ..statics.kernel import force_unit, kkt_residual
from .problem import PlanStatus

WRT = ("target", "obstacles", "segment")
BOUND_MARGIN = 1e-9  # of force_max: an actuator this close to 0 or force_max is held at it
EQUILIBRIUM = 1e-6  # largest scaled equilibrium and contact residual of a plan it accepts


def _theta(problem):
    """Every parameter as one flat vector (the target, then x, y, r of each obstacle, then EI,
    k_axial, L0, d of each module), and how to put it back: one compiled program serves every
    ``wrt``. Returns (theta, put, the slice of each ``wrt``)."""
    return _theta_of(problem.segment, problem.obstacles, problem.target)


def _theta_of(seg, obs, target):
    """:func:`_theta` of a body, its obstacles and a target."""
    names = ("EI", "k_axial", "L0", "d")  # of each module, base to tip, for an arm
    values = jnp.stack([jnp.ravel(jnp.asarray(getattr(seg, k), dtype=float)) for k in names], 1)
    K = obs.radii.shape[0]
    theta = jnp.concatenate(
        [
            jnp.asarray(target, dtype=float),
            jnp.concatenate([obs.centers, obs.radii[:, None]], axis=1).ravel(),
            values.ravel(),
        ]
    )
    cut = (3, 3 + 3 * K)

    def put(t):
        o = t[cut[0] : cut[1]].reshape(K, 3)
        v = t[cut[1] :].reshape(values.shape)
        if body.is_arm(seg):
            new = seg.replace(**{k: v[:, i] for i, k in enumerate(names)})
        else:
            new = seg.replace(**{k: v[0, i] for i, k in enumerate(names)})
        return new, t[:3], dataclasses.replace(obs, centers=o[:, :2], radii=o[:, 2])

    parts = {"target": slice(0, 3), "obstacles": slice(*cut), "segment": slice(cut[1], None)}
    return theta, put, parts


def plan_jacobian(result, wrt: str, *, start: str | None = None) -> dict:
    """Derivatives of a solved plan's variables with respect to ``wrt``, its active set held.

    Args:
        result: a :class:`PlanResult` whose status is SOLVED (or VERIFICATION_FAILED: solved in
            the model), of the global model or of the contact-adapted one (``result.model``).
        wrt: ``"target"`` (k = 3: x [m], y [m], heading [rad]), ``"obstacles"`` (k = 3 per
            obstacle, in order: centre x, centre y [m], radius [m]; for a shape other than a
            circle, its reference point (``Obstacles.centers``: a translation of the whole
            shape) and its rounding ``Obstacles.radii``) or ``"segment"`` (k = 4
            per module, base to tip: EI [N m^2], k_axial [N/m], L0 [m], d [m]).
        start: contact-adapted plans only: the start of the re-plans the derivative follows,
            the one the solve's proximal term pulls towards (see "Contact-adapted plans"
            below). ``"global"``: the global-model start ``result.best`` that
            :func:`smoothcurve.plan` solved into this plan (re-plans are the planner's own
            refinement of that start for the moved problem,
            :func:`smoothcurve.contact.adapted.refine_starts`, the same solve as
            ``refine_plan(problem, q, forces, contacts)`` of that start when every contact
            slot is active); ``"plan"``: the plan itself (re-plans warm from it, as
            :class:`smoothcurve.Replanner` runs them,
            :func:`smoothcurve.contact.adapted.resolve`). None (default): ``"global"`` when
            the result holds its starts, else ``"plan"`` (a Replanner's warm answer).

    Returns:
        A dict of arrays whose last axis runs over the k parameters: ``"forces"`` (M, 2, k)
        for an arm, (2, k) for one module [N per unit]; ``"contact_sigma"`` and
        ``"contact_force"`` (m, k), for the plan's m contacts (``result.contacts``: arm
        coordinate s, and N); ``"tip_pose"`` (3, k). A global plan adds ``"q"``
        (M, n + 1, k) or (n + 1, k). A contact-adapted plan has no global q; it adds its
        pieces (``result.pieces``, base to tip): ``"pieces_alpha"`` (P, n_p, k), each piece's
        modes over its own arc [rad per unit], ``"pieces_length"`` (P, k) [m per unit] and
        ``"pieces_sigma"`` (P, 2, k), the derivative of each piece's [start, end] arc fraction
        of its module (a break moves with its contact). An actuator at a bound (0 or
        force_max) stays there: its rows are zero. See the module docstring.

    Contact-adapted plans: a plan is the solution x* of the adapted model's Gauss–Newton
    SQP (:func:`smoothcurve.contact.adapted._solve_kernel`), x = [forces, breaks' arc
    fractions c and forces f, the pieces' modes, continuity multipliers mu], the minimum of
    1/2 |e(x, theta)|^2 + 1/2 PROXIMAL |x - x0|^2 (on the forces, c and f) subject to
    h(x, theta) = 0, with e the weighted tip-pose error (``Weights.Q``) and h the pieces'
    equilibrium, continuity, gap and tangency. The proximal term (1e-6) is kept, with the
    start x0 of ``start`` held fixed, so the derivative is the one that re-plans from that
    start follow: the implicit function theorem on F = [J^T e + PROXIMAL (x - x0) + A^T nu;
    h] = 0, with its exact second derivatives (the actuators at a bound and any break
    without contact held). For one module (two forces, a surface of tip poses) it is the
    derivative of the least-squares plan; an arm is redundant and the proximal term picks
    among its plans, so there the derivative depends on ``start`` at first order. It holds
    for the plan's active set and breaks, and jumps where they change.
    """
    if getattr(result, "friction", None):
        raise NotImplementedError(
            "plan_jacobian differentiates a frictionless plan; a plan with friction is a "
            "schedule (its end's FrictionalEquilibrium.tip_jacobian gives d tip / d forces)"
        )
    if wrt not in WRT:
        raise ValueError(f"wrt must be one of {WRT}, got {wrt!r}")
    if result.status not in (PlanStatus.SOLVED, PlanStatus.VERIFICATION_FAILED):
        raise ValueError(
            f"plan_jacobian needs a solved plan, got status {result.status.name.lower()}"
        )
    model = Model(getattr(result, "model", Model.GLOBAL))
    if model.splits_at_contacts and getattr(result, "pieces", None) is not None:
        return _adapted_plan_jacobian(result, wrt, start)
    if model is not Model.GLOBAL:
        raise NotImplementedError(f"plan_jacobian has no derivative of {model} plans")
    if start is not None:
        raise ValueError("start is for contact-adapted plans (a global plan has no proximal start)")
    problem = result.problem
    seg = problem.segment
    if problem.segment.follower_force:
        raise NotImplementedError("plan_jacobian is built for the main-text model only")
    K = problem.obstacles.count
    slots = [c.obstacle for c in result.contacts]
    if len(set(slots)) != len(slots):
        raise NotImplementedError("plan_jacobian holds one contact an obstacle")
    active = np.zeros(K, bool)
    s0, f0 = np.zeros(K), np.zeros(K)
    for c in result.contacts:
        active[c.obstacle], s0[c.obstacle], f0[c.obstacle] = True, c.s, c.force
    shape = np.shape(result.forces)  # (2,) or (M, 2)
    fmax = np.asarray(problem.force_max, float)
    fmax = np.broadcast_to(fmax[:, None] if fmax.ndim else fmax, shape).reshape(-1)
    u0 = np.asarray(result.forces, float).reshape(-1) / fmax
    free = (u0 > BOUND_MARGIN) & (u0 < 1.0 - BOUND_MARGIN)
    alpha0 = np.asarray(body.alpha_of(seg, jnp.asarray(result.q)))
    x0 = np.concatenate([alpha0, f0 / float(force_unit(seg)), s0])
    out = _jacobian_jit(
        problem,
        jnp.asarray(u0),
        jnp.asarray(x0),
        jnp.asarray(active),
        jnp.asarray(s0),
        jnp.asarray(free),
        jnp.asarray(fmax),
    )
    jac, residual = (jax.tree.map(np.asarray, v) for v in out)
    if not np.isfinite(residual) or residual > EQUILIBRIUM:
        raise ValueError(
            "the plan is not an equilibrium with its contacts (scaled residual "
            f"{float(residual):.3g}); plan_jacobian needs a plan the planner solved"
        )
    cols = _theta(problem)[2][wrt]
    out = {k: v[..., cols] for k, v in jac.items()}
    rows = [c.obstacle for c in result.contacts]
    out["contact_sigma"] = out["contact_sigma"][rows]
    out["contact_force"] = out["contact_force"][rows]
    return out


def _jacobian(problem, u0, x0, active, s_pin, free, fmax):
    theta0, put, _ = _theta(problem)
    n_u = u0.shape[0]
    seg0 = problem.segment
    w = problem.weights

    def physical(v, theta):
        seg, target, obs = put(theta)
        u = jnp.where(free, v[:n_u], u0)
        forces = (u * fmax).reshape(body.force_shape(seg0))
        return seg, target, obs, u, forces, v[n_u:]

    def cost(v, theta):
        seg, target, _, u, forces, x = physical(v, theta)
        q = body.assemble(seg, x[: body.n_alpha(seg)], body.lengths(seg, forces))
        d = body.tip_pose(seg, q) - target
        e = jnp.stack([d[0], d[1], jnp.arctan2(jnp.sin(d[2]), jnp.cos(d[2]))])
        e = e.at[:2].divide(body.length_scale(seg))
        return 0.5 * jnp.sum(jnp.asarray(w.Q) * e**2) + 0.5 * w.R * jnp.sum(u**2)

    def h(v, theta):
        seg, _, obs, _, forces, x = physical(v, theta)
        empty = jnp.zeros((0,))
        return kkt_residual(x, seg, forces, obs, empty, jnp.zeros((0, 2)), active, s_pin)

    v0 = jnp.concatenate([u0, x0])
    g = jax.grad(cost)(v0, theta0)
    A = jax.jacfwd(h)(v0, theta0)
    held = jnp.concatenate([~free, jnp.zeros(x0.shape, bool)])  # bound actuators: v_i fixed
    g = jnp.where(held, 0.0, g)
    A = jnp.where(held[None, :], 0.0, A)
    lam = -jnp.linalg.lstsq(A.T, g)[0]  # the plan's multipliers

    def kkt(v, lam_, theta):
        grad_l = jax.grad(lambda v_: cost(v_, theta) + jnp.dot(lam_, h(v_, theta)))(v)
        grad_l = jnp.where(held, v - v0, grad_l)
        return jnp.concatenate([grad_l, h(v, theta)])

    z_n = v0.shape[0]

    def F(z):
        return kkt(z[:z_n], z[z_n:], theta0)

    z = jnp.concatenate([v0, lam])
    Kz = jax.jacfwd(F)(z)
    Kt = jax.jacfwd(lambda t: kkt(v0, lam, t))(theta0)
    dv = -jnp.linalg.solve(Kz, Kt)[:z_n]

    def outputs(v, theta):
        seg, _, _, _, forces, x = physical(v, theta)
        n, K = body.n_alpha(seg), active.shape[0]
        q = body.assemble(seg, x[:n], body.lengths(seg, forces))
        return {
            "forces": forces,
            "q": q,
            "tip_pose": body.tip_pose(seg, q),
            "contact_force": jnp.where(active, x[n : n + K] * force_unit(seg), 0.0),
            "contact_sigma": jnp.where(active, x[n + K :], 0.0),
        }

    d_v = jax.jacfwd(outputs, argnums=0)(v0, theta0)
    d_t = jax.jacfwd(outputs, argnums=1)(v0, theta0)
    jac = jax.tree.map(lambda a, b: jnp.tensordot(a, dv, axes=1) + b, d_v, d_t)
    return jac, jnp.max(jnp.abs(h(v0, theta0)))


_jacobian_jit = jit(quick(_jacobian))


# --- the contact-adapted model ------------------------------------------------------------------

STARTS = ("global", "plan")
STATIONARY = 1e-8  # largest scaled stationarity residual of a plan it accepts


def _adapted_plan_jacobian(result, wrt: str, start) -> dict:
    """:func:`plan_jacobian` of a contact-adapted plan (its docstring)."""
    problem = result.problem
    b = problem.segment
    M = body.n_modules(b)
    runs = getattr(result, "adapted_starts", None)  # every start's adapted answer (plan())
    has_start = runs is not None and np.size(result.starts.get("status", ())) > 0
    if start is None:
        start = "global" if has_start else "plan"
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    if start == "global" and not has_start:
        raise ValueError(
            "this plan holds no global start (a warm answer of a Replanner): "
            "plan_jacobian(result, wrt, start='plan') differentiates re-plans warm from it"
        )
    fmax = np.broadcast_to(np.asarray(problem.force_max, np.float64), (M,))
    fcmax = np.asarray(problem.contact_force_max, np.float64)
    if runs is not None:  # the plan's own unknowns, the multipliers mu included
        k = int(result.best)
        modules = _adapted.layout(runs["modules"][k])
        active = np.asarray(runs["active"][k], bool)
        idx = np.asarray(runs["obstacle"][k], np.int32)
        x = np.array(runs["x"][k], np.float64)
    else:  # a warm answer: its parts (mu = 0), solved again below
        ks = sorted(result.contacts, key=lambda k: (k.module, k.sigma))
        modules = _adapted.layout([k.module for k in ks])
        active = np.ones(len(ks), bool)
        idx = np.asarray([k.obstacle for k in ks], np.int32)
        c = np.asarray([k.sigma for k in ks], np.float64)
        f = np.asarray([k.force for k in ks], np.float64)
        forces = np.reshape(np.asarray(result.forces, np.float64), (M, 2))
        x = _adapted.vector(forces, c, f, result.pieces.alpha, np.zeros(len(ks)), fmax, fcmax)
    lay = structure(M, modules)
    K = len(modules)
    if not np.array_equal(np.asarray(result.pieces.module), lay[0]):
        raise ValueError("the plan's pieces do not split its modules at its breaks")
    u = x[: 2 * M]
    held = (u < BOUND_MARGIN) | (u > 1.0 - BOUND_MARGIN)  # the solve holds them at the bound
    free = np.ones(x.shape[0], bool)
    free[: 2 * M] = ~held
    c_split = x[2 * M : 2 * M + K].copy()  # where a break without contact is held
    if start == "global":
        x0 = _global_start(result, modules, fmax, fcmax)
    else:
        if not active.all():
            raise NotImplementedError(
                "start='plan' re-solves a plan whose every break is a contact; this plan has "
                "a plain split (an unused contact slot): differentiate it with start='global'"
            )
        x0 = x.copy()
    x0[: 2 * M] = np.where(held, np.round(np.clip(u, 0.0, 1.0)), x0[: 2 * M])
    weights = np.asarray(problem.weights.Q, np.float64)
    obstacles, target = problem.obstacles, problem.target
    moved = 0.0
    if start == "plan":  # the fixed point of a re-plan warm from the plan (Replanner, resolve)
        args = (b, lay, x0, free, obstacles, idx, target, weights, fmax, fcmax)
        solved = np.asarray(_adapted.run_program(_adapted.solve_kernel, *args)[0])
        moved = float(np.max(np.abs((solved - x)[: x.shape[0] - K])))  # all but mu
        x = solved
    args = (b, lay, x, x0, free, active, c_split, obstacles, idx, target, weights, fmax, fcmax)
    jac, residual, stationarity = (
        jax.tree.map(np.asarray, v) for v in _cache.call(_adapted_jacobian, *args)
    )
    if not (residual <= EQUILIBRIUM and stationarity <= STATIONARY and moved <= EQUILIBRIUM):
        raise ValueError(
            "the plan is not a converged plan of the contact-adapted model from its start "
            f"(start={start!r}: scaled residual {float(residual):.3g}, stationarity "
            f"{float(stationarity):.3g}, re-solved it moves by {moved:.3g}); plan_jacobian "
            "needs a plan the planner solved"
        )
    cols = _theta_of(b, obstacles, target)[2][wrt]
    out = {k: v[..., cols] for k, v in jac.items()}
    # the active breaks are the plan's contacts: each contact of result.contacts is the
    # active break of its module nearest its arc fraction
    rows = np.flatnonzero(active)
    in_module, c_now = np.asarray(modules)[rows], x[2 * M : 2 * M + K][rows]
    pick = [
        int(rows[np.argmin(np.where(in_module == k.module, np.abs(c_now - k.sigma), np.inf))])
        for k in result.contacts
    ]
    if sorted(pick) != list(rows):
        raise ValueError("the plan's contacts are not its active breaks")
    out["contact_sigma"] = out["contact_sigma"][pick]
    out["contact_force"] = out["contact_force"][pick]
    if not body.is_arm(b):
        out["forces"] = out["forces"][0]
    return out


def _global_start(result, modules, fmax, fcmax):
    """x0 of the global-model start that :func:`smoothcurve.plan` solved into ``result``
    (:func:`smoothcurve.contact.adapted.refine_starts`' start of row ``result.best``), numpy."""
    b = result.problem.segment
    starts, k = result.starts, int(result.best)
    m, c, f, _, _ = _adapted.start_layout(
        b, starts["contact_sigma"][k], starts["contact_force"][k], starts["contact_active"][k],
        starts["contact_obstacle"][k],
    )  # fmt: skip
    if _adapted.layout(m) != modules:
        raise ValueError("the plan's breaks are not those of its global start")
    Q, forces = starts["q"][k], starts["forces"][k]
    return np.array(_adapted.global_start(b, modules, Q, forces, c, f, fmax, fcmax))


@quick
def _adapted_jacobian(
    b, lay, x, x0, free, active, c_split, obstacles, idx, target, weights, fmax, fcmax
):
    """d(outputs)/d(theta) of the contact-adapted plan x (full theta, :func:`_theta_of`), by
    the implicit function theorem on its first-order conditions (:func:`plan_jacobian`), and
    max |h| and max |stationarity| at x. One program per shape. A break that is not a contact
    (``active`` False: an unused contact slot, a plain split) is held where it is
    (``c_split``) with no force, as the planner holds it
    (:func:`smoothcurve.contact.adapted._masked_equalities`).

    Every second derivative comes from one forward-over-forward pass over w = (x, theta)
    through r = [e; h] (the objective's residuals and the equalities), which is cheaper to
    trace and compile than differentiating the stationarity F itself, since F is linear in
    the multipliers nu:

        dF/dw = [J_x^T J_w + sum_i e_i d2e_i/dx dw + PROXIMAL [I 0] + sum_j nu_j d2h_j/dx dw;
                 dh/dw].
    """
    theta0, put, _ = _theta_of(b, obstacles, target)
    M, K, _, _ = _adapted.sizes(b, lay)
    nx = x.shape[0]
    prox = jnp.zeros(nx).at[: 2 * M + 2 * K].set(_adapted.PROXIMAL)
    w0 = jnp.concatenate([x, theta0])

    def r_fn(w):
        y, (seg, tgt, obs) = w[:nx], put(w[nx:])
        e = _adapted.objective(y, seg, lay, tgt, weights, fmax, fcmax)
        h = _adapted.masked_equalities(y, seg, lay, obs, idx, fmax, fcmax, active, c_split)
        return jnp.concatenate([e, h])

    def first(w):
        dr = jax.jacfwd(r_fn)(w)
        return dr, (dr, r_fn(w))

    d2r, (dr, r) = jax.jacfwd(first, has_aux=True)(w0)  # (3 + m, nw, nw), (3 + m, nw), (3 + m,)
    e, h = r[:3], r[3:]
    Je, Ah = dr[:3], dr[3:]
    A = jnp.where(free[None, :], Ah[:, :nx], 0.0)  # an actuator at a bound stays there
    g = jnp.where(free, Je[:, :nx].T @ e + prox * (x - x0), 0.0)
    nu = -jnp.linalg.lstsq(A.T, g)[0]  # the plan's multipliers
    stationarity = jnp.max(jnp.abs(g + A.T @ nu))
    H = (
        Je[:, :nx].T @ Je
        + jnp.einsum("i,iaw->aw", e, d2r[:3, :nx])
        + jnp.einsum("j,jaw->aw", nu, d2r[3:, :nx])
    )  # (nx, nw): d(J^T e + A^T nu)/dw
    H = H.at[:, :nx].add(jnp.diag(prox))
    H = jnp.where(free[:, None], H, jnp.eye(nx, w0.shape[0]))  # held: d x_i = 0
    m = h.shape[0]
    Kz = jnp.block([[H[:, :nx], A.T], [Ah[:, :nx], jnp.zeros((m, m))]])
    Kt = jnp.concatenate([H[:, nx:], Ah[:, nx:]])
    dx = -jnp.linalg.solve(Kz, Kt)[:nx]

    def outputs(w):
        y, (seg, _, _) = w[:nx], put(w[nx:])
        forces, arm, Q, _, f_N, (lo, hi) = _adapted.configuration(seg, lay, y, fmax, fcmax)
        return {
            "forces": forces,
            "tip_pose": chain._tip_pose(arm, Q),
            "contact_sigma": _adapted.unpack(seg, lay, y)[1],
            "contact_force": f_N,
            "pieces_alpha": Q[:, :-1],
            "pieces_length": Q[:, -1],
            "pieces_sigma": jnp.stack([lo, hi], axis=1),
        }

    d_w = jax.jacfwd(outputs)(w0)
    jac = jax.tree.map(lambda a: jnp.tensordot(a[..., :nx], dx, axes=1) + a[..., nx:], d_w)
    return jac, jnp.max(jnp.abs(h), initial=0.0), stationarity
