"""The statics kernel for one configuration: the stage-1 energy minimisation among the check
points, the contact Newton on the KKT conditions, stability, and the follower-force
continuation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit
from .._core.tolerances import Tolerances
from ..contact.shapes import (
    gap_of,
    gaps,
    min_gap,
    normal_of,
)
from ..model import body
from ..model.energy import backbone_normal
from ..solver import SolverOptions, solve_constrained
from .status import StaticsStatus

TOL = Tolerances()  # the verdicts' tolerances, shared with the planner (in the problem's units)
ACTIVE_SET_MARGIN = 1e-6  # L0 (a gap) and EI/L0^2 (a force): closer than this to a change of

NEWTON_ITERS = 40


FOLLOWER_STEPS = 8


OBJ_SCALE = 1.0


TRUST_BOX = 0.05  # rad: stage-1 box around the iterate, so the search cannot tunnel


MAX_ROUNDS = 150
CYCLE = 6  # stage-1 rounds remembered to tell a cycle (one_round)
CYCLE_RATIO = 1e-2  # a cycle: back within this fraction of the way travelled since


MAX_STEP = 0.5  # largest Newton step entry (scaled unknowns)


STATICS_OPTIONS = SolverOptions(max_steps=30, max_inner_steps=200)


def _q_of(seg, forces, alpha):
    """q (or an arm's Q) of the flat modes, the lengths fixed by the length condition."""
    return body.assemble(seg, alpha, body.lengths(seg, forces))


def _total_potential(alpha, p):
    """Pi / (EI / L0) with L fixed by the length condition."""
    seg, forces, _, ls, lf, _ = p
    q = _q_of(seg, forces, alpha)
    work = jnp.dot(body.actuator_moments(seg, forces), alpha[body.turn_index(seg)])
    work = work + jnp.sum(jax.vmap(lambda s, f: jnp.dot(f, body.point(seg, q, s)))(ls, lf))
    return (body.potential_energy(seg, q) - work) / body.moment_scale(seg) * OBJ_SCALE


def _neg_check_gaps(alpha, p):
    """-g / L0 at the check points, shape (n_check * k,), check-point major."""
    seg, forces, obs, _, _, sig = p
    pts = body.points(seg, _q_of(seg, forces, alpha), sig)
    return -jax.vmap(lambda pt: gaps(obs, pt))(pts).ravel() / body.length_scale(seg)


def _gap_at(seg, q, obs, k, s):
    return gap_of(obs, k, body.point(seg, q, s))


def _repulsion(seg, q, obs, k, s, f):
    """lambda = F . n_out [N]: the contact force at s along obstacle k's outward normal."""
    n_out = normal_of(obs, k, body.point(seg, q, s))
    return f * jnp.dot(backbone_normal(body.heading(seg, q, s)), n_out)


def force_unit(seg):
    """EI / L0^2 [N]: the contact forces in the Newton unknowns are in this unit, so that its
    step limit, and every verdict, is the same at any size of the arm."""
    return body.stiffness_scale(seg) / body.length_scale(seg) ** 2


def kkt_residual(x, seg, forces, obs, ls, lf, active, s_pin):
    """x = [alpha (n), f / (EI/L0^2) (K), sigma (K)]."""
    n, K = body.n_alpha(seg), obs.radii.shape[0]
    alpha, f, s = x[:n], x[n : n + K], x[n + K :]
    q = _q_of(seg, forces, alpha)
    fe = jnp.where(active, f * force_unit(seg), 0.0)
    r = body.equilibrium_residual(seg, q, forces, s, fe, ls, lf) / body.moment_scale(seg)
    if K == 0:
        return r
    ks = jnp.arange(K)
    g = jax.vmap(lambda k, sk: _gap_at(seg, q, obs, k, sk))(ks, s)
    dg = jax.vmap(jax.grad(lambda sk, k: _gap_at(seg, q, obs, k, sk)))(s, ks)
    scale = body.length_scale(seg)
    r_g = jnp.where(active, g / scale, f)
    r_t = jnp.where(active, dg / scale, s - s_pin)
    return jnp.concatenate([r, r_g, r_t])


def _newton(res, x0, clip_lo, clip_hi, iters=NEWTON_ITERS):
    def body(_, x):
        step = jnp.linalg.solve(jax.jacfwd(res)(x), res(x))
        step = step * jnp.minimum(1.0, MAX_STEP / jnp.max(jnp.abs(step)))
        x_new = jnp.clip(x - step, clip_lo, clip_hi)
        return jnp.where(jnp.all(jnp.isfinite(x_new)), x_new, x)

    return jax.lax.fori_loop(0, iters, body, x0)


def stability(seg, forces, obs, ls, lf, alpha, f, s, active):
    """Smallest eigenvalue [N m] of the Lagrangian Hessian on the active contacts' tangent space,
    and whether every active contact is a strict gap minimum (g_ss > 0)."""
    n, K = body.n_alpha(seg), obs.radii.shape[0]
    scale = body.moment_scale(seg)
    H = jax.hessian(_total_potential)(alpha, (seg, forces, obs, ls, lf, None)) * scale / OBJ_SCALE
    if K == 0:
        return jnp.min(jnp.linalg.eigvalsh(H)), jnp.asarray(True)

    def one(k, sk, fk, act):
        def g(a, t):
            return _gap_at(seg, _q_of(seg, forces, a), obs, k, t)

        lam = _repulsion(seg, _q_of(seg, forces, alpha), obs, k, sk, fk)
        g_a = jax.grad(g, argnums=0)(alpha, sk)
        g_aa = jax.hessian(g, argnums=0)(alpha, sk)
        g_as = jax.jacfwd(jax.grad(g, argnums=0), argnums=1)(alpha, sk)
        g_ss = jax.grad(jax.grad(g, argnums=1), argnums=1)(alpha, sk)
        safe = jnp.where(g_ss > 0, g_ss, 1.0)
        hess_G = g_aa - jnp.outer(g_as, g_as) / safe
        w = jnp.where(act, 1.0, 0.0)
        return w * lam * hess_G, w * g_a, ~act | (g_ss > 0)

    lam_hess, A, minima = jax.vmap(one)(jnp.arange(K), s, f, active)
    H = H - jnp.sum(lam_hess, axis=0)
    P = jnp.eye(n) - jnp.linalg.pinv(A) @ A  # projector onto the null space of active rows
    shift = 1.0 + jnp.max(jnp.abs(H))
    Hr = P @ H @ P + shift * (jnp.eye(n) - P)
    return jnp.min(jnp.linalg.eigvalsh(0.5 * (Hr + Hr.T))), jnp.all(minima)


def _finish(seg, forces, obs, ls, lf, alpha, f, s, active, stage1_result):
    K = obs.radii.shape[0]
    L = body.lengths(seg, forces)
    q = body.assemble(seg, alpha, L)
    fe = jnp.where(active, f, 0.0)
    r = body.equilibrium_residual(seg, q, forces, s, fe, ls, lf)
    eq_res = jnp.max(jnp.abs(r))
    eq_tol = TOL.equilibrium * body.moment_scale(seg)
    if K:
        gap_min = min_gap(seg, q, obs, TOL.dense_points)[0]
        g_dense = jax.vmap(lambda pt: gaps(obs, pt))(body.grid_points(seg, q, 200))  # (m, K)
        near_touch = ~active & (
            jnp.min(g_dense, axis=0) < ACTIVE_SET_MARGIN * body.length_scale(seg)
        )
        near_release = active & (jnp.abs(fe) < ACTIVE_SET_MARGIN * force_unit(seg))
        near = jnp.any(near_touch | near_release)
        lam = jax.vmap(lambda k, sk, fk: _repulsion(seg, q, obs, k, sk, fk))(jnp.arange(K), s, fe)
        repulsion_ok = jnp.all(lam >= -TOL.contact_force * force_unit(seg))
        contact_gap = jax.vmap(lambda k, sk: _gap_at(seg, q, obs, k, sk))(jnp.arange(K), s)
        comp = jnp.max(jnp.abs(jnp.where(active, contact_gap * lam, 0.0)))
    else:
        gap_min = jnp.asarray(jnp.inf)
        repulsion_ok = jnp.asarray(True)
        comp = jnp.asarray(0.0)
        near = jnp.asarray(False)
    if seg.follower_force:

        def res_a(a):
            return body.equilibrium_residual(seg, body.assemble(seg, a, L), forces, s, fe, ls, lf)

        min_eig = jnp.min(jnp.real(jnp.linalg.eigvals(-jax.jacfwd(res_a)(alpha))))
        # with contacts the follower case is not assessed (NaN -> not stable, with a reason)
        min_eig = jnp.where(jnp.any(active), jnp.nan, min_eig)
        minima = jnp.asarray(True)
    else:
        min_eig, minima = stability(seg, forces, obs, ls, lf, alpha, f, s, active)
    finite = jnp.all(jnp.isfinite(q)) & jnp.isfinite(eq_res) & jnp.all(jnp.isfinite(fe))
    status = jnp.where(
        ~finite, StaticsStatus.NONFINITE,
        jnp.where(eq_res > eq_tol, StaticsStatus.NOT_CONVERGED,
        jnp.where(gap_min < -TOL.penetration * body.length_scale(seg), StaticsStatus.PENETRATION,
        jnp.where(~repulsion_ok, StaticsStatus.CONTACT_INVALID,
                  StaticsStatus.SOLVED))))  # fmt: skip
    return dict(
        status=status,
        q=q,
        tip=body.tip_pose(seg, q),
        contact_sigma=s,
        contact_force=fe,
        active=active,
        equilibrium_residual=eq_res,
        length_residual=jnp.max(jnp.abs(L - body.lengths(seg, forces))),
        min_gap=gap_min,
        complementarity=comp,
        min_eigenvalue=min_eig,
        contacts_are_minima=minima,
        near_active_set_change=near,
        stage1_result=stage1_result,
    )


def statics_kernel(seg, forces, obstacles, load_sigma, load, alpha0, n_check):
    """One forward statics solve, pure JAX (see the module docstring); returns a dict of arrays."""
    K = obstacles.radii.shape[0]
    L = body.lengths(seg, forces)
    empty_s = jnp.zeros((K,))
    if seg.follower_force:
        if K:
            raise NotImplementedError(
                "follower_force=True with obstacles is not implemented (the follower load is not "
                "conservative, so the contact problem needs the residual/complementarity form); "
                "use follower_force=False or no obstacles"
            )

        def res_t(a, t):
            return body.equilibrium_residual(
                seg, body.assemble(seg, a, L), t * forces, empty_s, empty_s, load_sigma, t * load
            ) / body.moment_scale(seg)

        def step(a, t):
            return _newton(lambda x: res_t(x, t), a, -jnp.inf, jnp.inf, 20), None

        ts = jnp.arange(1, FOLLOWER_STEPS + 1) / FOLLOWER_STEPS
        alpha, _ = jax.lax.scan(step, alpha0, ts)
        alpha = _newton(lambda x: res_t(x, 1.0), alpha, -jnp.inf, jnp.inf, 10)
        out = _finish(
            seg, forces, obstacles, load_sigma, load, alpha, empty_s, empty_s, empty_s > 0, 0
        )
        out["rounds"] = jnp.asarray(0)
        return out

    span = body.span(seg)
    sig = jnp.arange(1, span * n_check + 1) / n_check
    ks = jnp.arange(K)

    def witnesses(a, w):
        """Move each witness to the nearest local minimum of its obstacle's gap (1-D Newton)."""
        q = body.assemble(seg, a, L)

        def g(t, k):
            return _gap_at(seg, q, obstacles, k, t)

        def newton_1d(_, t):
            d1 = jax.vmap(jax.grad(g))(t, ks)
            d2 = jax.vmap(jax.grad(jax.grad(g)))(t, ks)
            step = jnp.where(d2 > 0, d1 / jnp.where(d2 > 0, d2, 1.0), jnp.sign(d1) * 0.02)
            return jnp.clip(t - jnp.clip(step, -0.05, 0.05), 0.0, span)

        return jax.lax.fori_loop(0, 12, newton_1d, w)

    def stage1(a, w):
        params = (seg, forces, obstacles, load_sigma, load, jnp.concatenate([sig, w]))
        return solve_constrained(
            _total_potential,
            a,
            params,
            ineq=_neg_check_gaps if K else None,
            lower=a - TRUST_BOX,
            upper=a + TRUST_BOX,
            options=STATICS_OPTIONS,
        )

    def cond(carry):
        _, _, k, again, _, _ = carry
        return again & (k < MAX_ROUNDS)

    def one_round(carry):
        a, w, k, _, _, past = carry
        sol = stage1(a, w)
        w_new = witnesses(sol.x, w) if K else w
        at_box = jnp.any(jnp.abs(jnp.abs(sol.x - a) - TRUST_BOX) < 1e-6)
        moved = jnp.any(jnp.abs(w_new - w) > 1e-6) | jnp.any(jnp.abs(sol.x - a) > 1e-6)
        # rounds that come back near a state of the last CYCLE rounds, after travelling far
        # more than that, go round in a cycle (the box and a witness hopping to and fro near the
        # answer): stage 1 is done, and the contact Newton below finishes from here
        states, travels = past
        state = jnp.concatenate([sol.x, w_new])
        travel = travels[0] + jnp.max(jnp.abs(state - states[0]))
        net = jnp.max(jnp.abs(states - state), axis=1)
        cycled = jnp.any(net < CYCLE_RATIO * (travel - travels))  # NaN (no such round): False
        again = (at_box | moved) & ~cycled & jnp.all(jnp.isfinite(sol.x))
        past = (
            jnp.roll(states, 1, axis=0).at[0].set(state),
            jnp.roll(travels, 1).at[0].set(travel),
        )
        return sol.x, w_new, k + 1, again, sol, past

    if K:
        q0 = body.assemble(seg, alpha0, L)
        g0 = jax.vmap(lambda pt: gaps(obstacles, pt))(body.points(seg, q0, sig))  # (n_check, K)
        w0 = witnesses(alpha0, sig[jnp.argmin(g0, axis=0)])
    else:
        w0 = empty_s
    sol0 = jax.tree_util.tree_map(
        lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(stage1, alpha0, w0)
    )
    start = jnp.concatenate([alpha0, w0])
    past = (
        jnp.full((CYCLE, start.shape[0]), jnp.nan).at[0].set(start),
        jnp.full((CYCLE,), jnp.nan).at[0].set(0.0),
    )
    alpha1, w, rounds, _, sol, _ = jax.lax.while_loop(
        cond, one_round, (alpha0, w0, jnp.asarray(0), jnp.asarray(True), sol0, past)
    )
    if K:
        sig_all = jnp.concatenate([sig, w])
        q1 = body.assemble(seg, alpha1, L)
        # N per check point: the objective is Pi/(EI/L0) * OBJ_SCALE, the gaps g/L0
        mu = sol.multipliers.ineq.reshape(sig.shape[0] + K, K) * force_unit(seg) / OBJ_SCALE
        pts = body.points(seg, q1, sig_all)
        n_out = jax.vmap(lambda pt: jax.vmap(lambda k: normal_of(obstacles, k, pt))(ks))(pts)
        f_vec = jnp.sum(mu[:, :, None] * n_out, axis=0)  # (K, 2) total force per obstacle
        active = jnp.sum(mu, axis=0) > 1e-8 * force_unit(seg)
        s0 = jnp.where(active, w, 0.5 * span)
        normals = jax.vmap(lambda t: backbone_normal(body.heading(seg, q1, t)))(s0)  # (K, 2)
        f0 = jnp.where(active, jnp.einsum("kd,kd->k", f_vec, normals), 0.0) / force_unit(seg)
    else:
        active, s0, f0 = empty_s > 0, empty_s, empty_s
    out = contact_newton(seg, forces, obstacles, load_sigma, load, alpha1, active, s0, f0)
    out["stage1_result"], out["rounds"] = sol.result, rounds
    return out


def contact_newton(seg, forces, obstacles, load_sigma, load, alpha0, active, s0, f0):
    """Stage 2 and the verdicts: Newton on the contact KKT system for the active set ``active``
    (per obstacle), from the modes alpha0, contact locations s0 and forces f0 [EI/L0^2]."""
    n, K = body.n_alpha(seg), obstacles.radii.shape[0]
    x0 = jnp.concatenate([alpha0, f0, s0])
    lo = jnp.concatenate([jnp.full(n + K, -jnp.inf), jnp.zeros(K)])
    hi = jnp.concatenate([jnp.full(n + K, jnp.inf), jnp.full(K, body.span(seg))])

    def res(x):
        return kkt_residual(x, seg, forces, obstacles, load_sigma, load, active, s0)

    x = _newton(res, x0, lo, hi)
    out = _finish(
        seg, forces, obstacles, load_sigma, load, x[:n], x[n : n + K] * force_unit(seg),
        x[n + K :], active, 0,
    )  # fmt: skip
    out["rounds"] = jnp.asarray(0)
    return out


def statics_map(seg, forces, obstacles, load_sigma, load, alpha0, n_check):
    def one(fa):
        return statics_kernel(seg, fa[0], obstacles, load_sigma, load, fa[1], n_check)

    return jax.lax.map(one, (forces, alpha0))


@jit
def _kkt_newton(seg, forces, obs, ls, lf, x0, active, s_pin):
    n, K = seg.n_modes, obs.radii.shape[0]
    lo = jnp.concatenate([jnp.full(n + K, -jnp.inf), jnp.zeros(K)])
    hi = jnp.concatenate([jnp.full(n + K, jnp.inf), jnp.ones(K)])

    def res(x):
        return kkt_residual(x, seg, forces, obs, ls, lf, active, s_pin)

    x = _newton(res, x0, lo, hi, 25)
    return x, jnp.max(jnp.abs(res(x)))


@jit
def _contact_state(seg, forces, obs, x, active, n_dense_sigma):
    """Per obstacle: smallest gap on the dense points, its sigma, and the repulsion lambda."""
    n, K = seg.n_modes, obs.radii.shape[0]
    q = _q_of(seg, forces, x[:n])
    g = jax.vmap(lambda pt: gaps(obs, pt))(body.points(seg, q, n_dense_sigma))  # (m, K)
    j = jnp.argmin(g, axis=0)
    f = jnp.where(active, x[n : n + K] * force_unit(seg), 0.0)
    lam = jax.vmap(lambda k, sk, fk: _repulsion(seg, q, obs, k, sk, fk))(
        jnp.arange(K), x[n + K :], f
    )
    return jnp.min(g, axis=0), n_dense_sigma[j], lam


def _follower_contact(seg, forces, obs, ls, lf, alpha0, n_check, steps=FOLLOWER_STEPS * 2):
    """Follower force with obstacles: the loads grow from 0 to their values in ``steps``; at each
    step Newton solves equilibrium + contact (gap = 0, tangency) for the current active set, then
    contacts are added where the backbone penetrates and dropped where they pull (a primal
    active-set method; the equilibrium found is the one on this loading path)."""
    n, K = seg.n_modes, obs.count
    dense = jnp.linspace(0.0, 1.0, max(4 * n_check, 201))
    tol = TOL.penetration * float(seg.L0)
    x = jnp.concatenate([alpha0 * 0.0, jnp.zeros(K), jnp.full(K, 0.5)])
    active = np.zeros(K, bool)
    res = np.inf
    for t in np.arange(1, steps + 1) / steps:
        for _ in range(2 * K + 3):
            s_pin = x[n + K :]
            x, res = _kkt_newton(seg, t * forces, obs, ls, t * lf, x, jnp.asarray(active), s_pin)
            gmin, smin, lam = map(
                np.asarray, _contact_state(seg, t * forces, obs, x, active, dense)
            )
            x = np.asarray(x).copy()
            changed = False
            for k in range(K):
                if not active[k] and gmin[k] < -tol:
                    active[k], x[n + K + k], x[n + k], changed = True, smin[k], 0.0, True
                elif active[k] and lam[k] < 0:
                    active[k], x[n + k], changed = False, 0.0, True
            x = jnp.asarray(x)
            if not changed:
                break
    out = _finish_jit(
        seg, forces, obs, ls, lf, x[:n], x[n : n + K] * force_unit(seg), x[n + K :],
        jnp.asarray(active), 0,
    )  # fmt: skip
    out = dict(out)
    out["rounds"] = jnp.asarray(0)
    return out


def arc_modes(seg, forces):
    """The contact-free equilibrium: each module an arc of angle M_a,j L_j / EI_j (flat modes)."""
    turns = body.actuator_moments(seg, forces) * body.lengths(seg, forces) / seg.EI
    return jnp.zeros(body.n_alpha(seg)).at[body.turn_index(seg)].set(jnp.ravel(turns))


# XLA's full optimisation, not the quick options of the planner's small programs: they shorten
# the compile, but a solve in contact then takes several times as long (a segment leaning on a
# peg; benchmarks/statics_compile.py), and users call it in loops (a fit, a ramp, notebook
# 06's fit of many solves), where the run time adds up.
_statics_jit = jit(statics_kernel, static_argnums=6)

_statics_batch_jit = jit(
    jax.vmap(statics_kernel, in_axes=(None, 0, None, None, None, 0, None)), static_argnums=6
)

_statics_map_jit = jit(statics_map, static_argnums=6)

_finish_jit = jit(_finish)
